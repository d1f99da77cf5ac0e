#include "daemon.h"

#include <csignal>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include <grp.h>
#include <sys/epoll.h>
#include <sys/signalfd.h>
#include <unistd.h>

#include <opencv2/imgcodecs.hpp>

#include "calib/calibration_store.h"
#include "core/atomic_file.h"
#include "core/frame_range.h"
#include "diminish/build_config.h"
#include "diminish/roi.h"
#include "diminish/scene_up.h"
#include "diminishd_build.h"
#include "model/model_store.h"
#include "option_mapping.h"
#include "protocol_json.h"
#include "systemd_notify.h"
#include "gpio/button_source.h"
#if DIMINISHD_HAVE_BUTTONS
#include "gpio/open_button_source.h"
#endif

namespace diminish::daemon {

using nlohmann::json;
namespace fs = std::filesystem;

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

namespace {

constexpr int kProtocolVersion = 1;

// Why a step replay processes nothing more, said wherever that shows (status, diminish on, roi place).
constexpr const char* kSourceEnded = "the replayed source has ended: no frames to process (`diminishctl replay [A:B]` plays it again)";

void log(const std::string& line) { std::cerr << "diminishd: " << line << "\n"; }

// Commands anyone who may connect can run; the others change state.
bool readOnly(const std::string& cmd) {
  static const std::set<std::string> commands = {"status", "version", "model.list", "model.info",
                                                 "config.get", "subscribe", "unsubscribe"};
  return commands.count(cmd) > 0;
}

// Typed accessors that answer a wrong type with a clear error.
std::string stringField(const json& request, const char* key, bool required, const std::string& fallback = {}) {
  if (!request.contains(key)) {
    if (required) throw std::invalid_argument(std::string("'") + key + "' is required");
    return fallback;
  }
  if (!request[key].is_string()) throw std::invalid_argument(std::string("'") + key + "' must be a string");
  return request[key].get<std::string>();
}
double numberField(const json& request, const char* key, std::optional<double> fallback) {
  if (!request.contains(key)) {
    if (!fallback) throw std::invalid_argument(std::string("'") + key + "' is required");
    return *fallback;
  }
  if (!request[key].is_number()) throw std::invalid_argument(std::string("'") + key + "' must be a number");
  const double v = request[key].get<double>();
  if (!std::isfinite(v)) throw std::invalid_argument(std::string("'") + key + "' must be finite");
  return v;
}
// A list index: a non-negative integer below `size` (any JSON integer is answered, 2^64-1 too).
size_t indexField(const json& request, const char* key, size_t size) {
  if (!request.contains(key)) return 0;
  const json& value = request[key];
  if (!value.is_number_integer()) throw std::invalid_argument(std::string("'") + key + "' must be an integer");
  const bool in_range = value.is_number_unsigned() ? value.get<uint64_t>() < size : value.get<int64_t>() >= 0 && uint64_t(value.get<int64_t>()) < size;
  if (!in_range) throw std::invalid_argument("no ROI " + value.dump() + " (there are " + std::to_string(size) + ")");
  return value.is_number_unsigned() ? size_t(value.get<uint64_t>()) : size_t(value.get<int64_t>());
}
bool flagField(const json& request, const char* key, bool fallback) {
  if (!request.contains(key)) return fallback;
  if (!request[key].is_boolean()) throw std::invalid_argument(std::string("'") + key + "' must be true or false");
  return request[key].get<bool>();
}

std::string timestampName() {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char text[64];
  std::strftime(text, sizeof text, "snapshot-%Y%m%d-%H%M%S", &tm);
  return text;
}

// Writes `image` to `path` through a temporary file (a reader never sees half a PNG).
void writeImage(const fs::path& path, const cv::Mat& image) {
  const fs::path temporary = path.string() + ".partial.png";
  if (!cv::imwrite(temporary.string(), image)) throw std::runtime_error("cannot write " + temporary.string());
  fs::rename(temporary, path);
}

}  // namespace

Daemon::Daemon(Settings settings) : settings_(std::move(settings)), state_dir_(settings_.store.state_dir) {}

Daemon::~Daemon() {
  if (engine_) engine_->stop();
  worker_.stop();
}

// ---- state ----

void Daemon::setMode(Mode mode) {
  if (mode == mode_) return;
  const Mode previous = mode_;
  mode_ = mode;
  log(std::string("state ") + toString(previous) + " -> " + toString(mode));
  if (mode != Mode::Diminishing) {
    pipeline_state_.reset();
    setDegraded("tracking-lost", false);
  }
  event({{"type", "state"}, {"state", toString(mode)}, {"previous", toString(previous)}});
  publishStatus();
}

void Daemon::setDegraded(const std::string& condition, bool active, const std::string& reason) {
  const auto it = degraded_.find(condition);
  if (active) {
    if (it != degraded_.end() && it->second == reason) return;
    degraded_[condition] = reason;
    log("degraded: " + condition + (reason.empty() ? "" : " (" + reason + ")"));
  } else {
    if (it == degraded_.end()) return;
    degraded_.erase(it);
    log("recovered: " + condition);
  }
  event({{"type", "degraded"}, {"condition", condition}, {"active", active}, {"reason", reason}});
  std::string banner;
  for (const auto& [name, why] : degraded_) banner += (banner.empty() ? "" : ", ") + name;
  if (engine_) engine_->setBanner(banner);
  publishStatus();
}

// Conditions found before the control socket exists (a state directory that cannot be made) are
// kept in degraded_ and reported by status later; there is nobody to send an event to yet.
void Daemon::event(json e) {
  if (server_) server_->broadcast(e);
}

void Daemon::publishStatus() {
  std::string line = toString(mode_);
  if (mode_ == Mode::Ready || mode_ == Mode::Diminishing)
    line += " (model " + (model_name_.empty() ? std::string("unsaved") : model_name_) + ")";
  if (pipeline_state_) line += std::string(", ") + toString(*pipeline_state_);
  for (const auto& [condition, reason] : degraded_) line += ", " + condition;
  if (source_ended_) line += ", source ended";
  if (line == last_status_line_ || !ready_sent_) return;
  last_status_line_ = line;
  notifySystemd("STATUS=" + line);
}

json Daemon::status() const {
  json degraded = json::array(), reasons = json::object();
  for (const auto& [condition, reason] : degraded_) {
    degraded.push_back(condition);
    reasons[condition] = reason;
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
                 {"last_frame_ms", engine_->lastFrameMs()}};
  if (const auto k = engine_->camera()) source["calibration"] = {{"width", k->width}, {"height", k->height}, {"fx", k->fx}};
  json s = {{"state", toString(mode_)},
            {"degraded", degraded},
            {"reasons", reasons},
            {"model", model},
            {"rois", rois},
            {"source", source},
            {"gpu", {{"available", gpu_available_}, {"description", gpu_description_}}},
            {"output", engine_->outputDescription()},
            {"clients", server_->clientCount()},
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
std::vector<CylinderRoi> Daemon::usableRois(const std::vector<CylinderRoi>& rois, const std::string& from) const {
  std::vector<CylinderRoi> usable;
  for (size_t i = 0; i < rois.size(); ++i) {
    if (const std::string why = roiBoundsError(rois[i], roi_bounds_); !why.empty())
      log("ROI " + std::to_string(i) + " of " + from + " left out: " + why);
    else
      usable.push_back(rois[i]);
  }
  return usable;
}

void Daemon::setRois(std::vector<CylinderRoi> rois) {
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
      loop_.post([this, why] { setDegraded("storage-error", true, why); });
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
      log("camera: " + report.message);
      setDegraded("no-camera", false);
      event({{"type", "source"}, {"event", "opened"}, {"message", report.message}});
      break;
    case SourceReport::Kind::Missing:
      source_open_ = false;
      setDegraded("no-camera", true, report.message);
      event({{"type", "source"}, {"event", "missing"}, {"message", report.message}});
      break;
    case SourceReport::Kind::Ended:
      source_ended_ = true;
      log("camera: " + report.message);
      event({{"type", "source"}, {"event", "ended"}, {"message", report.message}});
      // A replay that ends while capturing ends the capture (a step replay is made for it).
      if (mode_ == Mode::Capturing) {
        stopCapture({[](json) {}, [](const std::string& e) { log("capture at the end of the replay: " + e); }});
        capture_ended_by_source_ = true;
      }
      publishStatus();
      break;
    case SourceReport::Kind::Error:
      log("camera: " + report.message);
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
  if (available) log("GPU: " + message);
  setDegraded("gpu-unavailable", !available, available ? "" : message);
}

void Daemon::onCaptureProgress(const CaptureReport& report) {
  if (mode_ != Mode::Capturing) return;
  capture_ = report;
  const std::string phase = toString(report.progress.state);
  if (phase != capture_phase_) {
    log("capture: " + phase + (report.progress.message.empty() ? "" : " (" + report.progress.message + ")"));
    if (report.progress.state == CaptureState::Lost) {
      event({{"type", "tracking.lost"}, {"during", "capture"}, {"reason", report.progress.message}});
      setDegraded("tracking-lost", true, report.progress.message);
    } else if (capture_phase_ == toString(CaptureState::Lost)) {
      event({{"type", "tracking.regained"}, {"during", "capture"}});
      setDegraded("tracking-lost", false);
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
  log(std::string("diminish: ") + toString(state));
  event({{"type", "diminish.state"}, {"state", toString(state)}});
  if (state == DiminishState::Tracking) {
    if (degraded_.count("tracking-lost")) event({{"type", "tracking.regained"}, {"during", "diminish"}});
    tracked_since_on_ = true;
    setDegraded("tracking-lost", false);
  } else if (state == DiminishState::Relocalizing && tracked_since_on_ && previous && *previous != state) {
    event({{"type", "tracking.lost"}, {"during", "diminish"}});
    setDegraded("tracking-lost", true, "relocalizing against the keyframes");
  }
  publishStatus();
}

void Daemon::onOutputError(const std::string& message) { setDegraded("output-error", true, message); }

void Daemon::onCalibrationProgress(const calib::CalibrationProgress& p) {
  if (mode_ != Mode::Calibrating) return;
  const bool became_enough = p.enough && !(calibration_ && calibration_->enough);
  calibration_ = p;
  if (became_enough) log("calibration: enough views (" + std::to_string(p.accepted) + "); `calibrate stop` to calibrate");
  event({{"type", "calibration.progress"}, {"frames", p.frames}, {"found", p.found}, {"accepted", p.accepted},
         {"coverage", p.coverage}, {"tilt_spread_deg", p.tilt_spread_deg}, {"enough", p.enough}, {"hint", p.hint}});
}

// The calibrate command: start (pattern "KIND:COLUMNSxROWS:SPACING_MM", e.g. chessboard:9x6:25),
// status, stop (calibrate from the views kept, store it, use it), cancel.
void Daemon::calibrate(const json& r, Reply reply) {
  const std::string action = stringField(r, "action", false, "start");
  const Mode back = model_ ? Mode::Ready : Mode::Idle;
  if (action == "status") {
    if (mode_ != Mode::Calibrating) return reply.error("not calibrating");
    return reply.ok(status()["calibration"]);
  }
  if (action == "cancel") {
    if (mode_ != Mode::Calibrating) return reply.error("not calibrating");
    engine_->cancelCalibration();
    engine_->setMode(EngineMode::Passthrough);
    calibration_.reset();
    setMode(back);
    return reply.ok(json::object());
  }
  if (action == "start") {
    if (mode_ != Mode::Idle && mode_ != Mode::Ready) return reply.error(std::string("busy: ") + toString(mode_));
    if (!source_open_) return reply.error("no camera");
    const Result<calib::PatternSpec> pattern =
        calib::parsePatternSpec(stringField(r, "pattern", false, settings_.daemon.calibration_pattern));
    if (!pattern) throw std::invalid_argument("'pattern': " + pattern.error());
    calib::SessionOptions options;
    options.pattern = *pattern;
    engine_->startCalibration(options, [this, reply, options](std::string error) {
      if (!error.empty()) return reply.error(error);
      calibration_pattern_ = options.pattern.describe();
      calibration_ = calib::CalibrationProgress{};
      engine_->setMode(EngineMode::Calibrate);
      setMode(Mode::Calibrating);
      reply.ok({{"pattern", calibration_pattern_}});
    });
    return;
  }
  if (action != "stop") throw std::invalid_argument("'action' is start, status, stop or cancel");
  if (mode_ != Mode::Calibrating) return reply.error("not calibrating");
  engine_->setMode(EngineMode::Passthrough);
  engine_->stopCalibration([this, reply, back](std::shared_ptr<calib::CalibrationSession> session) {
    if (!session) {
      setMode(back);
      return reply.error("no calibration session");
    }
    const std::string identity = source_description_, pattern = calibration_pattern_;
    const fs::path text_file = state_dir_.root() / "calibration.txt";
    worker_.submit([this, session, identity, pattern, text_file, reply, back] {
      const calib::CalibrationOutcome outcome = session->finish();
      std::string error = outcome.ok() ? "" : outcome.message;
      json data;
      if (outcome.ok()) {
        try {
          const CameraIntrinsics& k = outcome.report->intrinsics;
          calib::StoredCalibration stored = calib::storedCalibrationFrom(*outcome.report, identity, {k.width, k.height, std::nullopt},
                                                                         pattern, DIMINISH_VERSION);
          const fs::path file = calib::CalibrationStore(state_dir_.root()).save(stored);
          // The daemon's own calibration file, read at the next start (daemon.intrinsics empty).
          std::ostringstream line;
          line.precision(12);
          line << k.fx << " " << k.fy << " " << k.cx << " " << k.cy;
          for (double d : k.distortion) line << " " << d;
          line << "\n";
          if (const std::string why = writeFileAtomically(text_file, line.str()); !why.empty()) throw std::runtime_error(why);
          data = {{"rms_px", outcome.report->rms_px}, {"verdict", calib::toString(outcome.report->verdict)},
                  {"views", outcome.report->views_used}, {"coverage", outcome.report->coverage}, {"id", stored.id},
                  {"fx", k.fx}, {"fy", k.fy}, {"cx", k.cx}, {"cy", k.cy}};
        } catch (const std::exception& e) {
          error = std::string("storing the calibration: ") + e.what();
        }
      }
      const std::optional<CameraIntrinsics> k = outcome.ok() ? std::optional(outcome.report->intrinsics) : std::nullopt;
      loop_.post([this, error, data, k, reply, back] {
        calibration_.reset();
        setMode(back);
        if (!error.empty()) return reply.error("calibration: " + error);
        engine_->setCamera(*k);
        log("calibration stored and in use: " + data.dump());
        event({{"type", "calibration"}, {"event", "done"}, {"rms_px", data["rms_px"]}});
        reply.ok(data);
      });
    });
  });
}

// ---- actions ----

void Daemon::startCapture(Reply reply) {
  if (mode_ == Mode::Capturing || mode_ == Mode::Building) return reply.error(std::string("already ") + toString(mode_));
  if (mode_ == Mode::Calibrating) return reply.error("calibrating: stop or cancel the calibration first");
  if (!source_open_) return reply.error("no camera: " + (degraded_.count("no-camera") ? degraded_["no-camera"] : std::string("not open yet")));
  if (source_ended_) return reply.error(std::string(kSourceEnded));
  if (mode_ == Mode::Diminishing) engine_->setMode(EngineMode::Passthrough);
  engine_->startCapture([this, reply](std::string error) {
    if (!error.empty()) {
      if (mode_ == Mode::Diminishing) engine_->setMode(EngineMode::Diminish);
      return reply.error(error);
    }
    capture_.reset();
    capture_ended_by_source_ = false;
    capture_phase_.clear();
    engine_->setMode(EngineMode::Capture);
    setMode(Mode::Capturing);
    reply.ok(json::object());
  });
}

void Daemon::stopCapture(Reply reply) {
  if (mode_ != Mode::Capturing && capture_ended_by_source_)
    return reply.error("not capturing: the capture ended with the replayed sequence, which built the model");
  if (mode_ != Mode::Capturing) return reply.error("not capturing");
  setMode(Mode::Building);
  engine_->setMode(EngineMode::Passthrough);
  engine_->stopCapture([this, reply](std::shared_ptr<CaptureSession> session) {
    if (!session || session->model().keyframes.empty()) {
      const std::string why = !session ? "no capture session"
                                       : "the capture never bootstrapped" +
                                             (session->bootstrapper().failures().empty()
                                                  ? std::string(" (the camera did not move enough)")
                                                  : ": " + session->bootstrapper().failures().back());
      capture_.reset();
      setMode(model_ ? Mode::Ready : Mode::Idle);
      return reply.error(why);
    }
    const std::optional<CameraIntrinsics> camera = engine_->camera();
    // Bundle adjustment and the fans: slow, on the worker.
    worker_.submit([this, session, camera, reply] {
      std::shared_ptr<TexturedModel> model;
      std::string error, message;
      try {
        const CaptureSummary summary = session->finish();
        model = std::make_shared<TexturedModel>(session->model());
        model->metadata.scale_convention = "median-depth";
        if (camera) model->metadata.calibration = *camera;
        // The up axis ROIs rise along (roi.set without an axis), saved with the model.
        if (!model->scene_up) model->scene_up = estimateSceneUp(*model);
        message = summary.message;
      } catch (const std::exception& e) {
        error = e.what();
      }
      loop_.post([this, model, error, message, reply] {
        capture_.reset();
        if (!model) {
          setMode(model_ ? Mode::Ready : Mode::Idle);
          return reply.error("building the model: " + error);
        }
        useModel(model, "");  // built, not saved yet
        rois_.clear();  // a new model has its own coordinates
        engine_->setRois(rois_);
        log("capture: model built: " + message);
        event({{"type", "model"}, {"event", "built"}, {"message", message}});
        setMode(Mode::Ready);
        reply.ok({{"keyframes", model->keyframes.size()},
                  {"vertices", model->vertices.size()},
                  {"triangles", model->triangles.size()},
                  {"message", message}});
      });
    });
  });
}

void Daemon::cancelCapture(Reply reply) {
  if (mode_ != Mode::Capturing) return reply.error("not capturing");
  engine_->cancelCapture();
  engine_->setMode(EngineMode::Passthrough);
  capture_.reset();
  log("capture discarded");
  setMode(model_ ? Mode::Ready : Mode::Idle);
  reply.ok(json::object());
}

void Daemon::setDiminish(bool on, Reply reply) {
  if (on) {
    if (mode_ == Mode::Diminishing) return reply.ok({{"already", true}});
    if (mode_ == Mode::Capturing || mode_ == Mode::Building || mode_ == Mode::Calibrating)
      return reply.error(std::string("busy: ") + toString(mode_));
    if (!model_) return reply.error("no model: capture one or load one first");
    if (gpu_known_ && !gpu_available_) return reply.error("GPU unavailable: " + gpu_description_);
    tracked_since_on_ = false;
    engine_->setMode(EngineMode::Diminish);
    setMode(Mode::Diminishing);
    return reply.ok(source_ended_ ? json{{"note", kSourceEnded}} : json::object());
  }
  if (mode_ != Mode::Diminishing) return reply.ok({{"already", true}});
  engine_->setMode(EngineMode::Passthrough);
  setMode(Mode::Ready);
  reply.ok(json::object());
}

void Daemon::placeRoi(cv::Point2f pixel, double radius_px, double height_px, bool append, Reply reply) {
  if (!model_) return reply.error("no model");
  engine_->placeRoi(pixel, radius_px, height_px,
                    [this, append, reply](std::optional<CylinderRoi> roi, std::string error, std::optional<Eigen::Vector3d>) {
                      if (!roi) return reply.error(source_ended_ ? error + " (" + kSourceEnded + ")" : error);
                      if (const std::string why = roiBoundsError(*roi, roi_bounds_); !why.empty())
                        return reply.error("the ROI placed there is not usable: " + why);
                      std::vector<CylinderRoi> rois = append ? rois_ : std::vector<CylinderRoi>{};
                      rois.push_back(*roi);
                      setRois(rois);
                      log("roi placed");
                      reply.ok({{"roi", roiToJson(*roi)}, {"count", rois_.size()}});
                    });
}

void Daemon::snapshot(std::string name, Reply reply) {
  if (name.empty()) name = timestampName();
  if (const std::string why = nameError(name); !why.empty()) return reply.error(why);
  engine_->snapshot([this, name, reply](std::optional<Snapshot> shot) {
    if (!shot) return reply.error("no frame yet");
    const fs::path input = state_dir_.snapshotPath(name, "input"), output = state_dir_.snapshotPath(name, "output");
    worker_.submit([this, shot, input, output, name, reply] {
      std::string error;
      try {
        fs::create_directories(input.parent_path());
        writeImage(input, shot->input);
        writeImage(output, shot->output);
      } catch (const std::exception& e) {
        error = e.what();
      }
      loop_.post([this, shot, input, output, name, error, reply] {
        if (!error.empty()) {
          setDegraded("storage-error", true, error);
          return reply.error("snapshot: " + error);
        }
        setDegraded("storage-error", false);
        reply.ok({{"name", name},
                  {"input", input.string()},
                  {"output", output.string()},
                  {"source_index", shot->source_index},
                  {"sequence", shot->sequence},
                  {"diminished", shot->diminished},
                  {"pipeline_state", shot->pipeline_state}});
      });
    });
  });
}

void Daemon::saveModel(const std::string& name, Reply reply) {
  if (const std::string why = nameError(name); !why.empty()) return reply.error(why);
  if (!model_) return reply.error("no model to save");
  auto copy = std::make_shared<TexturedModel>(*model_);  // images are shared, not copied
  copy->rois = rois_;
  const fs::path path = state_dir_.modelPath(name);
  const std::string identity = source_description_;
  log("saving the model as '" + name + "'");
  worker_.submit([this, copy, path, identity, name, reply] {
    std::string error;
    try {
      fs::create_directories(path.parent_path());
      writeWholeModel(*copy, path.string(), identity);
    } catch (const std::exception& e) {
      error = e.what();
    }
    loop_.post([this, path, name, error, reply] {
      if (!error.empty()) {
        setDegraded("storage-error", true, "saving '" + name + "': " + error);
        return reply.error("saving '" + name + "': " + error);
      }
      setDegraded("storage-error", false);
      model_name_ = name;
      persistState();
      log("model saved as '" + name + "'");
      event({{"type", "model"}, {"event", "saved"}, {"name", name}});
      std::error_code ec;
      reply.ok({{"name", name}, {"bytes", fs::file_size(path, ec)}});
    });
  });
}

void Daemon::loadModel(const std::string& name, std::optional<std::vector<CylinderRoi>> rois, Reply reply) {
  if (const std::string why = nameError(name); !why.empty()) return reply.error(why);
  if (mode_ == Mode::Capturing || mode_ == Mode::Building) return reply.error(std::string("busy: ") + toString(mode_));
  const fs::path path = state_dir_.modelPath(name);
  if (!fs::exists(path)) return reply.error("no model named '" + name + "'");
  worker_.submit([this, path, name, rois, reply] {
    std::shared_ptr<TexturedModel> model;
    std::string error;
    try {
      OpenOptions open;
      open.read_only = true;
      model = std::make_shared<TexturedModel>(ModelStore::open(path.string(), open).load());
      if (!model->scene_up) model->scene_up = estimateSceneUp(*model);  // older models: estimated, not stored
    } catch (const std::exception& e) {
      error = e.what();
    }
    loop_.post([this, model, name, error, rois, reply] {
      if (!model) return reply.error("loading '" + name + "': " + error);
      if (mode_ == Mode::Capturing || mode_ == Mode::Building) return reply.error(std::string("busy: ") + toString(mode_));
      useModel(model, name);
      setRois(usableRois(rois ? *rois : model->rois, "'" + name + "'"));
      log("model '" + name + "' loaded: " + std::to_string(model->keyframes.size()) + " keyframes, " +
          std::to_string(model->vertices.size()) + " vertices");
      event({{"type", "model"}, {"event", "loaded"}, {"name", name}});
      if (mode_ == Mode::Idle) setMode(Mode::Ready);
      publishStatus();
      reply.ok({{"name", name}, {"keyframes", model->keyframes.size()}, {"rois", rois_.size()}});
    });
  });
}

void Daemon::deleteModel(const std::string& name, Reply reply) {
  if (const std::string why = nameError(name); !why.empty()) return reply.error(why);
  const fs::path path = state_dir_.modelPath(name);
  if (!fs::exists(path)) return reply.error("no model named '" + name + "'");
  std::error_code ec;
  fs::remove(path, ec);
  if (ec) return reply.error("deleting '" + name + "': " + ec.message());
  const bool active = name == model_name_;
  if (active) {
    model_name_.clear();  // still loaded, now unsaved
    persistState();
  }
  reply.ok({{"name", name}, {"was_active", active}});
}

void Daemon::modelInfo(const std::string& requested, Reply reply) {
  const std::string name = requested.empty() ? model_name_ : requested;
  if (name.empty()) {
    if (!model_) return reply.error("no model loaded; name one");
    return reply.ok({{"name", nullptr}, {"unsaved", true}, {"keyframes", model_->keyframes.size()},
                     {"vertices", model_->vertices.size()}, {"triangles", model_->triangles.size()}});
  }
  if (const std::string why = nameError(name); !why.empty()) return reply.error(why);
  const fs::path path = state_dir_.modelPath(name);
  if (!fs::exists(path)) return reply.error("no model named '" + name + "'");
  worker_.submit([this, path, name, reply] {
    json data;
    std::string error;
    try {
      OpenOptions open;
      open.read_only = true;
      const ModelStore store = ModelStore::open(path.string(), open);
      const ModelMetadata m = store.readMetadata();
      data = {{"name", name},
              {"format_version", store.openedFormatVersion()},
              {"created_utc", m.created_utc},
              {"software_version", m.software_version},
              {"camera_identity", m.camera_identity},
              {"scale_convention", m.scale_convention},
              {"keyframes", store.keyframeCount()},
              {"vertices", store.readVertices().size()},
              {"triangles", store.readTriangles().size()},
              {"rois", store.readRois().size()},
              {"bytes", fs::file_size(path)}};
      if (m.calibration) data["calibration"] = {{"width", m.calibration->width}, {"height", m.calibration->height}};
    } catch (const std::exception& e) {
      error = e.what();
    }
    loop_.post([name, data, error, reply] {
      if (!error.empty()) return reply.error("'" + name + "': " + error);
      reply.ok(data);
    });
  });
}

void Daemon::replaySource(const std::string& range_text, Reply reply) {
  if (!engine_->isReplay()) return reply.error("the source is a live camera; only a replayed sequence can be played again");
  const Result<FrameRange> range = parseFrameRange(range_text);
  if (!range) throw std::invalid_argument("'range': " + range.error());
  engine_->replay(*range);
  source_ended_ = false;  // now, not when the capture thread has reopened it: a `wait ended` right after must wait
  log("replaying " + settings_.daemon.source + (range_text.empty() ? "" : " frames " + range_text));
  event({{"type", "source"}, {"event", "replay"}, {"range", range_text}});
  publishStatus();
  reply.ok({{"range", range_text}, {"mode", settings_.daemon.replay_mode}});
}

void Daemon::runAction(const std::string& action) {
  const Reply logged{[action](json) { log("button: " + action + " done"); },
                     [action](const std::string& e) { log("button: " + action + ": " + e); }};
  if (action == "capture-toggle") {
    if (mode_ == Mode::Capturing) stopCapture(logged);
    else startCapture(logged);
  } else if (action == "capture-cancel") {
    cancelCapture(logged);
  } else if (action == "diminish-toggle") {
    setDiminish(mode_ != Mode::Diminishing, logged);
  } else if (action == "roi-centre") {
    const auto k = engine_->camera();
    if (!k) return logged.error("no calibration");
    placeRoi({float(k->width / 2.0), float(k->height / 2.0)}, settings_.daemon.roi_radius_px, settings_.daemon.roi_height_px, false,
             logged);
  } else if (action == "roi-clear") {
    setRois({});
  } else if (action == "snapshot") {
    snapshot("", logged);
  } else if (action == "calibrate-toggle") {
    try {
      if (mode_ == Mode::Calibrating) calibrate({{"action", "stop"}}, logged);
      else calibrate({{"action", "start"}, {"pattern", settings_.daemon.calibration_pattern}}, logged);
    } catch (const std::exception& e) {
      logged.error(e.what());
    }
  }
}

// ---- requests ----

void Daemon::handleRequest(uint64_t client, const Peer& peer, const json& id, const json& request) {
  const std::string cmd = request["cmd"].get<std::string>();
  Reply reply{[this, client, id](json data) { server_->replyOk(client, id, std::move(data)); },
              [this, client, id](const std::string& error) { server_->replyError(client, id, error); }};
  if (!readOnly(cmd) && !peer.may_change_state) {
    log("refused '" + cmd + "' from uid " + std::to_string(peer.uid) + " (not root, not in the daemon's group)");
    return reply.error("permission denied: '" + cmd + "' changes state (root or the daemon's group only)");
  }
  try {
    dispatch(cmd, request, reply, client);
  } catch (const std::invalid_argument& e) {
    reply.error(cmd + ": " + e.what());
  } catch (const json::exception& e) {
    reply.error(cmd + ": " + e.what());
  } catch (const std::exception& e) {
    reply.error(cmd + ": " + e.what());
  }
}

void Daemon::dispatch(const std::string& cmd, const json& r, Reply reply, uint64_t client) {
  if (cmd == "status") return reply.ok(status());
  if (cmd == "version") return reply.ok({{"daemon", "diminishd"}, {"version", DIMINISH_VERSION}, {"protocol", kProtocolVersion}});
  if (cmd == "subscribe" || cmd == "unsubscribe") {
    server_->setSubscribed(client, cmd == "subscribe");
    return reply.ok({{"subscribed", cmd == "subscribe"}});
  }
  if (cmd == "capture.start") return startCapture(reply);
  if (cmd == "capture.stop") return stopCapture(reply);
  if (cmd == "capture.cancel") return cancelCapture(reply);
  if (cmd == "diminish.on") return setDiminish(true, reply);
  if (cmd == "diminish.off") return setDiminish(false, reply);
  if (cmd == "model.save") return saveModel(stringField(r, "name", true), reply);
  if (cmd == "model.load") return loadModel(stringField(r, "name", true), std::nullopt, reply);
  if (cmd == "model.delete") return deleteModel(stringField(r, "name", true), reply);
  if (cmd == "model.info") return modelInfo(stringField(r, "name", false), reply);
  if (cmd == "model.list") {
    json models = json::array();
    for (const std::string& name : state_dir_.modelNames()) {
      std::error_code ec;
      models.push_back({{"name", name}, {"bytes", fs::file_size(state_dir_.modelPath(name), ec)}, {"active", name == model_name_}});
    }
    return reply.ok({{"models", models}});
  }
  if (cmd == "roi.place") {
    const double x = numberField(r, "x", std::nullopt), y = numberField(r, "y", std::nullopt);
    const double radius = numberField(r, "radius_px", settings_.daemon.roi_radius_px);
    const double height = numberField(r, "height_px", settings_.daemon.roi_height_px);
    if (radius <= 0 || height <= 0) throw std::invalid_argument("radius_px and height_px must be positive");
    return placeRoi({float(x), float(y)}, radius, height, flagField(r, "append", false), reply);
  }
  if (cmd == "roi.set") {
    if (!model_) return reply.error("no model");
    json list;
    if (r.contains("rois")) {
      if (!r["rois"].is_array()) throw std::invalid_argument("'rois' must be an array");
      list = r["rois"];
    } else if (r.contains("roi")) {
      list = json::array({r["roi"]});
    } else {
      throw std::invalid_argument("give 'roi' (one) or 'rois' (a list)");
    }
    std::vector<CylinderRoi> rois = flagField(r, "append", false) ? rois_ : std::vector<CylinderRoi>{};
    for (json item : list) {
      if (item.is_object() && !item.contains("axis")) {
        if (!model_->scene_up) throw std::invalid_argument("the model has no up axis: give 'axis'");
        item["axis"] = {model_->scene_up->x(), model_->scene_up->y(), model_->scene_up->z()};
      }
      rois.push_back(roiFromJson(item));
      if (const std::string why = roiBoundsError(rois.back(), roi_bounds_); !why.empty())
        return reply.error("ROIs not changed: ROI " + std::to_string(rois.size() - 1) + ": " + why);
    }
    setRois(rois);
    return reply.ok({{"count", rois_.size()}});
  }
  if (cmd == "roi.adjust") {
    const size_t index = indexField(r, "index", rois_.size());
    RoiAdjustment adjustment;
    if (r.contains("move")) adjustment.move = vectorFromJson(r["move"], "'move'");
    if (r.contains("tilt")) adjustment.tilt = vectorFromJson(r["tilt"], "'tilt'");
    adjustment.radius_delta = numberField(r, "radius_delta", 0);
    adjustment.height_delta = numberField(r, "height_delta", 0);
    std::vector<CylinderRoi> rois = rois_;
    rois[index] = adjustRoi(rois[index], adjustment);
    if (const std::string why = roiBoundsError(rois[index], roi_bounds_); !why.empty())
      return reply.error("ROI " + std::to_string(index) + " not changed: " + why);
    setRois(rois);
    return reply.ok({{"roi", roiToJson(rois_[index])}});
  }
  if (cmd == "roi.clear") {
    setRois({});
    return reply.ok(json::object());
  }
  if (cmd == "snapshot") return snapshot(stringField(r, "name", false), reply);
  if (cmd == "button.press") {  // what a press of a kiosk button does, from the socket (remote control, tests)
    const std::string button = stringField(r, "button", true), press = stringField(r, "press", false, "short");
    if (button != "a" && button != "b" && button != "ab") throw std::invalid_argument("'button' is a, b or ab (both held)");
    if (button == "ab" && press != "long") throw std::invalid_argument("buttons a and b together are a long press");
    if (press != "short" && press != "long") throw std::invalid_argument("'press' is short or long");
    return reply.ok({{"action", pressButton(button, press == "long")}});
  }
  if (cmd == "config.get") {
    const std::string text = printSettings(settings_);
    const std::string key = stringField(r, "key", false);
    if (key.empty()) return reply.ok({{"text", text}});
    // "section.name": the line `name = value` inside [section] of the printed settings.
    const auto dot = key.find('.');
    if (dot == std::string::npos) throw std::invalid_argument("'key' is section.name");
    std::istringstream lines(text);
    std::string line, section;
    while (std::getline(lines, line)) {
      if (!line.empty() && line.front() == '[') section = line.substr(1, line.size() - 2);
      else if (section == key.substr(0, dot) && line.rfind(key.substr(dot + 1) + " = ", 0) == 0)
        return reply.ok({{"key", key}, {"value", line.substr(key.size() - dot - 1 + 3)}});
    }
    return reply.error("unknown option '" + key + "'");
  }
  if (cmd == "calibrate") return calibrate(r, reply);
  if (cmd == "source.replay") return replaySource(stringField(r, "range", false, settings_.daemon.replay_range), reply);
  reply.error("unknown command '" + cmd + "'");
}

// ---- buttons, timers, main loop ----

void Daemon::openButtons() {
  const DaemonConfig& c = settings_.daemon;
  if (c.button_a.empty() && c.button_b.empty() && c.led.empty()) return;
#if DIMINISHD_HAVE_BUTTONS
  hal::ButtonConfig config;
  for (const auto& [name, line] : {std::pair{"a", c.button_a}, std::pair{"b", c.button_b}})
    if (!line.empty()) config.buttons.push_back({name, c.button_chip, line});
  if (!c.led.empty()) config.led = hal::GpioLineConfig{"led", c.button_chip, c.led, false, "as-is"};
  config.debounce_ms = c.debounce_ms;
  config.long_press_ms = c.long_press_ms;
  std::string error;
  buttons_ = hal::openButtonSource(config, error);
  if (!buttons_) {
    log("buttons: " + error + " (buttons off)");
    return;
  }
  loop_.add(buttons_->fd(), EPOLLIN, [this](uint32_t) { onButtons(); });
  log("buttons: a=" + c.button_a + " b=" + c.button_b + (c.led.empty() ? "" : " led=" + c.led));
#else
  log("buttons are configured but this build has no GPIO button backend (hal/gpio); buttons off");
#endif
}

void Daemon::onButtons() {
  std::vector<hal::ButtonEvent> events;
  if (!buttons_->readEvents(events)) log("buttons: " + buttons_->lastError());
  for (const auto& e : events) {
    if (e.kind != hal::PressKind::Long) {
      pressButton(e.button, false);
      continue;
    }
    if (pending_long_ && pending_long_->button != e.button) {  // the other one is held too
      pending_long_.reset();
      pressButton("ab", true);
      continue;
    }
    runPendingLongPress();
    pending_long_ = PendingLongPress{e.button, std::chrono::steady_clock::now()};
  }
}

// A lone long press runs its own action once the window for the other button has passed.
void Daemon::runPendingLongPress() {
  if (!pending_long_) return;
  const std::string button = pending_long_->button;
  pending_long_.reset();
  pressButton(button, true);
}

std::string Daemon::pressButton(const std::string& button, bool long_press) {
  const DaemonConfig& c = settings_.daemon;
  const std::string action = button == "a"    ? (long_press ? c.a_long : c.a_short)
                             : button == "b"  ? (long_press ? c.b_long : c.b_short)
                             : button == "ab" ? c.ab_long
                                              : "none";
  log("button " + button + (long_press ? " long" : " short") + ": " + action);
  event({{"type", "button"}, {"button", button}, {"press", long_press ? "long" : "short"}, {"action", action}});
  runAction(action);
  return action;
}

void Daemon::tick() {
  last_tick_ = std::chrono::steady_clock::now();
  ++ticks_;
  if (pending_long_ && last_tick_ - pending_long_->at >= std::chrono::milliseconds(400)) runPendingLongPress();
  // The LED: steady while capturing, blinking while diminishing, off otherwise.
  bool led = mode_ == Mode::Capturing || mode_ == Mode::Building || (mode_ == Mode::Diminishing && ticks_ % 2 == 0);
  if (buttons_ && led != led_on_) buttons_->setIndicator(led);
  led_on_ = led;
}

int Daemon::run() {
  const sigset_t signals = blockDaemonSignals();
  const int signal_fd = signalfd(-1, &signals, SFD_CLOEXEC | SFD_NONBLOCK);
  if (signal_fd < 0) {
    log(std::string("signalfd: ") + std::strerror(errno));
    return 1;
  }
  loop_.add(signal_fd, EPOLLIN, [this, signal_fd](uint32_t) {
    signalfd_siginfo info{};
    while (::read(signal_fd, &info, sizeof info) == sizeof info) {
      if (info.ssi_signo == SIGHUP) {
        log("SIGHUP: the configuration is read at start only; restart to apply changes");
        continue;
      }
      log(std::string("stopping on ") + strsignal(int(info.ssi_signo)));
      loop_.stop();
    }
  });

  const DaemonConfig& c = settings_.daemon;
  try {
    state_dir_.prepare();
    if (const int removed = state_dir_.removePartialFiles(); removed > 0)
      log("removed " + std::to_string(removed) + " partial file(s) an interrupted save left");
  } catch (const std::exception& e) {
    setDegraded("storage-error", true, e.what());
  }

  gid_t socket_group = gid_t(-1);
  if (!c.group.empty()) {
    if (const struct group* g = getgrnam(c.group.c_str())) socket_group = g->gr_gid;
    else {
      log("daemon.group: no group named '" + c.group + "'");
      return 1;
    }
  }
  ServerLimits limits;
  limits.max_clients = size_t(c.max_clients);
  limits.max_line_bytes = size_t(c.max_line_bytes);
  limits.max_pending = size_t(c.max_pending);
  server_ = std::make_unique<ControlServer>(
      loop_, limits,
      [this](uint64_t client, const Peer& peer, const json& id, const json& request) { handleRequest(client, peer, id, request); },
      json{{"type", "version"}, {"daemon", "diminishd"}, {"version", DIMINISH_VERSION}, {"protocol", kProtocolVersion}});
  server_->setPrivilegedGroup(socket_group);
  try {
    if (const int fd = activatedSocket(); fd >= 0) {
      server_->adopt(fd);
      log("control socket from systemd (socket activation)");
    } else {
      server_->listen(c.socket, socket_group);
      log("control socket " + c.socket);
    }
  } catch (const std::exception& e) {
    log(std::string("control socket: ") + e.what());
    return 1;
  }

  EngineConfig engine;
  engine.source = c.source;
  engine.intrinsics = c.intrinsics;
  if (engine.intrinsics.empty() && fs::exists(state_dir_.root() / "calibration.txt"))
    engine.intrinsics = (state_dir_.root() / "calibration.txt").string();
  engine.width = c.width;
  engine.height = c.height;
  engine.fps = c.fps;
  engine.step = c.replay_mode == "step";
  engine.loop = c.replay_loop;
  const Result<FrameRange> range = parseFrameRange(c.replay_range);  // checked when the settings loaded
  if (!range) {
    log("daemon.replay_range: " + range.error());
    return 2;
  }
  engine.range_begin = range->begin;
  engine.range_end = range->end;
  engine.output = c.output;
  engine.output_max_bytes = uint64_t(c.output_max_mib) << 20;
  engine.gpu = settings_.gpu;
  engine.capture = settings_.capture;
  engine.diminish = diminishOptionsFrom(settings_);
  engine.render = renderSettingsFrom(settings_.render);
  engine_ = std::make_unique<Engine>(engine, loop_, *this);
  engine_->start();
  if (!degraded_.empty()) engine_->setBanner(degraded_.begin()->first);  // a storage error found before the engine existed
  openButtons();

  // Reload the last active model and its ROIs.
  std::vector<std::string> state_problems;
  const auto saved = state_dir_.readState(state_problems);
  for (const std::string& problem : state_problems) log("state file: " + problem);
  const std::string model = saved && !saved->model.empty() ? saved->model : c.model;
  if (!model.empty())
    loadModel(model, saved && saved->model == model ? std::optional(saved->rois) : std::nullopt,
              {[](json) {}, [](const std::string& e) { log("start: " + e); }});

  loop_.addTimer(500, [this] { tick(); });
  if (const int period = watchdogPeriodMs(); period > 0) {
    log("watchdog every " + std::to_string(period) + " ms");
    loop_.addTimer(period, [this] {
      // Only a healthy loop pets the watchdog: this timer ran, the 500 ms tick is recent and the
      // render thread went round its loop within the last few seconds.
      const auto since_tick = std::chrono::steady_clock::now() - last_tick_;
      if (since_tick < std::chrono::seconds(5) && engine_->renderAlive(std::chrono::seconds(10))) notifySystemd("WATCHDOG=1");
    });
  }

  loop_.run();

  notifySystemd("STOPPING=1");
  server_->closeAll();
  engine_->stop();
  if (worker_.busy()) log("finishing the work in progress (a save completes; the model stays intact)");
  worker_.stop();
  ::close(signal_fd);
  log("stopped");
  return 0;
}

}  // namespace diminish::daemon
