// diminish replay: plays a recorded source (a dataset folder, an image folder or a video) the
// way a camera would deliver it, optionally undistorting and writing the frames, and prints a
// short summary. It is how a recorded sequence is checked before it is fed to the pipeline.
#include <chrono>
#include <cinttypes>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>
#include <optional>
#include <string>

#include <opencv2/imgcodecs.hpp>

#include "hal/camera/replay/open_replay_source.h"
#include "tools/diminish/commands.h"

namespace diminish::tool {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct ReplayArgs {
  std::string source;
  std::string kind;
  std::string intrinsics_file;
  std::string tum_camera;
  std::string visp_xml;
  std::string visp_camera;
  bool visp_distortion = false;
  std::string image_root;
  bool fast = false;
  double fps = 0;
  bool loop = false;
  int64_t start = 0;
  int64_t end = -1;  // -1: to the last frame
  bool undistort = false;
  std::string output;
  int64_t max_frames = 0;  // 0: no limit
  bool verbose = false;
};

int fail(const std::string& message) {
  std::cerr << "diminish: replay: " << message << "\n";
  return 1;
}

std::string describe(const CameraIntrinsics& c) {
  char text[256];
  std::snprintf(text, sizeof text, "%dx%d, fx %.6g fy %.6g cx %.6g cy %.6g", c.width, c.height, c.fx, c.fy, c.cx, c.cy);
  std::string s = text;
  if (c.hasDistortion()) {
    s += ", distortion";
    for (double d : c.distortionCoefficients()) {
      std::snprintf(text, sizeof text, " %.6g", d);
      s += text;
    }
  } else {
    s += ", no distortion";
  }
  return s;
}

// Undistorts with the calibration of each frame, rebuilding the maps only when it changes.
class Undistorter {
 public:
  void apply(const CameraIntrinsics& intrinsics, const cv::Mat& in, cv::Mat& out) {
    if (!undistorter_ || !(intrinsics == for_)) {
      undistorter_.emplace(intrinsics);
      for_ = intrinsics;
    }
    undistorter_->undistort(in, out);
  }

 private:
  std::optional<ImageUndistorter> undistorter_;
  CameraIntrinsics for_;
};

int runReplay(const ReplayArgs& a) {
  if (a.loop && a.max_frames <= 0) return fail("--loop never ends by itself: give --max-frames too");
  hal::ReplaySourceOptions options;
  options.kind = a.kind;
  options.intrinsics_file = a.intrinsics_file;
  options.visp_xml = a.visp_xml;
  options.visp_camera = {a.visp_camera, a.visp_distortion};
  options.colmap_image_root = a.image_root;
  if (!a.tum_camera.empty()) {
    auto c = hal::tumFreiburgIntrinsics(a.tum_camera);
    if (!c) return fail(c.error());
    options.intrinsics = *c;
  }
  options.replay.pacing = a.fast ? hal::Pacing::Fast : a.fps > 0 ? hal::Pacing::FixedRate : hal::Pacing::Recorded;
  options.replay.fps = a.fps;
  options.replay.loop = a.loop;
  options.replay.start = a.start;
  if (a.end >= 0) options.replay.end = a.end;

  auto opened = hal::openReplaySource(a.source, options);
  if (!opened) return fail(opened.error());
  hal::ReplaySource& source = **opened;
  if (!a.output.empty()) {
    std::error_code ec;
    fs::create_directories(a.output, ec);
    if (ec) return fail(a.output + ": cannot be created: " + ec.message());
  }

  ImageFrame frame;
  cv::Mat undistorted;
  Undistorter undistorter;
  int64_t frames = 0, with_ground_truth = 0;
  int64_t first_ns = 0, last_ns = 0, first_index = 0, last_index = 0;
  cv::Size size;
  int type = -1;
  bool sizes_vary = false;
  const Clock::time_point started = Clock::now();
  Clock::time_point last_wall = started;
  while (a.max_frames <= 0 || frames < a.max_frames) {
    const hal::ReadStatus status = source.read(frame, std::chrono::milliseconds(1000));
    if (status == hal::ReadStatus::Timeout) continue;
    if (status == hal::ReadStatus::EndOfStream) break;
    if (status != hal::ReadStatus::Frame)
      return fail(std::string(hal::toString(status)) + ": " + source.lastError() + " (after " + std::to_string(frames) +
                  " frames)");
    last_wall = Clock::now();
    if (frames == 0) {
      first_ns = frame.timestamp_ns;
      first_index = frame.source_index;
      size = frame.image.size();
      type = frame.image.type();
    }
    sizes_vary = sizes_vary || frame.image.size() != size || frame.image.type() != type;
    last_ns = frame.timestamp_ns;
    last_index = frame.source_index;
    with_ground_truth += source.groundTruthPose(frame.source_index).has_value();
    ++frames;

    const cv::Mat* image = &frame.image;
    if (a.undistort) {
      const CameraIntrinsics* c = source.intrinsicsOf(frame.source_index);
      if (!c) return fail("--undistort needs intrinsics, and this source has none (give --intrinsics FILE)");
      undistorter.apply(*c, frame.image, undistorted);
      image = &undistorted;
    }
    if (!a.output.empty()) {
      char name[32];
      std::snprintf(name, sizeof name, "%06" PRIu64 ".png", frame.sequence);
      const fs::path file = fs::path(a.output) / name;
      if (!cv::imwrite(file.string(), *image)) return fail(file.string() + ": cannot be written");
    }
    if (a.verbose)
      std::printf("frame %" PRIu64 ": source index %" PRId64 ", t %.3f ms, %dx%d\n", frame.sequence, frame.source_index,
                  frame.timestamp_ns / 1e6, frame.image.cols, frame.image.rows);
  }

  const hal::SourceInfo& info = source.info();
  std::printf("source:       %s %s\n", info.backend.c_str(), info.identity.c_str());
  if (frames == 0) {
    std::printf("frames:       0\n");
    return 0;
  }
  std::printf("frames:       %" PRId64 " (source indices %" PRId64 " to %" PRId64 "), %dx%d %s%s\n", frames,
              first_index, last_index, size.width, size.height, type == CV_8UC1 ? "grey" : "BGR",
              sizes_vary ? " (sizes vary)" : "");
  if (info.intrinsics)
    std::printf("intrinsics:   %s\n", describe(*info.intrinsics).c_str());
  else if (source.intrinsicsOf(first_index))
    std::printf("intrinsics:   per view (first: %s)\n", describe(*source.intrinsicsOf(first_index)).c_str());
  else
    std::printf("intrinsics:   none\n");
  std::printf("ground truth: %" PRId64 " of %" PRId64 " frames\n", with_ground_truth, frames);
  if (frames >= 2) {
    const double interval_ms = (last_ns - first_ns) / 1e6 / double(frames - 1);
    std::printf("timestamps:   %s, mean interval %.3f ms (%.3f fps)\n",
                source.hasRecordedTimestamps() ? "recorded" : "made from the rate (none recorded)", interval_ms,
                interval_ms > 0 ? 1000.0 / interval_ms : 0.0);
  }
  const double wall_s = std::chrono::duration<double>(last_wall - started).count();
  std::printf("played:       %" PRId64 " frames in %.3f s, %.1f fps (%s pacing)\n", frames, wall_s,
              wall_s > 0 ? frames / wall_s : 0.0, hal::toString(source.options().pacing));
  if (a.undistort) std::printf("undistorted:  yes\n");
  if (!a.output.empty()) std::printf("written to:   %s\n", a.output.c_str());
  return 0;
}

}  // namespace

