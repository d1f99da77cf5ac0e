// The handlers of the command table (command_table.h): the socket, diminishctl and the buttons
// all end up here, one implementation of each command.
#include <cmath>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <sstream>

#include <opencv2/imgcodecs.hpp>

#include "algo/core/atomic_file.h"
#include "algo/diminish/scene_up.h"
#include "algo/model/model_store.h"
#include "config/option_mapping.h"
#include "daemon/daemon.h"
#include "daemon/protocol_json.h"
#include "daemon/request_fields.h"
#include "generated/build_config.h"

namespace diminish::daemon {

using nlohmann::json;
namespace fs = std::filesystem;

namespace {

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
  if (const Result<void> replaced = replaceWithTemporary(temporary, path); !replaced) throw std::runtime_error(replaced.error());
}

// A pixel coordinate of roi.place or roi.region: any JSON number, but one far beyond any picture is refused
// here (a double that does not fit a float would be undefined behaviour to convert).
float pixelCoordinate(const json& value) {
  constexpr double kReach = 1e6;
  const double v = value.get<double>();
  if (!(std::abs(v) <= kReach)) throw std::invalid_argument("pixel coordinates must lie within 1e6 of the picture");
  return float(v);
}

// [x, y] in pixels of the output; `what` names it in the error.
cv::Point2f pixelPair(const json& value, const std::string& what) {
  if (!value.is_array() || value.size() != 2 || !value[0].is_number() || !value[1].is_number())
    throw std::invalid_argument(what + " must be [x, y] (pixels of the output)");
  return {pixelCoordinate(value[0]), pixelCoordinate(value[1])};
}

}  // namespace

// ---- requests ----

void Daemon::handleRequest(uint64_t client, const Peer& peer, const json& id, const json& request) {
  Reply reply{[this, client, id](json data) { server_->replyOk(client, id, std::move(data)); },
              [this, client, id](const std::string& error) { server_->replyError(client, id, error); }};
  runCommand(peer, request, reply, client);
}

void Daemon::runCommand(const Peer& peer, const json& request, Reply reply, uint64_t client) {
  const std::string cmd = request["cmd"].get<std::string>();
  const CommandSpec* spec = findCommand(cmd);
  if (!spec) return reply.error("unknown command '" + cmd + "'");
  if (spec->changes_state && !peer.may_change_state) {
    logLine("refused '" + cmd + "' from uid " + std::to_string(peer.uid) + " (not root, not in the daemon's group)");
    return reply.error("permission denied: '" + cmd + "' changes state (root or the daemon's group only)");
  }
  if (const std::string why = requestFieldError(*spec, request); !why.empty()) return reply.error(cmd + ": " + why);
  try {
    dispatch(spec->id, request, reply, client);
  } catch (const std::exception& e) {
    reply.error(cmd + ": " + e.what());
  }
}

// The request's fields have the types the table gives them (handleRequest checked).
void Daemon::dispatch(Command command, const json& r, Reply reply, uint64_t client) {
  switch (command) {
    case Command::Status: return reply.ok(status());
    case Command::Version:
      return reply.ok({{"daemon", "diminishd"}, {"version", DIMINISH_VERSION}, {"protocol", kProtocolVersion}});
    case Command::Subscribe:
    case Command::Unsubscribe:
      server_->setSubscribed(client, command == Command::Subscribe);
      return reply.ok({{"subscribed", command == Command::Subscribe}});
    case Command::CaptureStart: return startCapture(reply);
    case Command::CaptureStop: return stopCapture(reply);
    case Command::CaptureCancel: return cancelCapture(reply);
    case Command::DiminishOn: return setDiminish(true, reply);
    case Command::DiminishOff: return setDiminish(false, reply);
    case Command::ModelSave: return saveModel(text(r, "name"), reply);
    case Command::ModelLoad: return loadModel(text(r, "name"), std::nullopt, reply);
    case Command::ModelDelete: return deleteModel(text(r, "name"), reply);
    case Command::ModelList: return listModels(reply);
    case Command::ModelInfo: return modelInfo(text(r, "name"), reply);
    case Command::RoiPlace: {
      const double radius = number(r, "radius_px", settings_.daemon.roi_radius_px);
      const double height = number(r, "height_px", settings_.daemon.roi_height_px);
      if (radius <= 0 || height <= 0) throw std::invalid_argument("radius_px and height_px must be positive");
      return placeRoi({pixelCoordinate(r["x"]), pixelCoordinate(r["y"])}, radius, height, flag(r, "append", false), reply);
    }
    case Command::RoiRegion: return placeRegion(r, reply);
    case Command::RoiSet: return setRoisFromRequest(r, reply);
    case Command::RoiAdjust: return adjustRoi(r, reply);
    case Command::RoiClear:
      setRois({});
      return reply.ok(json::object());
    case Command::Snapshot: return snapshot(text(r, "name"), reply);
    case Command::Calibrate: return calibrate(r, reply);
    case Command::ButtonPress: {
      const std::string button = text(r, "button"), press = text(r, "press", "short");
      if (button != "a" && button != "b" && button != "ab") throw std::invalid_argument("'button' is a, b or ab (both held)");
      if (button == "ab" && press != "long") throw std::invalid_argument("buttons a and b together are a long press");
      if (press != "short" && press != "long") throw std::invalid_argument("'press' is short or long");
      return reply.ok({{"action", toString(pressButton(button, press == "long"))}});
    }
    case Command::ConfigGet: return getConfig(text(r, "key"), reply);
    case Command::SourceReplay: return replaySource(text(r, "range", settings_.daemon.replay_range), reply);
  }
  reply.error("a command without a handler");  // unreachable: -Wswitch names a missing case
}

