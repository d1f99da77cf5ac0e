// diminish_occluded_sequence: writes what the daemon's integration test replays and scores
// against, the way `diminish run --paste-box` makes it in memory (tools/diminish/cmd_run.cpp):
// a clean pass of the diminish pipeline over the untouched frames of a sequence with a given
// model gives the poses; a textured box standing on the surface under a pixel of the first
// tracked frame is pasted into each frame with those poses.
//
//   diminish_occluded_sequence SEQUENCE INTRINSICS MODEL BEGIN END X,Y,W,H OUT
//
// OUT/occluded/NNNNNN.png  the frames with the box (distorted, as the camera saw them): the replay
// OUT/untouched/NNNNNN.png the same frames without it, undistorted (the output's geometry)
// OUT/mask/NNNNNN.png      where the box is, undistorted (255 inside)
// OUT/roi.json             {"rois": [the box's bounding cylinder, model coordinates]}
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "algo/diminish/roi.h"
#include "algo/eval/box_placement.h"
#include "algo/eval/occluder.h"
#include "algo/model/model_store.h"
#include "config/option_mapping.h"
#include "hal/camera/replay/open_replay_source.h"

using namespace diminish;
namespace fs = std::filesystem;

int main(int argc, char** argv) {
  if (argc != 8) {
    std::cerr << "usage: diminish_occluded_sequence SEQUENCE INTRINSICS MODEL BEGIN END X,Y,W,H OUT\n";
    return 2;
  }
  try {
    const std::string sequence = argv[1], intrinsics = argv[2], model_file = argv[3];
    const int64_t begin = std::stoll(argv[4]), end = std::stoll(argv[5]);
    double spec[4];
    if (std::sscanf(argv[6], "%lf,%lf,%lf,%lf", &spec[0], &spec[1], &spec[2], &spec[3]) != 4)
      throw std::invalid_argument("X,Y,W,H expected");
    const fs::path out = argv[7];
    for (const char* d : {"occluded", "untouched", "mask"}) fs::create_directories(out / d);

    const Settings defaults;
    const auto gpu = makeGpuContext(defaults.gpu);
    OpenOptions open;
    open.read_only = true;
    const auto model = std::make_shared<const TexturedModel>(ModelStore::open(model_file, open).load());

    hal::ReplaySourceOptions options;
    options.intrinsics_file = intrinsics;
    options.replay.pacing = hal::Pacing::Fast;
    options.replay.start = begin;
    options.replay.end = end;
    const auto openSource = [&] {
      auto opened = hal::openReplaySource(sequence, options);
      if (!opened) throw std::runtime_error(opened.error());
      return std::move(opened.value());
    };
    auto source = openSource();
    const CameraIntrinsics camera = *source->info().intrinsics;

    // The clean pass: poses, and where the box stands (as cmd_run.cpp's boxAt).
    DiminishPipeline clean(model, camera, offlineDiminishOptionsFrom(defaults), renderSettingsFrom(defaults.render));
    std::map<int64_t, WorldToCamera> poses;
    std::optional<eval::BoxOccluder> box;
    ImageFrame frame;
    cv::Mat output;
    while (source->read(frame, std::chrono::milliseconds(5000)) == hal::ReadStatus::Frame) {
      const DiminishFrameResult r = clean.process(frame, output);
      if (!r.pose) continue;
      poses[frame.source_index] = *r.pose;
      if (box) continue;
      if (!clean.sceneUp()) throw std::runtime_error("the model has no up axis");
      const IbrFrame& ibr = clean.ibr();
      box = eval::boxAtPixel({float(spec[0]), float(spec[1])}, spec[2], spec[3], ibr.depth, ibr.intrinsics, ibr.pose,
                             *clean.sceneUp());
      if (!box) throw std::runtime_error("no model surface under the box pixel");
    }
    if (!box) throw std::runtime_error("the clean pass never tracked the camera");

    // Paste it.
    source = openSource();
    const ImageUndistorter undistort(camera);
    cv::Mat untouched, mask, pinhole_mask, scratch;
    size_t written = 0;
    while (source->read(frame, std::chrono::milliseconds(5000)) == hal::ReadStatus::Frame) {
      char name[32];
      std::snprintf(name, sizeof name, "%06lld.png", static_cast<long long>(frame.source_index));
      undistort.undistort(frame.image, untouched);
      pinhole_mask = cv::Mat::zeros(camera.height, camera.width, CV_8U);
      if (const auto pose = poses.find(frame.source_index); pose != poses.end()) {
        eval::renderOccluder(*box, pose->second, camera, frame.image, mask);
        scratch = cv::Mat::zeros(camera.height, camera.width, frame.image.type());
        eval::renderOccluder(*box, pose->second, camera.withoutDistortion(), scratch, pinhole_mask);
      }
      cv::imwrite((out / "occluded" / name).string(), frame.image);
      cv::imwrite((out / "untouched" / name).string(), untouched);
      cv::imwrite((out / "mask" / name).string(), pinhole_mask);
      ++written;
    }
    const Roi roi = eval::boundingCylinder(*box, 0.15);
    const nlohmann::json j = {{"rois",
                               {{{"base", {roi.base_centre.x(), roi.base_centre.y(), roi.base_centre.z()}},
                                 {"axis", {roi.axis.x(), roi.axis.y(), roi.axis.z()}},
                                 {"radius", roi.radius},
                                 {"height", roi.height}}}}};
    std::ofstream(out / "roi.json") << j.dump() << "\n";
    std::cout << "diminish_occluded_sequence: " << written << " frames, " << poses.size() << " tracked\n";
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "diminish_occluded_sequence: " << e.what() << "\n";
    return 1;
  }
}
