#include "daemon/daemon.h"

#include <deque>
#include <iostream>
#include <mutex>

#include "algo/core/allocator_tuning.h"
#include "daemon/protocol_json.h"
#include "daemon/systemd_notify.h"
#include "generated/build_config.h"
#include "hal/gpio/button_source.h"

namespace diminish::daemon {

using nlohmann::json;

sigset_t blockDaemonSignals() {
  std::signal(SIGPIPE, SIG_IGN);
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  return signals;
}

const char* toString(Mode mode) {
  switch (mode) {
    case Mode::Idle: return "idle";
    case Mode::Capturing: return "capturing";
    case Mode::Building: return "building";
    case Mode::Ready: return "ready";
    case Mode::Diminishing: return "diminishing";
    case Mode::Calibrating: return "calibrating";
  }
  return "?";
}

const char* toString(Condition condition) {
  switch (condition) {
    case Condition::NoCamera: return "no-camera";
    case Condition::TrackingLost: return "tracking-lost";
    case Condition::GpuUnavailable: return "gpu-unavailable";
    case Condition::StorageError: return "storage-error";
    case Condition::OutputError: return "output-error";
  }
  return "?";
}

namespace {
std::mutex log_mutex;
std::deque<std::string> log_ring;  // the last lines, for the setup page
constexpr size_t kLogRingLines = 200;
}  // namespace

void logLine(const std::string& line) {
  std::cerr << "diminishd: " << line << "\n";
  std::lock_guard lock(log_mutex);
  log_ring.push_back(line);
  if (log_ring.size() > kLogRingLines) log_ring.pop_front();
}

std::vector<std::string> recentLogLines() {
  std::lock_guard lock(log_mutex);
  return {log_ring.begin(), log_ring.end()};
}

Daemon::Daemon(Settings settings)
    : settings_(std::move(settings)),
      state_dir_(settings_.store.state_dir),
      worker_([] { returnFreedHeapToSystem(); }) {}

Daemon::~Daemon() {
  if (engine_) engine_->stop();
  worker_.stop();
}

// ---- state ----

void Daemon::setMode(Mode mode) {
  if (mode == mode_) return;
  const Mode previous = mode_;
  mode_ = mode;
  logLine(std::string("state ") + toString(previous) + " -> " + toString(mode));
  if (mode != Mode::Diminishing) {
    pipeline_state_.reset();
    setDegraded(Condition::TrackingLost, false);
  }
  event({{"type", "state"}, {"state", toString(mode)}, {"previous", toString(previous)}});
  publishStatus();
}

void Daemon::setDegraded(Condition condition, bool active, const std::string& reason) {
  const auto it = degraded_.find(condition);
  if (active) {
    if (it != degraded_.end() && it->second == reason) return;
    degraded_[condition] = reason;
    logLine(std::string("degraded: ") + toString(condition) + (reason.empty() ? "" : " (" + reason + ")"));
  } else {
    if (it == degraded_.end()) return;
    degraded_.erase(it);
    logLine(std::string("recovered: ") + toString(condition));
  }
  event({{"type", "degraded"}, {"condition", toString(condition)}, {"active", active}, {"reason", reason}});
  std::string banner;
  for (const auto& [name, why] : degraded_) banner += (banner.empty() ? "" : ", ") + std::string(toString(name));
  if (engine_) engine_->setBanner(banner);
  publishStatus();
}

// Conditions found before the control socket exists (a state directory that cannot be made) are
// kept in degraded_ and reported by status later; there is nobody to send an event to yet.
void Daemon::event(json e) {
  if (server_) server_->broadcast(e);
  if (web_) web_->broadcast(e);
}

void Daemon::publishStatus() {
  std::string line = toString(mode_);
  if (mode_ == Mode::Ready || mode_ == Mode::Diminishing)
    line += " (model " + (model_name_.empty() ? std::string("unsaved") : model_name_) + ")";
  if (pipeline_state_) line += std::string(", ") + toString(*pipeline_state_);
  for (const auto& [condition, reason] : degraded_) line += std::string(", ") + toString(condition);
  if (source_ended_) line += ", source ended";
  if (line == last_status_line_ || !ready_sent_) return;
  last_status_line_ = line;
  notifySystemd("STATUS=" + line);
}

json Daemon::status() const {
  json degraded = json::array(), reasons = json::object();
  for (const auto& [condition, reason] : degraded_) {
    degraded.push_back(toString(condition));
    reasons[toString(condition)] = reason;
  }
  json model = nullptr;
  if (model_)
    model = {{"name", model_name_.empty() ? json(nullptr) : json(model_name_)},
             {"unsaved", model_name_.empty()},
             {"keyframes", model_->keyframes.size()},
             {"vertices", model_->vertices.size()},
             {"triangles", model_->triangles.size()}};
  json rois = json::array();
  for (const auto& r : rois_) rois.push_back(roiToJson(r));
  json source = {{"spec", settings_.daemon.source},
                 {"open", source_open_},
                 {"ended", source_ended_},
                 {"description", source_description_},
                 {"frames_read", engine_->framesRead()},
                 {"frames_processed", engine_->framesProcessed()},
                 {"frames_dropped", engine_->framesDropped()},
                 {"frames_skipped", engine_->framesSkipped()},
                 {"frames_diminished", engine_->framesDiminished()},
                 {"frames_lost", engine_->framesLost()},
                 {"relocalizations", engine_->relocalizations()},
                 {"frame_rate", frame_rate_},
                 {"last_frame_ms", engine_->lastFrameMs()}};
  const Engine::LatencySummary latency = engine_->latency();
  source["latency"] = {{"frames", latency.frames}, {"p50_ms", latency.p50_ms}, {"p99_ms", latency.p99_ms},
                       {"max_ms", latency.max_ms}};
  source["texture_bytes"] = engine_->textureBytes();
  const HeapUsage heap = heapUsage();
  json memory = {{"rss_bytes", residentBytes()}, {"heap_in_use_bytes", heap.in_use_bytes},
                 {"heap_free_bytes", heap.free_bytes}};
  if (const auto k = engine_->camera()) source["calibration"] = {{"width", k->width}, {"height", k->height}, {"fx", k->fx}};
  json s = {{"state", toString(mode_)},
            {"degraded", degraded},
            {"reasons", reasons},
            {"model", model},
            {"rois", rois},
            {"source", source},
            {"gpu", {{"available", gpu_available_}, {"description", gpu_description_}}},
            {"output", engine_->outputDescription()},
            {"memory", memory},
            {"clients", server_->clientCount()},
            {"web", webStatus()},
            {"busy", worker_.busy()},
            {"uptime_s", std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count()},
            {"version", DIMINISH_VERSION}};
  if (capture_) s["capture"] = captureProgressToJson(capture_->progress, capture_->frames);
  if (mode_ == Mode::Calibrating && calibration_)
    s["calibration"] = {{"pattern", calibration_pattern_}, {"frames", calibration_->frames}, {"found", calibration_->found},
                        {"accepted", calibration_->accepted}, {"coverage", calibration_->coverage},
                        {"tilt_spread_deg", calibration_->tilt_spread_deg}, {"enough", calibration_->enough},
                        {"hint", calibration_->hint}};
  if (mode_ == Mode::Diminishing)
    s["diminish"] = {{"pipeline_state", pipeline_state_ ? toString(*pipeline_state_) : "starting"},
                     {"frames_diminished", engine_->framesDiminished()}};
  if (mode_ == Mode::Diminishing && engine_->stillViewShiftPx() >= 0)
    s["diminish"]["still_view_shift_px"] = engine_->stillViewShiftPx();
  if (mode_ == Mode::Diminishing && engine_->focalScale() > 0) s["diminish"]["focal_scale"] = engine_->focalScale();
  if (source_ended_) s["note"] = kSourceEnded;
  return s;
}

void Daemon::useModel(std::shared_ptr<const TexturedModel> model, const std::string& name) {
  model_ = std::move(model);
  model_name_ = name;
  roi_bounds_ = roiBoundsOf(*model_);
  engine_->setModel(model_);
}

// ROIs from a file (the state file, a model's own): those that fail validation are left out, with
// a log line each, and the others kept.
std::vector<Roi> Daemon::usableRois(const std::vector<Roi>& rois, const std::string& from) const {
  std::vector<Roi> usable;
  for (size_t i = 0; i < rois.size(); ++i) {
    if (const std::string why = roiBoundsError(rois[i], roi_bounds_); !why.empty())
      logLine("ROI " + std::to_string(i) + " of " + from + " left out: " + why);
    else
      usable.push_back(rois[i]);
  }
  return usable;
}

void Daemon::setRois(std::vector<Roi> rois) {
  rois_ = std::move(rois);
  engine_->setRois(rois_);
  event({{"type", "rois"}, {"count", rois_.size()}});
  persistState();
}

void Daemon::persistState() {
  PersistentState state{model_name_, rois_};
  worker_.submit([this, state] {
    try {
      state_dir_.writeState(state);
    } catch (const std::exception& e) {
      const std::string why = e.what();
      loop_.post([this, why] { setDegraded(Condition::StorageError, true, why); });
    }
  });
}

// ---- engine reports ----

void Daemon::onSource(const SourceReport& report) {
  switch (report.kind) {
    case SourceReport::Kind::Opened:
      source_open_ = true;
      source_ended_ = false;
      source_description_ = report.message;
      logLine("camera: " + report.message);
      setDegraded(Condition::NoCamera, false);
      event({{"type", "source"}, {"event", "opened"}, {"message", report.message}});
      break;
    case SourceReport::Kind::Missing:
      source_open_ = false;
      setDegraded(Condition::NoCamera, true, report.message);
      event({{"type", "source"}, {"event", "missing"}, {"message", report.message}});
      break;
    case SourceReport::Kind::Ended:
      source_ended_ = true;
      logLine("camera: " + report.message);
      event({{"type", "source"}, {"event", "ended"}, {"message", report.message}});
      // A replay that ends while capturing ends the capture (a step replay is made for it).
      if (mode_ == Mode::Capturing) {
        stopCapture({[](json) {}, [](const std::string& e) { logLine("capture at the end of the replay: " + e); }});
        capture_ended_by_source_ = true;
      }
      publishStatus();
      break;
    case SourceReport::Kind::Error:
      logLine("camera: " + report.message);
      event({{"type", "source"}, {"event", "error"}, {"message", report.message}});
      break;
  }
  if (!ready_sent_ && report.kind != SourceReport::Kind::Error) {
    // The socket is bound and the camera is open or reported missing.
    ready_sent_ = true;
    last_status_line_.clear();
    notifySystemd("READY=1");
    publishStatus();
  }
}

void Daemon::onGpu(bool available, const std::string& message) {
  gpu_known_ = true;
  gpu_available_ = available;
  gpu_description_ = message;
  if (available) logLine("GPU: " + message);
  setDegraded(Condition::GpuUnavailable, !available, available ? "" : message);
}

void Daemon::onCaptureProgress(const CaptureReport& report) {
  if (mode_ != Mode::Capturing) return;
  capture_ = report;
  const std::string phase = toString(report.progress.state);
  if (phase != capture_phase_) {
    logLine("capture: " + phase + (report.progress.message.empty() ? "" : " (" + report.progress.message + ")"));
    if (report.progress.state == CaptureState::Lost) {
      event({{"type", "tracking.lost"}, {"during", "capture"}, {"reason", report.progress.message}});
      setDegraded(Condition::TrackingLost, true, report.progress.message);
    } else if (capture_phase_ == toString(CaptureState::Lost)) {
      event({{"type", "tracking.regained"}, {"during", "capture"}});
      setDegraded(Condition::TrackingLost, false);
    }
    capture_phase_ = phase;
  }
  json e = captureProgressToJson(report.progress, report.frames);
  e["type"] = "capture.progress";
  event(e);
}

void Daemon::onDiminishState(DiminishState state) {
  if (mode_ != Mode::Diminishing) return;
  const auto previous = pipeline_state_;
  pipeline_state_ = state;
  logLine(std::string("diminish: ") + toString(state));
  event({{"type", "diminish.state"}, {"state", toString(state)}});
  if (state == DiminishState::Tracking) {
    if (degraded_.count(Condition::TrackingLost)) event({{"type", "tracking.regained"}, {"during", "diminish"}});
    tracked_since_on_ = true;
    setDegraded(Condition::TrackingLost, false);
  } else if (state == DiminishState::Relocalizing && tracked_since_on_ && previous && *previous != state) {
    event({{"type", "tracking.lost"}, {"during", "diminish"}});
    setDegraded(Condition::TrackingLost, true, "relocalizing against the keyframes");
  }
  publishStatus();
}

void Daemon::onOutputError(const std::string& message) { setDegraded(Condition::OutputError, true, message); }

void Daemon::onCalibrationProgress(const calib::CalibrationProgress& p) {
  if (mode_ != Mode::Calibrating) return;
  const bool became_enough = p.enough && !(calibration_ && calibration_->enough);
  calibration_ = p;
  if (became_enough) logLine("calibration: enough views (" + std::to_string(p.accepted) + "); `calibrate stop` to calibrate");
  event({{"type", "calibration.progress"}, {"frames", p.frames}, {"found", p.found}, {"accepted", p.accepted},
         {"coverage", p.coverage}, {"tilt_spread_deg", p.tilt_spread_deg}, {"enough", p.enough}, {"hint", p.hint}});
}

// The calibrate command: start (pattern "KIND:COLUMNSxROWS:SPACING_MM", e.g. chessboard:9x6:25),

}  // namespace diminish::daemon