void Daemon::listModels(Reply reply) {
  json models = json::array();
  for (const std::string& name : state_dir_.modelNames()) {
    std::error_code ec;
    models.push_back({{"name", name}, {"bytes", fs::file_size(state_dir_.modelPath(name), ec)}, {"active", name == model_name_}});
  }
  reply.ok({{"models", models}});
}

// One ROI from top-level fields (base, radius, height, axis), one as "roi", or a list as "rois".
void Daemon::setRoisFromRequest(const json& r, Reply reply) {
  if (!model_) return reply.error("no model");
  json list;
  if (r.contains("rois")) {
    if (!r["rois"].is_array()) throw std::invalid_argument("'rois' must be an array");
    list = r["rois"];
  } else if (r.contains("roi")) {
    list = json::array({r["roi"]});
  } else if (r.contains("base")) {
    json one = {{"base", r["base"]}};
    for (const char* key : {"axis", "radius", "height"})
      if (r.contains(key)) one[key] = r[key];
    list = json::array({one});
  } else {
    throw std::invalid_argument("give base, radius and height (one ROI), 'roi' (one) or 'rois' (a list)");
  }
  std::vector<Roi> rois = flag(r, "append", false) ? rois_ : std::vector<Roi>{};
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
  reply.ok({{"count", rois_.size()}});
}

// An image region drawn on the output: a polygon of pixels, or an ellipse made one.
void Daemon::placeRegion(const json& r, Reply reply) {
  if (r.contains("polygon") == r.contains("ellipse")) throw std::invalid_argument("give 'polygon' or 'ellipse' (one of them)");
  std::vector<cv::Point2f> outline;
  if (r.contains("polygon")) {
    const json& polygon = r["polygon"];
    if (!polygon.is_array() || polygon.size() < 3 || polygon.size() > kMaxRoiOutlinePoints)
      throw std::invalid_argument("'polygon' must be an array of 3 to " + std::to_string(kMaxRoiOutlinePoints) + " points [x, y]");
    for (const json& point : polygon) outline.push_back(pixelPair(point, "each point of 'polygon'"));
  } else {
    const json& e = r["ellipse"];
    if (!e.is_object() || !e.contains("centre") || !e.contains("radii"))
      throw std::invalid_argument("'ellipse' needs 'centre' and 'radii' ([x, y], pixels of the output)");
    if (e.contains("angle_deg") && !e["angle_deg"].is_number()) throw std::invalid_argument("'angle_deg' must be a number");
    const cv::Point2f centre = pixelPair(e["centre"], "'centre'"), radii = pixelPair(e["radii"], "'radii'");
    outline = ellipseOutline(centre, {radii.x, radii.y}, e.value("angle_deg", 0.0));
  }
  placeRoi([outline](const DiminishPipeline& pipeline) { return pipeline.placeRegion(outline); }, flag(r, "append", false), reply);
}

