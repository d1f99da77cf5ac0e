// diminish record SOURCE DIR: captures any source (a V4L2 or libcamera camera, or a replay) to an
// image sequence that the replay readers play back at its recorded times, with the camera's
// identity and calibration beside it, so an installation can be captured once and replayed
// (`diminish replay-to-v4l2`) without its camera.
//
// DIR/000000.png ...   the frames (grey stays grey)
// DIR/rgb.txt          `seconds filename` per frame (TUM layout: `diminish replay DIR` reads it)
// DIR/intrinsics.txt   `fx fy cx cy k1 ...` when the calibration is known (--intrinsics FILE on replay)
// DIR/recording.json   source spec, backend, identity, stream, rate, frame count, calibration
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "generated/build_config.h"
#include "hal/camera/open_camera_source.h"
#include "hal/output/file/file_sinks.h"
#include "tools/diminish/commands.h"

namespace diminish::tool {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

std::atomic<bool> g_stop{false};
void onSignal(int) { g_stop = true; }

struct RecordArgs {
  std::string source, dir;
  int64_t frames = 0;       // 0: until the source ends or Ctrl-C
  double duration_s = 0;    // 0: no limit
  double wait_camera_s = 10;
  std::string intrinsics_file;
  std::string image_format = "png";
  int width = 640, height = 480;
  double fps = 30;
  std::string pixel_format;
  bool lock_controls = false;
  bool quiet = false;
};

int fail(const std::string& message) {
  std::cerr << "diminish: record: " << message << "\n";
  return 1;
}

nlohmann::json intrinsicsJson(const CameraIntrinsics& c) {
  return {{"width", c.width}, {"height", c.height}, {"fx", c.fx}, {"fy", c.fy}, {"cx", c.cx}, {"cy", c.cy},
          {"distortion", c.distortionCoefficients()}};
}

void writeIntrinsicsText(const fs::path& file, const CameraIntrinsics& c) {
  std::FILE* f = std::fopen(file.c_str(), "w");
  if (!f) return;
  std::fprintf(f, "# fx fy cx cy [k1 k2 p1 p2 k3 ...] (OpenCV), for %dx%d images\n%.10g %.10g %.10g %.10g", c.width,
               c.height, c.fx, c.fy, c.cx, c.cy);
  if (c.hasDistortion())
    for (double d : c.distortionCoefficients()) std::fprintf(f, " %.10g", d);
  std::fprintf(f, "\n");
  std::fclose(f);
}

int runRecord(const RecordArgs& a) {
  hal::LiveCameraOptions live;
  live.width = a.width;
  live.height = a.height;
  live.fps = a.fps;
  live.pixel_format = a.pixel_format;
  hal::ReplaySourceOptions replay;
  replay.intrinsics_file = a.intrinsics_file;
  replay.replay.pacing = hal::Pacing::Fast;  // recording a replay: no need to wait for its times
  auto opened = hal::openCameraSource(a.source, live, replay);
  if (!opened) return fail(opened.error());
  hal::CameraSource& source = **opened;

  auto opened_sink = hal::ImageSequenceSink::open(a.dir, a.image_format);
  if (!opened_sink) return fail(opened_sink.error());
  std::unique_ptr<hal::ImageSequenceSink>& sink = *opened_sink;

  if (a.lock_controls) {
    for (const std::string& missing : source.lockControls())
      std::cerr << "diminish: record: the camera has no " << missing << " control to lock\n";
  }
  std::signal(SIGINT, onSignal);
  std::signal(SIGTERM, onSignal);

  const auto started = Clock::now();
  auto last_frame_or_start = started;
  bool reported_missing = false;
  int64_t first_ns = 0, last_ns = 0;
  ImageFrame frame;
  int rc = 0;
  std::string ended = "stopped";
  while (!g_stop) {
    if (a.frames > 0 && int64_t(sink->frames()) >= a.frames) {
      ended = "frame count reached";
      break;
    }
    if (a.duration_s > 0 && Clock::now() - started > std::chrono::duration<double>(a.duration_s)) {
      ended = "duration reached";
      break;
    }
    const hal::ReadStatus status = source.read(frame, std::chrono::milliseconds(200));
    if (status == hal::ReadStatus::EndOfStream) {
      ended = "end of the source";
      break;
    }
    if (status == hal::ReadStatus::Error) {
      rc = fail(source.lastError());
      break;
    }
    if (status != hal::ReadStatus::Frame) {
      if (status == hal::ReadStatus::NoCamera && !reported_missing) {
        std::cerr << "diminish: record: no camera yet (" << source.lastError() << "); waiting\n";
        reported_missing = true;
      }
      if (Clock::now() - last_frame_or_start > std::chrono::duration<double>(a.wait_camera_s)) {
        rc = fail("no frame for " + std::to_string(a.wait_camera_s) + " s: " + std::string(hal::toString(status)) +
                  (source.lastError().empty() ? "" : " (" + source.lastError() + ")"));
        break;
      }
      continue;
    }
    last_frame_or_start = Clock::now();
    reported_missing = false;
    if (sink->frames() == 0) first_ns = frame.timestamp_ns;
    last_ns = frame.timestamp_ns;
    if (Result<void> written = sink->write(frame); !written) {
      rc = fail(written.error());
      break;
    }
  }
  frame = ImageFrame{};  // give the device its buffer back before unlocking
  if (a.lock_controls) source.unlockControls();

  const hal::SourceInfo& info = source.info();
  nlohmann::json meta = {{"format", "diminish-recording"},
                         {"version", 1},
                         {"diminish", DIMINISH_VERSION},
                         {"source", a.source},
                         {"backend", info.backend},
                         {"identity", info.identity},
                         {"stream", info.stream},
                         {"nominal_fps", info.nominal_fps},
                         {"frames", sink->frames()},
                         {"first_timestamp_ns", first_ns},
                         {"last_timestamp_ns", last_ns},
                         {"images", "rgb.txt"}};
  if (info.intrinsics) {
    meta["intrinsics"] = intrinsicsJson(*info.intrinsics);
    writeIntrinsicsText(fs::path(a.dir) / "intrinsics.txt", *info.intrinsics);
  }
  std::ofstream(fs::path(a.dir) / "recording.json") << meta.dump(2) << "\n";
  const double span = sink->frames() > 1 ? (last_ns - first_ns) * 1e-9 : 0;
  if (!a.quiet)
    std::printf("recorded %llu frames (%s) from %s [%s] over %.3f s into %s\n",
                static_cast<unsigned long long>(sink->frames()), ended.c_str(), info.identity.c_str(),
                info.stream.empty() ? info.backend.c_str() : info.stream.c_str(), span, a.dir.c_str());
  if (rc == 0 && sink->frames() == 0) return fail("no frame was recorded");
  return rc;
}

}  // namespace

