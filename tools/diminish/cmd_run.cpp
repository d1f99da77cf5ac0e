// diminish run SEQUENCE -o DIR: the diminish loop on recorded data (paper sections 4 and 5).
// A model is loaded (--model) or captured from a first frame range of the same sequence; ROIs
// come from a click (--roi-pixel), from model coordinates (--cylinder) or from the model; the
// frames of the range go through the same DiminishPipeline the daemon runs. It writes the output
// frames, the masks, per-frame pose, state and stage timings (frames.csv), summary.json, and a
// side-by-side picture and video.
//
// --paste-box is for recordings without an object in them (the README demo): a synthetic
// textured box is pasted into the frames first, at a fixed place in the scene, with the poses a
// clean pass of the pipeline tracked on the untouched frames; the untouched frames are kept so
// the output can be compared with them. `diminish eval` does the same with independent poses.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <optional>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "algo/calib/calibration_store.h"
#include "algo/core/frame_range.h"
#include "algo/diminish/roi.h"
#include "algo/eval/box_placement.h"
#include "algo/eval/dr_metrics.h"
#include "algo/eval/occluder.h"
#include "algo/model/model_store.h"
#include "hal/camera/replay/open_replay_source.h"
#include "tools/diminish/calibration_lookup.h"
#include "tools/diminish/commands.h"
#include "tools/diminish/run_support.h"

namespace diminish::tool {

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct RunArgs {
  std::string sequence, output, kind, intrinsics, visp_xml, model, save_model;
  std::string capture = "", range = "";
  std::string roi_pixel, roi_size = "40,80", paste_box;
  std::vector<std::string> cylinders;
  bool video = false, no_images = false, quiet = false;
  CameraChoice camera;  // --camera, --state-dir: whose stored calibration to use, and the model check
};

FrameRange parseRange(const std::string& text, const std::string& what) {
  if (text.find(':') == std::string::npos)
    throw std::invalid_argument(what + " must be A:B (frame indices, B exclusive; B may be empty)");
  Result<FrameRange> range = parseFrameRange(text);
  if (!range) throw std::invalid_argument(what + ": " + range.error());
  return *range;
}

hal::ReplaySourceOptions sourceOptions(const RunArgs& a, const FrameRange& range) {
  hal::ReplaySourceOptions o;
  o.kind = a.kind;
  o.intrinsics_file = a.intrinsics;
  o.visp_xml = a.visp_xml;
  o.replay.pacing = hal::Pacing::Fast;
  o.replay.start = range.begin;
  o.replay.end = range.end;
  return o;
}

std::unique_ptr<hal::ReplaySource> openSource(const RunArgs& a, const FrameRange& range) {
  auto opened = hal::openReplaySource(a.sequence, sourceOptions(a, range));
  if (!opened) throw std::runtime_error(opened.error());
  return std::move(opened.value());
}

// The camera of the frames in `range`: the source's own intrinsics, else the stored calibration
// for its identity and the size of its first frame.
ResolvedCamera cameraOf(const RunArgs& a, const FrameRange& range) {
  auto probe = openSource(a, range);
  cv::Size size;
  if (!probe->info().intrinsics) {
    ImageFrame first;
    if (probe->read(first, std::chrono::milliseconds(5000)) != hal::ReadStatus::Frame)
      throw std::runtime_error("reading " + a.sequence + ": no frame in the range (" + probe->lastError() + ")");
    size = first.image.size();
  }
  ResolvedCamera camera = resolveCamera(probe->info(), size, a.camera);
  if (!camera.origin.empty()) std::cout << "run: camera intrinsics from " << camera.origin << "\n";
  return camera;
}

// Camera-to-world centre and Hamilton quaternion, the layout of reference-poses.txt.
std::string poseColumns(const std::optional<WorldToCamera>& pose) {
  if (!pose) return ",,,,,,";
  const CameraToWorld c = pose->inverse();
  const Eigen::Quaterniond q(c.rotation);
  char text[256];
  std::snprintf(text, sizeof text, "%.6f,%.6f,%.6f,%.7f,%.7f,%.7f,%.7f", c.translation.x(), c.translation.y(),
                c.translation.z(), q.x(), q.y(), q.z(), q.w());
  return text;
}

// Where the box goes: on the surface under `pixel` of the first tracked clean frame, its size
// given in pixels at that depth (eval::boxAtPixel).
eval::BoxOccluder boxAt(const DiminishPipeline& clean, const std::vector<double>& spec) {
  const IbrFrame& ibr = clean.ibr();
  if (!clean.sceneUp()) throw std::runtime_error("--paste-box: the model has no up axis (no dominant plane found)");
  const auto box = eval::boxAtPixel({float(spec[0]), float(spec[1])}, spec[2], spec[3], ibr.depth, ibr.intrinsics, ibr.pose,
                                    *clean.sceneUp());
  if (!box) throw std::runtime_error("--paste-box: the model has no surface under pixel " + std::to_string(int(spec[0])) + "," +
                                     std::to_string(int(spec[1])));
  return *box;
}

class Outputs {
 public:
  Outputs(const RunArgs& a) : args_(a), root_(a.output) {
    fs::create_directories(root_);
    if (!a.no_images)
      for (const char* d : {"output", "mask", "side_by_side"}) fs::create_directories(root_ / d);
    csv_.open(root_ / "frames.csv");
    if (!csv_) throw std::runtime_error("cannot write " + (root_ / "frames.csv").string());
    csv_ << "index,state,diminished,relocalized,corners,inliers,rms_px,failure,tx,ty,tz,qx,qy,qz,qw,roi_pixels,"
            "stale_change,undistort_ms,tracking_ms,relocalization_ms,render_ms,mask_ms,photometric_ms,composite_ms,"
            "total_ms,psnr_roi_db\n";
  }