void Daemon::adjustRoi(const json& r, Reply reply) {
  const size_t index = listIndex(r, "index", rois_.size(), "ROI");
  RoiAdjustment adjustment;
  if (r.contains("move")) adjustment.move = vectorFromJson(r["move"], "'move'");
  if (r.contains("tilt")) adjustment.tilt = vectorFromJson(r["tilt"], "'tilt'");
  adjustment.radius_delta = number(r, "radius_delta", 0);
  adjustment.height_delta = number(r, "height_delta", 0);
  if (rois_[index].isRegion())
    if (const std::string why = regionAdjustmentError(adjustment); !why.empty())
      return reply.error("ROI " + std::to_string(index) + " not changed: " + why);
  std::vector<Roi> rois = rois_;
  rois[index] = diminish::adjustRoi(rois[index], adjustment);
  if (const std::string why = roiBoundsError(rois[index], roi_bounds_); !why.empty())
    return reply.error("ROI " + std::to_string(index) + " not changed: " + why);
  setRois(rois);
  reply.ok({{"roi", roiToJson(rois_[index])}});
}

// "section.name": that option's value as TOML, read from the option table.
void Daemon::getConfig(const std::string& key, Reply reply) {
  if (key.empty()) return reply.ok({{"text", printSettings(settings_)}});
  const std::optional<std::string> value = printOption(settings_, key);
  if (!value) return reply.error("unknown option '" + key + "'");
  reply.ok({{"key", key}, {"value", *value}});
}

// ---- actions (shared by the socket and the buttons) ----

void Daemon::startCapture(Reply reply) {
  if (mode_ == Mode::Capturing || mode_ == Mode::Building) return reply.error(std::string("already ") + toString(mode_));
  if (mode_ == Mode::Calibrating) return reply.error("calibrating: stop or cancel the calibration first");
  if (!source_open_) return reply.error("no camera: " + (degraded_.count(Condition::NoCamera) ? degraded_[Condition::NoCamera] : std::string("not open yet")));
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
    if (!session || !session->noModelReason().empty()) {
      const std::string why = !session ? "no capture session" : session->noModelReason();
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
        logLine("capture: model built: " + message);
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
  logLine("capture discarded");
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
  placeRoi([=](const DiminishPipeline& pipeline) { return pipeline.placeRoi(pixel, radius_px, height_px); }, append, reply);
}

void Daemon::placeRoi(Engine::RoiPlacement place, bool append, Reply reply) {
  if (!model_) return reply.error("no model");
  engine_->placeRoi(std::move(place),
                    [this, append, reply](std::optional<Roi> roi, std::string error) {
                      if (!roi) return reply.error(source_ended_ ? error + " (" + kSourceEnded + ")" : error);
                      if (const std::string why = roiBoundsError(*roi, roi_bounds_); !why.empty())
                        return reply.error("the ROI placed there is not usable: " + why);
                      std::vector<Roi> rois = append ? rois_ : std::vector<Roi>{};
                      rois.push_back(*roi);
                      setRois(rois);
                      logLine("roi placed");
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
          setDegraded(Condition::StorageError, true, error);
          return reply.error("snapshot: " + error);
        }
        setDegraded(Condition::StorageError, false);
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
  logLine("saving the model as '" + name + "'");
  worker_.submit([this, copy, path, identity, name, reply] {
    std::string error;
    try {
      fs::create_directories(path.parent_path());
      writeWholeModel(*copy, path.string(), identity, diminishOptionsFrom(settings_).tracking);
    } catch (const std::exception& e) {
      error = e.what();
    }
    loop_.post([this, path, name, error, reply] {
      if (!error.empty()) {
        setDegraded(Condition::StorageError, true, "saving '" + name + "': " + error);
        return reply.error("saving '" + name + "': " + error);
      }
      setDegraded(Condition::StorageError, false);
      model_name_ = name;
      persistState();
      logLine("model saved as '" + name + "'");
      event({{"type", "model"}, {"event", "saved"}, {"name", name}});
      std::error_code ec;
      reply.ok({{"name", name}, {"bytes", fs::file_size(path, ec)}});
    });
  });
}

void Daemon::loadModel(const std::string& name, std::optional<std::vector<Roi>> rois, Reply reply) {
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
      logLine("model '" + name + "' loaded: " + std::to_string(model->keyframes.size()) + " keyframes, " +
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
              {"camera_motion", m.camera_motion},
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
  logLine("replaying " + settings_.daemon.source + (range_text.empty() ? "" : " frames " + range_text));
  event({{"type", "source"}, {"event", "replay"}, {"range", range_text}});
  publishStatus();
  reply.ok({{"range", range_text}, {"mode", toString(settings_.daemon.replay_mode)}});
}


}  // namespace diminish::daemon