void addRecordCommand(CLI::App& app) {
  auto args = std::make_shared<RecordArgs>();
  CLI::App* cmd = app.add_subcommand(
      "record", "Record a camera (or any source) to an image sequence with timestamps, identity and calibration");
  cmd->add_option("source", args->source,
                  "v4l2:/dev/v4l/by-id/..., v4l2:card=NAME, v4l2:bus=INFO, libcamera:ID, or a replay source")
      ->required();
  cmd->add_option("dir", args->dir, "Folder to write (created; must not hold a recording already)")->required();
  cmd->add_option("--frames", args->frames, "Stop after this many frames (default: until the source ends or Ctrl-C)");
  cmd->add_option("--duration", args->duration_s, "Stop after this many seconds");
  cmd->add_option("--wait-camera", args->wait_camera_s, "Give up after this many seconds without a frame")
      ->capture_default_str();
  cmd->add_option("--intrinsics", args->intrinsics_file, "Calibration file 'fx fy cx cy [k1 ...]' to record with");
  cmd->add_option("--image-format", args->image_format, "png (lossless, default), ppm (fastest) or jpg")
      ->check(CLI::IsMember({"png", "ppm", "pgm", "jpg"}));
  cmd->add_option("--width", args->width, "Live cameras: requested width")->capture_default_str();
  cmd->add_option("--height", args->height, "Live cameras: requested height")->capture_default_str();
  cmd->add_option("--fps", args->fps, "Live cameras: requested frame rate")->capture_default_str();
  cmd->add_option("--pixel-format", args->pixel_format, "Live cameras: YUYV, UYVY, NV12, GREY, RGB24, BGR24, MJPEG");
  cmd->add_flag("--lock-controls", args->lock_controls,
                "Lock exposure, gain, white balance and focus while recording (restored at the end)");
  cmd->add_flag("--quiet", args->quiet, "No summary line");
  cmd->callback([args] { exitCode() = runRecord(*args); });
}

}  // namespace diminish::tool