  void frame(int64_t index, const DiminishFrameResult& r, const cv::Mat& input, const cv::Mat& output, const cv::Mat& mask,
             const cv::Mat* untouched, double psnr) {
    const auto& t = r.times;
    char times[256];
    std::snprintf(times, sizeof times, "%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f", t.undistort, t.tracking, t.relocalization,
                  t.render, t.mask, t.photometric, t.composite, t.total);
    csv_ << index << ',' << toString(r.state) << ',' << r.diminished << ',' << r.relocalized << ',' << r.tracking.corners
         << ',' << r.tracking.inliers << ',' << r.tracking.rms_px << ',' << (r.tracking.ok ? "" : r.tracking.failure) << ','
         << poseColumns(r.pose) << ',' << r.roi_pixels << ',' << r.residual.structure_change << ',' << times << ','
         << (std::isfinite(psnr) ? std::to_string(psnr) : "") << '\n';
    std::vector<const cv::Mat*> panels{&input, &output};
    std::vector<std::string> labels{"input", "diminished"};
    if (untouched) {
      panels.push_back(untouched);
      labels.push_back("untouched");
    }
    sideBySide(panels, labels, side_);
    if (!args_.no_images) {
      char name[32];
      std::snprintf(name, sizeof name, "%06lld.png", static_cast<long long>(index));
      cv::imwrite((root_ / "output" / name).string(), output);
      cv::imwrite((root_ / "mask" / name).string(), mask.empty() ? cv::Mat::zeros(output.size(), CV_8U) : mask);
      cv::imwrite((root_ / "side_by_side" / name).string(), side_);
    }
    if (args_.video) {
      if (!video_.isOpened()) {
        const fs::path file = root_ / "side_by_side.avi";
        video_.open(file.string(), cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 10, side_.size());
        if (!video_.isOpened()) throw std::runtime_error("cannot write the video " + file.string());
      }
      video_.write(side_);
    }
    // The picture: the diminished frame with the most ROI pixels.
    if (r.diminished && r.roi_pixels >= best_roi_pixels_) {
      best_roi_pixels_ = r.roi_pixels;
      side_.copyTo(best_);
    }
  }

  fs::path finish() {
    if (best_.empty()) return {};
    const fs::path picture = root_ / "side_by_side.png";
    cv::imwrite(picture.string(), best_);
    return picture;
  }

