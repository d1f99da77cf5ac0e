// The frame path of diminishd: a capture thread that reads the camera (with a reopen loop when it
// is missing) into a freshest-frame slot, and a render thread that owns the EGL context and runs,
// per frame, passthrough, the pre-observation capture session or the diminish pipeline, then
// writes the output frame. The event loop drives it with commands that run on the render thread
// between frames, and hears back through Listener calls posted to the loop thread.
#pragma once

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <opencv2/core.hpp>

#include "algo/calib/calibration_session.h"
#include "algo/capture/capture_session.h"
#include "algo/core/frame_range.h"
#include "algo/diminish/diminish_pipeline.h"
#include "config/settings.h"
#include "daemon/event_loop.h"
#include "daemon/frame_slot.h"
#include "daemon/preview_feed.h"
#include "hal/camera/camera_source.h"
#include "hal/camera/open_camera_source.h"
#include "hal/camera/replay/open_replay_source.h"

namespace diminish::hal {
class FrameSink;
class GpuContext;
}  // namespace diminish::hal

namespace diminish::daemon {

enum class EngineMode { Passthrough, Capture, Diminish, Calibrate };

struct EngineConfig {
  std::string source;        // camera spec or replay spec
  std::string intrinsics;    // calibration file for a source that has none; may be empty
  int width = 640, height = 480;
  double fps = 30;
  bool step = false;         // replay every frame in order, only while capturing or diminishing
  bool loop = true;
  int64_t range_begin = 0;
  std::optional<int64_t> range_end;
  std::string output = "null";
  uint64_t output_max_bytes = 0;  // file outputs stop writing past this (0: no limit)
  GpuConfig gpu;
  CaptureOptions capture;
  DiminishOptions diminish;
  RenderSettings render;
};

// What the camera is doing, as the loop reports it.
struct SourceReport {
  enum class Kind { Opened, Missing, Ended, Error } kind = Kind::Missing;
  std::string message;  // backend + identity when opened, else why not
};

struct CaptureReport {
  CaptureProgress progress;
  uint64_t frames = 0;  // fed to the session since it started
};

struct Snapshot {
  cv::Mat input, output;  // input: the live frame (undistorted while diminishing), output: what was shown
  int64_t source_index = -1;
  uint64_t sequence = 0;
  bool diminished = false;
  std::string pipeline_state;
};

// Called on the loop thread.
class EngineListener {
 public:
  virtual ~EngineListener() = default;
  virtual void onSource(const SourceReport& report) = 0;
  virtual void onGpu(bool available, const std::string& message) = 0;
  virtual void onCaptureProgress(const CaptureReport& report) = 0;
  virtual void onDiminishState(DiminishState state) = 0;
  virtual void onOutputError(const std::string& message) = 0;
  virtual void onCalibrationProgress(const calib::CalibrationProgress& progress) = 0;
};

class Engine {
 public:
  Engine(EngineConfig config, EventLoop& loop, EngineListener& listener);
  ~Engine();  // stops both threads
  void start();
  void stop();
  // Preview frames for the setup page go to `feed` (set before start(); it outlives the engine).
  void setPreview(PreviewFeed* feed) { preview_ = feed; }

  // Loop-thread commands. Each runs on the render thread between frames; callbacks come back on
  // the loop thread.
  void setMode(EngineMode mode);
  // A replayed source starts again on `range` (reopened by the capture thread, which then reports
  // Opened, and Ended at its end). Only for replays: the caller checks isReplay().
  void replay(FrameRange range);
  bool isReplay() const { return !hal::isLiveCameraSpec(config_.source); }
  // Starts a capture session (passthrough output while it runs); `done` gets an error when the
  // camera has no calibration yet, else an empty string.
  void startCapture(std::function<void(std::string error)> done);
  // Ends the session and hands it over (null when none ran) for the model to be built elsewhere.
  void stopCapture(std::function<void(std::shared_ptr<CaptureSession>)> done);
  void cancelCapture();
  // Calibration mode: a board is looked for in every third frame (detection allocates; it is not
  // for every displayed frame); `done` as for startCapture.
  void startCalibration(calib::SessionOptions options, std::function<void(std::string error)> done);
  void stopCalibration(std::function<void(std::shared_ptr<calib::CalibrationSession>)> done);
  void cancelCalibration();
  // A new calibration (from the calibrate command) replaces the camera's.
  void setCamera(const CameraIntrinsics& camera);
  void setModel(std::shared_ptr<const TexturedModel> model);
  void setRois(std::vector<Roi> rois);
  // Places an ROI through the last IBR depth (the pipeline must have tracked): `place` runs on the
  // render thread with the pipeline; `done` gets the ROI, or why there is none.
  using RoiPlacement = std::function<std::optional<Roi>(const DiminishPipeline&)>;
  void placeRoi(RoiPlacement place, std::function<void(std::optional<Roi>, std::string error)> done);
  // The last frame in and out (nullopt before the first frame).
  void snapshot(std::function<void(std::optional<Snapshot>)> done);

