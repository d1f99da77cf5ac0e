// diminish replay-to-v4l2 SOURCE /dev/videoN: feeds a recorded sequence (or any source) into a
// V4L2 output device such as v4l2loopback at its recorded rate (or --fps), looping on request,
// so an installation can be tested without its camera.
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <iostream>
#include <memory>
#include <string>

#include "generated/build_config.h"
#include "hal/camera/open_camera_source.h"
#include "hal/common/pixel_conversion.h"
#include "tools/diminish/commands.h"
#if DIMINISH_HAVE_V4L2
#include "hal/output/v4l2/v4l2_output_sink.h"
#endif

namespace diminish::tool {
namespace {

using Clock = std::chrono::steady_clock;
std::atomic<bool> g_stop{false};
void onSignal(int) { g_stop = true; }

struct FeedArgs {
  std::string source, device;
  bool loop = false;
  double fps = 0;
  int64_t frames = 0;
  std::string pixel_format = "YUYV";
  std::string intrinsics_file;
  bool quiet = false;
};

int fail(const std::string& message) {
  std::cerr << "diminish: replay-to-v4l2: " << message << "\n";
  return 1;
}

int runFeed(const FeedArgs& a) {
#if !DIMINISH_HAVE_V4L2
  return fail("V4L2 output not built (configure with DIMINISH_WITH_V4L2=ON)");
#else
  const auto format = hal::pixelFormatFromName(a.pixel_format);
  if (!format) return fail("unknown pixel format '" + a.pixel_format + "'");
  hal::ReplaySourceOptions replay;
  replay.intrinsics_file = a.intrinsics_file;
  replay.replay.loop = a.loop;
  replay.replay.pacing = a.fps > 0 ? hal::Pacing::FixedRate : hal::Pacing::Recorded;
  replay.replay.fps = a.fps;
  auto opened = hal::openCameraSource(a.source, hal::LiveCameraOptions{}, replay);
  if (!opened) return fail(opened.error());
  hal::CameraSource& source = **opened;

  hal::V4l2OutputOptions out;
  out.device = a.device;
  out.format = *format;
  out.fps = a.fps > 0 ? a.fps : (source.info().nominal_fps > 0 ? source.info().nominal_fps : hal::kDefaultReplayFps);
  auto opened_sink = hal::openV4l2OutputSink(out);
  if (!opened_sink) return fail(opened_sink.error());
  hal::FrameSink& sink = **opened_sink;

  std::signal(SIGINT, onSignal);
  std::signal(SIGTERM, onSignal);
  ImageFrame frame;
  int64_t written = 0;
  const auto started = Clock::now();
  while (!g_stop && (a.frames <= 0 || written < a.frames)) {
    const hal::ReadStatus status = source.read(frame, std::chrono::milliseconds(500));
    if (status == hal::ReadStatus::EndOfStream) break;
    if (status == hal::ReadStatus::Error) return fail(source.lastError());
    if (status != hal::ReadStatus::Frame) continue;
    if (Result<void> written_frame = sink.write(frame); !written_frame) return fail(written_frame.error());
    ++written;
  }
  const double wall = std::chrono::duration<double>(Clock::now() - started).count();
  if (!a.quiet)
    std::printf("fed %lld frames into %s in %.2f s (%.1f fps)\n", static_cast<long long>(written),
                sink.describe().c_str(), wall, wall > 0 ? written / wall : 0.0);
  return written > 0 ? 0 : fail("the source gave no frame");
#endif
}

}  // namespace

void addReplayToV4l2Command(CLI::App& app) {
  auto args = std::make_shared<FeedArgs>();
  CLI::App* cmd = app.add_subcommand(
      "replay-to-v4l2", "Feed a recorded sequence into a V4L2 output device (v4l2loopback) at its recorded rate");
  cmd->add_option("source", args->source, "A recording (diminish record), any replay source, or a camera")->required();
  cmd->add_option("device", args->device, "The output device, /dev/videoN")->required();
  cmd->add_flag("--loop", args->loop, "Start again after the last frame (until Ctrl-C or --frames)");
  cmd->add_option("--fps", args->fps, "Feed at this fixed rate instead of the recorded one");
  cmd->add_option("--frames", args->frames, "Stop after this many frames");
  cmd->add_option("--pixel-format", args->pixel_format, "YUYV (default), UYVY, NV12, GREY, RGB24 or BGR24")
      ->capture_default_str();
  cmd->add_option("--intrinsics", args->intrinsics_file, "Calibration file for sources without one");
  cmd->add_flag("--quiet", args->quiet, "No summary line");
  cmd->callback([args] { exitCode() = runFeed(*args); });
}

}  // namespace diminish::tool