 private:
  const RunArgs& args_;
  fs::path root_;
  std::ofstream csv_;
  cv::VideoWriter video_;
  cv::Mat side_, best_;
  size_t best_roi_pixels_ = 0;
};

void run(const RunArgs& a) {
  const Settings& config = settings();
  const auto gpu = makeGpuContext();

  // The model: stored, or captured from the first frames of the sequence.
  TexturedModel model;
  bool loaded_model = false;
  FrameRange range;
  if (!a.range.empty()) range = parseRange(a.range, "--range");
  if (!a.model.empty()) {
    OpenOptions open;
    open.read_only = true;
    model = ModelStore::open(a.model, open).load();
    if (!a.capture.empty()) throw std::invalid_argument("give --model or --capture, not both");
    loaded_model = true;
  } else {
    FrameRange capture{0, std::nullopt};
    if (!a.capture.empty()) capture = parseRange(a.capture, "--capture");
    if (!capture.end) {
      auto probe = openSource(a, {});
      const int64_t count = probe->info().frame_count.value_or(0);
      if (count < 4) throw std::runtime_error("--capture needs an end frame for a sequence of unknown length");
      capture.end = a.range.empty() ? count / 2 : range.begin;
    }
    auto source = openSource(a, capture);
    std::cout << "run: capturing the model on frames " << capture.begin << ".." << *capture.end - 1 << "\n";
    const ResolvedCamera capture_camera = cameraOf(a, capture);
    CapturedModel captured = captureFromSource(*source, capture_camera.intrinsics, config.capture);
    captured.model.metadata.camera_identity = capture_camera.identity;
    captured.model.metadata.calibration_id = capture_camera.calibration_id;
    std::cout << "run: " << captured.message << "\n";
    model = std::move(captured.model);
    if (a.range.empty()) range.begin = *capture.end;
  }

  const ResolvedCamera live = cameraOf(a, range);
  const CameraIntrinsics camera = live.intrinsics;
  if (loaded_model) {
    // A recording's identity is its path, which a copy or another spelling changes: only a named
    // camera (--camera) is held to the model's.
    const calib::ModelCameraCheck check = calib::checkModelCamera(model.metadata, a.camera.identity.empty() ? "" : live.identity, camera);
    if (!check.ok) throw std::runtime_error("--model " + a.model + ": " + check.message);
    if (!check.message.empty()) std::cout << "run: " << check.message << "\n";
  }
  const DiminishOptions options = offlineDiminishOptionsFrom(config);
  const RenderSettings render = renderSettingsFrom(config.render);
  // The pipelines share the model and keep it alive; --save-model writes a copy with the ROIs.
  const auto shared_model = std::make_shared<const TexturedModel>(std::move(model));

  std::vector<Roi> rois = shared_model->rois;
  std::vector<Roi> given;  // --cylinder: their axis is the scene's up, known once the pipeline is made
  for (const std::string& c : a.cylinders) {
    const auto v = parseNumbers(c, 5, "--cylinder");
    Roi roi;
    roi.base_centre = {v[0], v[1], v[2]};
    roi.radius = v[3];
    roi.height = v[4];
    given.push_back(roi);
  }

  // --paste-box: a clean pass over the untouched frames gives the poses the box is pasted with.
  std::optional<eval::BoxOccluder> box;
  std::map<int64_t, WorldToCamera> clean_poses;
  if (!a.paste_box.empty()) {
    const auto spec = parseNumbers(a.paste_box, 4, "--paste-box");
    DiminishPipeline clean(shared_model, camera, options, render);
    auto source = openSource(a, range);
    ImageFrame frame;
    cv::Mat out;
    while (source->read(frame, std::chrono::milliseconds(5000)) == hal::ReadStatus::Frame) {
      const DiminishFrameResult r = clean.process(frame, out);
      if (!r.pose) continue;
      if (!box) box = boxAt(clean, spec);
      clean_poses[frame.source_index] = *r.pose;
    }
    if (!box) throw std::runtime_error("--paste-box: the clean pass never tracked the camera");
    rois.push_back(eval::boundingCylinder(*box, 0.15));
  }

  DiminishPipeline pipeline(shared_model, camera, options, render);
  if (!given.empty() && !pipeline.sceneUp())
    throw std::runtime_error("--cylinder: the model has no up axis (no dominant plane found)");
  for (Roi& roi : given) {
    roi.axis = *pipeline.sceneUp();
    rois.push_back(roi);
  }
  pipeline.setRois(rois);
  std::optional<cv::Point2f> click;
  std::vector<double> click_size;
  if (!a.roi_pixel.empty()) {
    const auto p = parseNumbers(a.roi_pixel, 2, "--roi-pixel");
    click = cv::Point2f(float(p[0]), float(p[1]));
    click_size = parseNumbers(a.roi_size, 2, "--roi-size");
  }
  if (rois.empty() && !click) throw std::invalid_argument("no ROI: give --roi-pixel, --cylinder or --paste-box (or a model with ROIs)");

  Outputs outputs(a);
  auto source = openSource(a, range);
  ImageFrame frame;
  cv::Mat raw, output, input_view, untouched_view, box_mask, pinhole_mask, scratch;
  const ImageUndistorter undistort(camera);
  eval::RestorationScorer scorer, untreated;
  size_t frames = 0, diminished = 0, tracked = 0, relocalizations = 0;
  std::vector<double> totals;
  while (true) {
    const hal::ReadStatus status = source->read(frame, std::chrono::milliseconds(5000));
    if (status == hal::ReadStatus::EndOfStream) break;
    if (status != hal::ReadStatus::Frame) throw std::runtime_error("reading " + a.sequence + ": " + source->lastError());
    const cv::Mat* untouched = nullptr;
    pinhole_mask.release();
    if (box) {
      // Paste the box at its place in the scene, keep the untouched frame to compare with.
      frame.image.copyTo(raw);
      const auto pose = clean_poses.find(frame.source_index);
      if (pose != clean_poses.end()) {
        eval::renderOccluder(*box, pose->second, camera, frame.image, box_mask);
        scratch = cv::Mat::zeros(camera.height, camera.width, frame.image.type());
        eval::renderOccluder(*box, pose->second, camera.withoutDistortion(), scratch, pinhole_mask);
      }
      undistort.undistort(raw, untouched_view);
      untouched = &untouched_view;
    }
    const DiminishFrameResult r = pipeline.process(frame, output);
    ++frames;
    totals.push_back(r.times.total);
    if (r.pose) ++tracked;
    if (r.relocalized) ++relocalizations;
    if (r.diminished) ++diminished;
    if (click && r.pose && pipeline.rois().empty()) {
      const auto roi = pipeline.placeRoi(*click, click_size[0], click_size[1]);
      if (roi) {
        pipeline.setRois({*roi});
        std::cout << "run: ROI placed at frame " << frame.source_index << ": base " << roi->base_centre.transpose()
                  << ", radius " << roi->radius << ", height " << roi->height << " (model units)\n";
      }
    }
    double psnr = NAN;
    if (untouched && !pinhole_mask.empty() && cv::countNonZero(pinhole_mask) > 0) {
      eval::RestorationScorer one;
      one.add(output, untouched_view, pinhole_mask);
      psnr = one.result().psnr_mask;
      scorer.add(output, untouched_view, pinhole_mask);
      cv::Mat input_undistorted;
      undistort.undistort(frame.image, input_undistorted);
      untreated.add(input_undistorted, untouched_view, pinhole_mask);
    }
    undistort.undistort(frame.image, input_view);
    outputs.frame(frame.source_index, r, input_view, output, pipeline.mask(), untouched, psnr);
    if (!a.quiet && (r.state_changed || frames % 20 == 0))
      std::cout << "frame " << frame.source_index << ": " << toString(r.state)
                << (r.tracking.ok ? "" : std::string(" (") + r.tracking.failure + ")") << ", " << r.tracking.inliers
                << " inliers, " << r.times.total << " ms\n";
  }
  std::sort(totals.begin(), totals.end());
  const double median = totals.empty() ? 0 : totals[totals.size() / 2];
  json summary = {{"frames", frames},          {"tracked", tracked},   {"diminished", diminished},
                  {"relocalizations", relocalizations}, {"median_frame_ms", median}, {"rois", pipeline.rois().size()}};
  if (box) {
    const auto s = scorer.result(), u = untreated.result();
    summary["psnr_roi_db"] = s.psnr_mask;
    summary["ssim_roi"] = s.ssim_mask;
    summary["psnr_roi_input_db"] = u.psnr_mask;
    std::printf("run: inside the pasted box, output vs untouched: PSNR %.2f dB, SSIM %.3f (the input with the box: %.2f dB)\n",
                s.psnr_mask, s.ssim_mask, u.psnr_mask);
  }
  if (!a.save_model.empty()) {
    TexturedModel saved = *shared_model;
    saved.rois = pipeline.rois();
    if (!saved.scene_up) saved.scene_up = pipeline.sceneUp();
    writeWholeModel(saved, a.save_model, saved.metadata.camera_identity.empty() ? a.sequence : saved.metadata.camera_identity,
                    diminishOptionsFrom(config).tracking);
    std::cout << "run: wrote the model to " << a.save_model << "\n";
  }
  std::ofstream(fs::path(a.output) / "summary.json") << summary.dump(2) << "\n";
  const fs::path picture = outputs.finish();
  std::printf("run: %zu frames, %zu tracked, %zu diminished, %zu relocalizations, median %.1f ms a frame\n", frames, tracked,
              diminished, relocalizations, median);
  std::cout << "run: wrote " << a.output << "/ (output/, mask/, side_by_side/, frames.csv, summary.json"
            << (a.video ? ", side_by_side.avi" : "") << ")" << (picture.empty() ? "" : "; picture " + picture.string()) << "\n";
  if (diminished == 0) {
    std::cerr << "diminish: no frame was diminished (the ROI never came into view, or tracking never held)\n";
    exitCode() = 1;
  }
}

}  // namespace