  // The degraded conditions, shown on the output (a line of text over the frame; a dark frame with
  // it once a second while no camera delivers). Empty: nothing shown.
  void setBanner(const std::string& text);

  // Thread-safe figures for status.
  uint64_t framesRead() const { return frames_read_; }
  uint64_t framesProcessed() const { return frames_processed_; }
  uint64_t framesDiminished() const { return frames_diminished_; }
  uint64_t framesDropped() const { return slot_.dropped(); }
  uint64_t framesLost() const { return frames_lost_; }            // while diminishing, without a pose
  uint64_t relocalizations() const { return relocalizations_; }   // poses found again from the keyframes
  uint64_t framesSkipped() const { return frames_skipped_; }  // unreadable frames a replay passed over
  // A still camera's model: how far (pixels, mean over the image's corners and centre) the last
  // tracked view has moved from where it was captured (a knock of the camera); negative when
  // unknown or the model is not a still camera's.
  double stillViewShiftPx() const { return still_view_shift_px_; }
  // A still or pan-tilt camera's model: the zoom tracked on the last frame with a pose (the
  // live focal length over the calibration's); 0 for other models or before one.
  double focalScale() const { return focal_scale_; }
  std::optional<CameraIntrinsics> camera() const;
  double lastFrameMs() const { return last_frame_ms_; }
  // Per-frame processing time over the last kLatencyWindow frames (0 before the first frame).
  struct LatencySummary {
    size_t frames = 0;  // in the window
    double p50_ms = 0, p99_ms = 0, max_ms = 0;
  };
  LatencySummary latency() const;
  // The renderer's keyframe texture cache (colour + depth layers), 0 without a diminish pipeline.
  size_t textureBytes() const { return texture_bytes_; }
  std::string outputDescription() const;
  std::string gpuDescription() const;
  // The render thread went round its loop recently (watchdog).
  bool renderAlive(std::chrono::milliseconds within) const;

 private:
  struct RenderState;
  void captureLoop();
  void renderLoop();
  void onRender(std::function<void(RenderState&)> task);
  void notify(std::function<void(EngineListener&)> call);
  Result<std::unique_ptr<hal::CameraSource>> openSource();
  bool waitForWanted();
  void setWanted(bool wanted);
  void offerPreview(RenderState& s, const ImageFrame& shown, const DiminishFrameResult* diminished);

  EngineConfig config_;
  EventLoop& loop_;
  EngineListener& listener_;
  FrameSlot slot_;
  std::atomic<bool> quit_{false}, frames_wanted_{false};
  std::mutex wanted_mutex_;  // guards the two below, and frames_wanted_ changes (no lost wake-up)
  std::condition_variable wanted_cv_;
  std::optional<FrameRange> replay_request_;

  std::mutex tasks_mutex_;
  std::deque<std::function<void(RenderState&)>> tasks_;

  mutable std::mutex info_mutex_;
  std::optional<CameraIntrinsics> camera_;
  std::string output_description_, gpu_description_, banner_;

  std::atomic<uint64_t> frames_read_{0}, frames_processed_{0}, frames_diminished_{0}, frames_skipped_{0};
  std::atomic<uint64_t> frames_lost_{0}, relocalizations_{0};
  PreviewFeed* preview_ = nullptr;
  static constexpr size_t kMaxSkipReports = 8;
  std::set<std::string> skipped_reported_;  // capture thread only
  std::atomic<double> last_frame_ms_{0};
  std::atomic<double> still_view_shift_px_{-1};
  std::atomic<double> focal_scale_{0};
  // A fixed ring (no allocation per frame), copied and sorted only when status asks.
  static constexpr size_t kLatencyWindow = 512;
  mutable std::mutex latency_mutex_;
  std::array<float, kLatencyWindow> latency_ms_{};
  size_t latency_count_ = 0;  // frames ever recorded
  std::atomic<size_t> texture_bytes_{0};
  std::atomic<int64_t> render_heartbeat_ns_{0};
  std::thread capture_thread_, render_thread_;
};

}  // namespace diminish::daemon
