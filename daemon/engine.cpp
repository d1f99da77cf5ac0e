#include "daemon/engine.h"

#include <algorithm>
#include <cmath>
#include <condition_variable>
#include <filesystem>

#include <opencv2/imgproc.hpp>

#include "config/option_mapping.h"
#include "hal/camera/datasets/readers.h"
#include "hal/camera/open_camera_source.h"
#include "hal/common/monotonic_clock.h"
#include "hal/gpu/gpu_context.h"
#include "hal/output/frame_sink.h"
#include "hal/output/open_frame_sink.h"

namespace diminish::daemon {

namespace {

using Clock = std::chrono::steady_clock;

}  // namespace

struct Engine::RenderState {
  EngineMode mode = EngineMode::Passthrough;
  std::unique_ptr<hal::GpuContext> gpu;
  std::unique_ptr<hal::FrameSink> sink;
  std::shared_ptr<const TexturedModel> model;
  std::unique_ptr<DiminishPipeline> pipeline;  // for `model`, made when first needed
  bool pipeline_failed = false;
  std::vector<Roi> rois;
  std::shared_ptr<CaptureSession> session;
  uint64_t session_frames = 0;
  std::shared_ptr<calib::CalibrationSession> calibration;
  uint64_t calibration_frames = 0;
  size_t calibration_accepted = 0;
  ImageFrame frame;
  cv::Mat output, shown_with_banner;
  std::string banner;
  Clock::time_point last_blank{};
  bool have_frame = false, last_diminished = false;
  std::string last_state = "off";
  std::optional<DiminishState> reported_state;
  bool output_failed = false;
};

Engine::Engine(EngineConfig config, EventLoop& loop, EngineListener& listener)
    : config_(std::move(config)), loop_(loop), listener_(listener) {}

Engine::~Engine() { stop(); }

Engine::LatencySummary Engine::latency() const {
  std::array<float, kLatencyWindow> window;
  size_t n = 0;
  {
    std::lock_guard lock(latency_mutex_);
    n = std::min(latency_count_, kLatencyWindow);
    std::copy_n(latency_ms_.begin(), n, window.begin());
  }
  LatencySummary summary;
  if (n == 0) return summary;
  std::sort(window.begin(), window.begin() + n);
  auto at = [&](double q) { return double(window[std::min(n - 1, size_t(q * double(n - 1) + 0.5))]); };
  summary.frames = n;
  summary.p50_ms = at(0.50);
  summary.p99_ms = at(0.99);
  summary.max_ms = double(window[n - 1]);
  return summary;
}

void Engine::start() {
  render_heartbeat_ns_ = hal::monotonicNowNs();
  render_thread_ = std::thread([this] { renderLoop(); });
  capture_thread_ = std::thread([this] { captureLoop(); });
}

void Engine::stop() {
  {
    std::lock_guard lock(wanted_mutex_);  // under the mutex: the capture thread cannot miss it
    quit_ = true;
  }
  wanted_cv_.notify_all();
  slot_.close();
  if (capture_thread_.joinable()) capture_thread_.join();
  if (render_thread_.joinable()) render_thread_.join();
}

void Engine::notify(std::function<void(EngineListener&)> call) {
  loop_.post([this, call = std::move(call)] { call(listener_); });
}

void Engine::onRender(std::function<void(RenderState&)> task) {
  {
    std::lock_guard lock(tasks_mutex_);
    tasks_.push_back(std::move(task));
  }
  slot_.wake();
}

std::optional<CameraIntrinsics> Engine::camera() const {
  std::lock_guard lock(info_mutex_);
  return camera_;
}
void Engine::setBanner(const std::string& text) {
  std::lock_guard lock(info_mutex_);
  banner_ = text;
}

std::string Engine::outputDescription() const {
  std::lock_guard lock(info_mutex_);
  return output_description_;
}
std::string Engine::gpuDescription() const {
  std::lock_guard lock(info_mutex_);
  return gpu_description_;
}
bool Engine::renderAlive(std::chrono::milliseconds within) const {
  return hal::monotonicNowNs() - render_heartbeat_ns_.load() < std::chrono::duration_cast<std::chrono::nanoseconds>(within).count();
}

// ---- capture thread ----

Result<std::unique_ptr<hal::CameraSource>> Engine::openSource() {
  hal::ReplaySourceOptions replay;
  replay.intrinsics_file = config_.intrinsics;
  // A file that is not there yet (calibration pending) is not an error for the replay either.
  if (!config_.intrinsics.empty() && !std::filesystem::exists(config_.intrinsics)) replay.intrinsics_file.clear();
  replay.replay.pacing = config_.step ? hal::Pacing::Fast : hal::Pacing::Recorded;
  replay.replay.loop = config_.loop && !config_.step;
  replay.replay.start = config_.range_begin;
  replay.replay.end = config_.range_end;
  hal::LiveCameraOptions live;
  live.width = config_.width;
  live.height = config_.height;
  live.fps = config_.fps;
  return hal::openCameraSource(config_.source, live, replay);
}

bool Engine::waitForWanted() {
  std::unique_lock lock(wanted_mutex_);
  wanted_cv_.wait(lock, [this] { return quit_ || frames_wanted_ || replay_request_; });
  return !quit_;
}

void Engine::captureLoop() {
  std::unique_ptr<hal::CameraSource> source;
  ImageFrame frame;
  std::string last_problem;
  bool ended = false, calibrated = false, reopened_pending = false;
  const auto announceOpened = [this](const hal::CameraSource& opened) {
    const std::string what = opened.info().backend + ":" + opened.info().identity;
    notify([what](EngineListener& l) { l.onSource({SourceReport::Kind::Opened, what}); });
  };
  const auto pause = [this](std::chrono::milliseconds how_long) {
    std::unique_lock lock(wanted_mutex_);
    wanted_cv_.wait_for(lock, how_long, [this] { return quit_ || replay_request_; });
  };
  while (!quit_) {
    std::optional<FrameRange> replay;
    {
      std::lock_guard lock(wanted_mutex_);
      replay.swap(replay_request_);
    }
    if (replay) {  // the replay command: play the sequence again, on this range
      config_.range_begin = replay->begin;
      config_.range_end = replay->end;
      source.reset();
      ended = false;
      last_problem.clear();
      reopened_pending = false;
    }
    if (!source) {
      Result<std::unique_ptr<hal::CameraSource>> opened = openSource();
      if (!opened) {
        const std::string error = opened.error();
        if (error != last_problem) notify([error](EngineListener& l) { l.onSource({SourceReport::Kind::Missing, error}); });
        last_problem = error;
        pause(std::chrono::milliseconds(1000));  // the reopen loop
        continue;
      }
      source = std::move(*opened);
      calibrated = false;
      if (source->info().intrinsics) {  // known before any frame (a step replay reads none until asked)
        std::lock_guard lock(info_mutex_);
        camera_ = source->info().intrinsics;
      }
      // A device that opens but then gives no frame (unplugged, or a backend that opens lazily)
      // must not flap opened/missing once a second: once it has failed, it counts as back only
      // when a frame arrives.
      if (last_problem.empty()) announceOpened(*source);
      else reopened_pending = true;
    }
    if (ended) {
      pause(std::chrono::milliseconds(200));
      continue;
    }
    if (config_.step && !frames_wanted_) {
      if (!waitForWanted()) break;
      continue;
    }
    const hal::ReadStatus status = source->read(frame, std::chrono::milliseconds(500));
    if (status == hal::ReadStatus::Frame) {
      if (reopened_pending) {
        reopened_pending = false;
        last_problem.clear();
        announceOpened(*source);
      }
      ++frames_read_;
      if (!calibrated) {
        calibrated = true;
        std::optional<CameraIntrinsics> k = source->info().intrinsics;
        std::string problem;
        if (!k && !config_.intrinsics.empty() && std::filesystem::exists(config_.intrinsics)) {
          auto read = hal::readIntrinsicsText(config_.intrinsics, frame.image.size());
          if (read) k = *read;
          else problem = read.error();
        }
        if (k && (k->width != frame.image.cols || k->height != frame.image.rows))
          problem = "the calibration is for " + std::to_string(k->width) + "x" + std::to_string(k->height) + ", the camera gives " +
                    std::to_string(frame.image.cols) + "x" + std::to_string(frame.image.rows);
        if (!problem.empty()) {
          k.reset();
          notify([problem](EngineListener& l) { l.onSource({SourceReport::Kind::Error, "calibration: " + problem}); });
        }
        std::lock_guard lock(info_mutex_);
        camera_ = k;
      }
      if (!slot_.put(frame, config_.step)) break;
      continue;
    }
    if (status == hal::ReadStatus::Timeout) continue;
    if (status == hal::ReadStatus::Skipped) {
      // Counted always, told once per frame (a looping replay meets the same file every pass),
      // and at most a few times in all: the camera is fine, one recorded frame is not.
      ++frames_skipped_;
      const std::string why = source->lastError();
      if (skipped_reported_.size() < kMaxSkipReports && skipped_reported_.insert(why).second) {
        const bool last = skipped_reported_.size() == kMaxSkipReports;
        notify([why, last](EngineListener& l) {
          l.onSource({SourceReport::Kind::Error, why + (last ? " (further skipped frames are only counted)" : "")});
        });
      }
      continue;
    }
    if (status == hal::ReadStatus::EndOfStream) {
      ended = true;
      if (config_.step) slot_.waitEmpty();  // the last frame is taken before the end is told
      notify([](EngineListener& l) { l.onSource({SourceReport::Kind::Ended, "end of the replayed sequence"}); });
      continue;
    }
    // NoCamera or Error: drop it and go round the reopen loop.
    const std::string why = std::string(hal::toString(status)) + ": " + source->lastError();
    if (why != last_problem) notify([why](EngineListener& l) { l.onSource({SourceReport::Kind::Missing, why}); });
    last_problem = why;
    source.reset();
    pause(std::chrono::milliseconds(1000));
  }
}

// ---- render thread ----

void Engine::setWanted(bool wanted) {
  {
    std::lock_guard lock(wanted_mutex_);
    frames_wanted_ = wanted;
  }
  wanted_cv_.notify_all();
}

void Engine::setMode(EngineMode mode) {
  if (mode == EngineMode::Passthrough) setWanted(false);  // a step replay stops reading at once
  onRender([this, mode](RenderState& s) {
    if (s.pipeline && (mode == EngineMode::Diminish) != (s.mode == EngineMode::Diminish))
      s.pipeline->setEnabled(mode == EngineMode::Diminish);
    // The daemon forgets the pipeline's state when it leaves diminishing: the first frame after
    // coming back reports it again, even when it is the state it had before.
    if (mode == EngineMode::Diminish && s.mode != EngineMode::Diminish) s.reported_state.reset();
    s.mode = mode;
    // A step replay reads its next frame only once the mode that takes it is in force here, so
    // its first frame is never shown in passthrough: the same recipe builds the same model.
    if (mode != EngineMode::Passthrough) setWanted(true);
  });
}

void Engine::replay(FrameRange range) {
  {
    std::lock_guard lock(wanted_mutex_);
    replay_request_ = range;
  }
  wanted_cv_.notify_all();
}

void Engine::startCapture(std::function<void(std::string)> done) {
  onRender([this, done = std::move(done)](RenderState& s) {
    std::string error;
    const auto k = camera();
    if (!k) {
      error = "the camera has no calibration (set daemon.intrinsics or run calibrate), or no frame arrived yet";
    } else {
      try {
        s.session = std::make_shared<CaptureSession>(*k, config_.capture);
        s.session_frames = 0;
      } catch (const std::exception& e) {
        error = e.what();
      }
    }
    loop_.post([done, error] { done(error); });
  });
}

void Engine::stopCapture(std::function<void(std::shared_ptr<CaptureSession>)> done) {
  onRender([this, done = std::move(done)](RenderState& s) {
    std::shared_ptr<CaptureSession> session = std::move(s.session);
    s.session.reset();
    loop_.post([done, session] { done(session); });
  });
}

void Engine::cancelCapture() {
  onRender([](RenderState& s) { s.session.reset(); });
}

void Engine::startCalibration(calib::SessionOptions options, std::function<void(std::string)> done) {
  onRender([this, options, done = std::move(done)](RenderState& s) {
    std::string error;
    try {
      s.calibration = std::make_shared<calib::CalibrationSession>(options);
      s.calibration_frames = 0;
      s.calibration_accepted = 0;
    } catch (const std::exception& e) {
      error = e.what();
    }
    loop_.post([done, error] { done(error); });
  });
}

void Engine::stopCalibration(std::function<void(std::shared_ptr<calib::CalibrationSession>)> done) {
  onRender([this, done = std::move(done)](RenderState& s) {
    std::shared_ptr<calib::CalibrationSession> session = std::move(s.calibration);
    s.calibration.reset();
    loop_.post([done, session] { done(session); });
  });
}

void Engine::cancelCalibration() {
  onRender([](RenderState& s) { s.calibration.reset(); });
}

void Engine::setCamera(const CameraIntrinsics& camera) {
  {
    std::lock_guard lock(info_mutex_);
    camera_ = camera;
  }
  onRender([](RenderState& s) {
    s.pipeline.reset();  // made again with the new camera when next needed
    s.pipeline_failed = false;
  });
}

void Engine::setModel(std::shared_ptr<const TexturedModel> model) {
  onRender([this, model](RenderState& s) {
    s.pipeline.reset();  // it refers to the old model
    s.pipeline_failed = false;
    s.model = model;
    still_view_shift_px_ = -1;
    focal_scale_ = 0;
    s.reported_state.reset();
  });
}

void Engine::setRois(std::vector<Roi> rois) {
  if (preview_) preview_->setRois(rois);
  onRender([rois](RenderState& s) {
    s.rois = rois;
    if (s.pipeline) s.pipeline->setRois(rois);
  });
}

void Engine::placeRoi(RoiPlacement place, std::function<void(std::optional<Roi>, std::string error)> done) {
  onRender([this, place = std::move(place), done = std::move(done)](RenderState& s) {
    std::optional<Roi> roi;
    std::string error;
    if (!s.pipeline) {
      error = "no pose: turn diminish on and let it track first";
    } else {
      try {
        roi = place(*s.pipeline);
        if (!roi) error = "no pose yet, or no model surface under that pixel";
      } catch (const std::exception& e) {
        error = e.what();
      }
    }
    loop_.post([done, roi, error] { done(roi, error); });
  });
}

void Engine::snapshot(std::function<void(std::optional<Snapshot>)> done) {
  onRender([this, done = std::move(done)](RenderState& s) {
    std::optional<Snapshot> shot;
    if (s.have_frame) {
      shot.emplace();
      const bool dim = s.mode == EngineMode::Diminish && s.pipeline && !s.pipeline->undistorted().empty();
      shot->input = (dim ? s.pipeline->undistorted() : s.frame.image).clone();
      shot->output = (s.output.empty() ? s.frame.image : s.output).clone();
      shot->source_index = s.frame.source_index;
      shot->sequence = s.frame.sequence;
      shot->diminished = dim && s.last_diminished;
      shot->pipeline_state = dim ? s.last_state : "off";
    }
    loop_.post([done, shot] { done(shot); });
  });
}

// The views someone watches on the setup page, each at most preview_fps times a second: a copy
// into the feed's reused buffer, nothing more (the feed encodes on its own thread).
void Engine::offerPreview(RenderState& s, const ImageFrame& shown, const DiminishFrameResult* r) {
  const int64_t now = hal::monotonicNowNs();
  DiminishPipeline* pipeline = r ? s.pipeline.get() : nullptr;
  std::optional<PreviewFeed::Pose> at;
  if (pipeline && r->pose) at = PreviewFeed::Pose{*r->pose, pipeline->view()};
  const cv::Mat& input = pipeline && !pipeline->undistorted().empty() ? pipeline->undistorted() : s.frame.image;
  if (preview_->wants(PreviewView::Output, now)) preview_->offer(PreviewView::Output, now, shown.image, cv::Mat(), at);
  if (preview_->wants(PreviewView::Input, now)) preview_->offer(PreviewView::Input, now, input, cv::Mat(), at);
  if (pipeline && preview_->wants(PreviewView::Ibr, now) && pipeline->ibr().valid()) {
    const IbrFrame& ibr = pipeline->ibr();
    preview_->offer(PreviewView::Ibr, now, ibr.colour, cv::Mat(), PreviewFeed::Pose{ibr.pose, ibr.intrinsics});
  }
  if (preview_->wants(PreviewView::Mask, now))
    preview_->offer(PreviewView::Mask, now, input, pipeline ? pipeline->mask() : cv::Mat(), at);
}

void Engine::renderLoop() {
  RenderState s;
  // The GL context belongs to this thread for its whole life.
  try {
    s.gpu = makeGpuContext(config_.gpu);
    const auto& info = s.gpu->info();
    {
      std::lock_guard lock(info_mutex_);
      gpu_description_ = info.gl_renderer + " (" + info.device + ")";
    }
    const std::string what = info.gl_renderer + " via " + info.device;
    notify([what](EngineListener& l) { l.onGpu(true, what); });
  } catch (const std::exception& e) {
    const std::string why = e.what();
    notify([why](EngineListener& l) { l.onGpu(false, why); });
  }
  {
    hal::OutputLimits limits;
    limits.max_file_bytes = config_.output_max_bytes;
    Result<std::unique_ptr<hal::FrameSink>> opened = hal::openFrameSink(config_.output, limits);
    if (!opened) {
      const std::string error = opened.error();
      notify([error](EngineListener& l) { l.onOutputError(error); });
    } else {
      s.sink = std::move(*opened);
      std::lock_guard lock(info_mutex_);
      output_description_ = s.sink->describe();
    }
  }

  ImageFrame incoming;
  while (!quit_) {
    render_heartbeat_ns_ = hal::monotonicNowNs();
    std::deque<std::function<void(RenderState&)>> tasks;
    {
      std::lock_guard lock(tasks_mutex_);
      tasks.swap(tasks_);
    }
    for (auto& task : tasks) task(s);
    {
      std::lock_guard lock(info_mutex_);
      if (s.banner != banner_) s.banner = banner_;
    }
    if (!slot_.take(incoming, std::chrono::milliseconds(200))) {
      // No frames (no camera, or a replay that ended): the output says why, once a second.
      if (s.sink && !s.banner.empty() && Clock::now() - s.last_blank > std::chrono::seconds(1)) {
        s.last_blank = Clock::now();
        const cv::Size size = s.have_frame ? s.frame.image.size() : cv::Size(640, 480);
        s.shown_with_banner.create(size, CV_8UC3);
        s.shown_with_banner.setTo(cv::Scalar(32, 32, 32));
        cv::putText(s.shown_with_banner, s.banner, {8, size.height / 2}, cv::FONT_HERSHEY_SIMPLEX, 0.5, {255, 255, 255}, 1,
                    cv::LINE_AA);
        ImageFrame blank;
        blank.image = s.shown_with_banner;
        s.sink->write(blank);
      }
      continue;
    }
    std::swap(incoming, s.frame);
    s.have_frame = true;
    const auto begin = Clock::now();

    const ImageFrame* shown = &s.frame;
    ImageFrame result;
    DiminishFrameResult r;
    if (s.mode == EngineMode::Capture && s.session) {
      const CaptureProgress p = s.session->feed(s.frame);
      ++s.session_frames;
      if (p.state_changed || p.keyframe_inserted || s.session_frames % 15 == 0) {
        CaptureReport report{p, s.session_frames};
        notify([report](EngineListener& l) { l.onCaptureProgress(report); });
      }
      s.output.release();
    } else if (s.mode == EngineMode::Calibrate && s.calibration) {
      if (s.calibration_frames++ % 3 == 0) {
        try {
          s.calibration->feed(s.frame);
        } catch (const std::exception& e) {
          const std::string why = std::string("calibration: ") + e.what();
          notify([why](EngineListener& l) { l.onOutputError(why); });
          s.calibration.reset();
        }
        if (s.calibration) {
          const calib::CalibrationProgress& p = s.calibration->progress();
          if (p.accepted != s.calibration_accepted || p.frames % 10 == 1) {
            s.calibration_accepted = p.accepted;
            notify([p](EngineListener& l) { l.onCalibrationProgress(p); });
          }
        }
      }
      s.output.release();
    } else if (s.mode == EngineMode::Diminish && s.model && s.gpu) {
      if (!s.pipeline && !s.pipeline_failed) {
        const auto k = camera();
        try {
          if (!k) throw std::runtime_error("the camera has no calibration");
          s.pipeline = std::make_unique<DiminishPipeline>(s.model, *k, config_.diminish, config_.render);
          s.pipeline->setRois(s.rois);
        } catch (const std::exception& e) {
          s.pipeline_failed = true;
          const std::string why = std::string("diminish pipeline: ") + e.what();
          notify([why](EngineListener& l) { l.onOutputError(why); });
        }
      }
      if (s.pipeline) {
        try {
          r = s.pipeline->process(s.frame, s.output);
        } catch (const std::exception& e) {  // never the end of the daemon: passthrough from here on
          s.pipeline.reset();
          s.pipeline_failed = true;
          const std::string why = std::string("diminish pipeline: ") + e.what();
          notify([why](EngineListener& l) { l.onOutputError(why); });
        }
      }
      if (s.pipeline) {
        s.last_diminished = r.diminished;
        s.last_state = toString(r.state);
        if (r.diminished) ++frames_diminished_;
        if (r.pose && s.model && s.model->metadata.camera_motion == "still")
          still_view_shift_px_ = diminish::stillViewShiftPx(*r.pose, s.pipeline->view());
        if (r.pose && s.model && s.model->metadata.camera_motion != "parallax") focal_scale_ = r.focal_scale;
        if (r.state == DiminishState::Relocalizing) ++frames_lost_;
        if (r.relocalized) ++relocalizations_;
        if (!s.reported_state || *s.reported_state != r.state) {
          s.reported_state = r.state;
          const DiminishState state = r.state;
          notify([state](EngineListener& l) { l.onDiminishState(state); });
        }
        result.image = s.output;
        result.timestamp_ns = s.frame.timestamp_ns;
        result.sequence = s.frame.sequence;
        result.source_index = s.frame.source_index;
        shown = &result;
      }
    } else {
      s.output.release();
    }
    ImageFrame bannered;
    if (!s.banner.empty()) {
      // A copy into a reused buffer: the frame itself (and a snapshot of it) stays clean.
      if (shown->image.channels() == 1) cv::cvtColor(shown->image, s.shown_with_banner, cv::COLOR_GRAY2BGR);
      else shown->image.copyTo(s.shown_with_banner);
      cv::putText(s.shown_with_banner, s.banner, {6, 16}, cv::FONT_HERSHEY_SIMPLEX, 0.45, {0, 0, 0}, 3, cv::LINE_AA);
      cv::putText(s.shown_with_banner, s.banner, {6, 16}, cv::FONT_HERSHEY_SIMPLEX, 0.45, {0, 220, 255}, 1, cv::LINE_AA);
      bannered = *shown;
      bannered.image = s.shown_with_banner;
      shown = &bannered;
    }
    if (Result<void> written = s.sink ? s.sink->write(*shown) : Result<void>(); !written) {
      if (!s.output_failed) {
        const std::string why = s.sink->describe() + ": " + written.error();
        notify([why](EngineListener& l) { l.onOutputError(why); });
      }
      s.output_failed = true;
    } else {
      s.output_failed = false;
    }
    if (preview_) offerPreview(s, *shown, s.mode == EngineMode::Diminish && s.pipeline ? &r : nullptr);
    ++frames_processed_;
    const double frame_ms = std::chrono::duration<double, std::milli>(Clock::now() - begin).count();
    last_frame_ms_ = frame_ms;
    {
      std::lock_guard lock(latency_mutex_);
      latency_ms_[latency_count_ % kLatencyWindow] = float(frame_ms);
      ++latency_count_;
    }
    texture_bytes_ = s.pipeline ? s.pipeline->renderer().textureBytes() : 0;
  }
  // GL objects go before the context.
  s.pipeline.reset();
  s.session.reset();
  s.calibration.reset();
  s.gpu.reset();
}

}  // namespace diminish::daemon