void addRunCommand(CLI::App& app) {
  auto a = std::make_shared<RunArgs>();
  CLI::App* cmd = app.add_subcommand("run", "Diminish the ROIs in a recorded sequence (capture a model first, or load one)");
  cmd->add_option("sequence", a->sequence, "The sequence: a dataset, an image folder or a video")->required();
  cmd->add_option("-o,--output", a->output, "Output folder")->required();
  cmd->add_option("--kind", a->kind, "Source kind when it cannot be told from the path");
  cmd->add_option("--intrinsics", a->intrinsics, "Camera calibration file `fx fy cx cy [k1 ...]`")->check(CLI::ExistingFile);
  cmd->add_option("--visp-xml", a->visp_xml, "A ViSP camera XML with the calibration")->check(CLI::ExistingFile);
  addCameraOptions(cmd, a->camera);  // without --intrinsics: the stored calibration of the camera
  cmd->add_option("--model", a->model, "A stored model (.t3dm); otherwise one is captured with --capture")->check(CLI::ExistingFile);
  cmd->add_option("--capture", a->capture, "Frames A:B to capture the model on (default: the first half, or up to --range)");
  cmd->add_option("--range", a->range, "Frames C:D to diminish (default: after the capture frames)");
  cmd->add_option("--roi-pixel", a->roi_pixel, "X,Y: an ROI standing on the surface under this pixel of the first tracked frame");
  cmd->add_option("--roi-size", a->roi_size, "R,H: that ROI's radius and height in pixels at its depth")->capture_default_str();
  cmd->add_option("--cylinder", a->cylinders, "X,Y,Z,R,H: an ROI in model coordinates, rising along the scene's up axis (repeatable)");
  cmd->add_option("--paste-box", a->paste_box,
                  "X,Y,W,H: paste a synthetic textured box, W x H pixels, standing under pixel X,Y of the first tracked frame, "
                  "and diminish it (for recordings without an object; the untouched frames are kept)");
  cmd->add_option("--save-model", a->save_model, "Write the model, with its ROIs, to this file");
  cmd->add_flag("--video", a->video, "Also write side_by_side.avi (MJPG)");
  cmd->add_flag("--no-images", a->no_images, "Write no per-frame images (frames.csv and summary.json only)");
  cmd->add_flag("-q,--quiet", a->quiet, "Print only the summary");
  cmd->callback([a] {
    try {
      run(*a);
    } catch (const std::exception& e) {
      std::cerr << "diminish: run: " << e.what() << "\n";
      exitCode() = 1;
    }
  });
}

}  // namespace diminish::tool