void addReplayCommand(CLI::App& app) {
  auto args = std::make_shared<ReplayArgs>();
  CLI::App* cmd = app.add_subcommand(
      "replay", "Play a recorded source like a camera (dataset folder, image folder or video) and summarise it");
  cmd->add_option("source", args->source,
                  "Path to replay; a kind may prefix it (middlebury:PATH). Kinds: video, image-dir, middlebury, "
                  "nerf, colmap, tum, visp")
      ->required();
  cmd->add_option("--kind", args->kind, "Source kind, instead of detecting it from the path");
  cmd->add_option("--intrinsics", args->intrinsics_file,
                  "Calibration file 'fx fy cx cy [k1 ...]' for sources without one (image folders, videos, TUM)");
  cmd->add_option("--tum-camera", args->tum_camera, "TUM's published Kinect calibration: fr1, fr2 or fr3");
  cmd->add_option("--visp-xml", args->visp_xml, "ViSP camera XML calibrating an image folder");
  cmd->add_option("--visp-camera", args->visp_camera, "Name of the <camera> to take from the ViSP XML");
  cmd->add_flag("--visp-distortion", args->visp_distortion, "Take the ViSP model with distortion (kud)");
  cmd->add_option("--image-root", args->image_root, "Folder the images of a COLMAP model are in");
  CLI::Option* fast = cmd->add_flag("--fast", args->fast, "As fast as possible, not at the recorded rate");
  CLI::Option* fps = cmd->add_option("--fps", args->fps, "Play at this fixed rate (frames per second)");
  fast->excludes(fps);
  cmd->add_flag("--loop", args->loop, "Start again after the last frame (needs --max-frames)");
  cmd->add_option("--start", args->start, "First frame to play: source index from 0 (inclusive)");
  cmd->add_option("--end", args->end, "Frame to stop before: source index (exclusive)");
  cmd->add_flag("--undistort", args->undistort, "Remove lens distortion with the source's calibration");
  cmd->add_option("--output", args->output, "Write the frames to this folder as PNG (000000.png, ...)");
  cmd->add_option("--max-frames", args->max_frames, "Stop after this many frames");
  cmd->add_flag("--verbose", args->verbose, "One line per frame");
  cmd->callback([args] { exitCode() = runReplay(*args); });
}

}  // namespace diminish::tool
