#include "daemon/command_table.h"

#include <cmath>

#include <nlohmann/json.hpp>

namespace diminish::daemon {

namespace {

using F = FieldType;

CommandField field(std::string name, FieldType type, std::string help) { return {std::move(name), type, false, false, {}, std::move(help)}; }
CommandField required(CommandField f) {
  f.required = true;
  return f;
}
CommandField positional(CommandField f) {
  f.positional = true;
  return f;
}
CommandField cli(CommandField f, std::string name) {
  f.cli_name = std::move(name);
  return f;
}

std::vector<CommandSpec> makeTable() {
  using C = Command;
  const CommandField name = required(positional(field("name", F::String, "Model name (letters, digits, . _ -)")));
  return {
      {C::Status, "status", false, {}, "status", "The daemon's state, degraded conditions, model, ROIs, camera"},
      {C::Version, "version", false, {}, "version", "The daemon's version and protocol"},
      {C::Subscribe, "subscribe", false, {}, "subscribe", "Print the daemon's events as they come (one JSON object a line)"},
      {C::Unsubscribe, "unsubscribe", false, {}, "unsubscribe", "Stop the events on this connection"},
      {C::CaptureStart, "capture.start", true, {}, "capture start", "Start capturing (the camera should move around the scene)"},
      {C::CaptureStop, "capture.stop", true, {}, "capture stop", "Stop and build the model (waits for it)"},
      {C::CaptureCancel, "capture.cancel", true, {}, "capture cancel", "Discard the capture in progress"},
      {C::DiminishOn, "diminish.on", true, {}, "diminish on", "Diminish the ROIs (needs a model)"},
      {C::DiminishOff, "diminish.off", true, {}, "diminish off", "Back to passthrough"},
      {C::ModelSave, "model.save", true, {name}, "model save", "Save the current model (and its ROIs) under NAME"},
      {C::ModelLoad, "model.load", true, {name}, "model load", "Load the model NAME"},
      {C::ModelDelete, "model.delete", true, {name}, "model delete", "Delete the model NAME"},
      {C::ModelList, "model.list", false, {}, "model list", "The stored models"},
      {C::ModelInfo, "model.info", false, {positional(field("name", F::String, "Model name (default: the active one)"))}, "model info",
       "About a stored model (default: the active one)"},
      {C::RoiPlace, "roi.place", true,
       {required(positional(field("x", F::Number, "Pixel column of the output"))),
        required(positional(field("y", F::Number, "Pixel row of the output"))),
        cli(field("radius_px", F::Number, "Radius in pixels at its depth (default: daemon.roi_radius_px)"), "radius"),
        cli(field("height_px", F::Number, "Height in pixels at its depth (default: daemon.roi_height_px)"), "height"),
        field("append", F::Flag, "Add to the ROIs instead of replacing them")},
       "roi place", "An ROI standing on the surface under pixel X Y of the output"},
      {C::RoiRegion, "roi.region", true,
       {field("polygon", F::Json, "The region's corners on the output: [[x, y], ...] (pixels)"),
        field("ellipse", F::Json, "An ellipse on the output: {\"centre\": [x, y], \"radii\": [rx, ry], \"angle_deg\": a}"),
        field("append", F::Flag, "Add to the ROIs instead of replacing them")},
       "roi region", "An ROI drawn as an image region (polygon or ellipse) on the output, for fixed and pan-tilt cameras"},
      {C::RoiSet, "roi.set", true,
       {field("base", F::Vector3, "Centre of its base (model units)"), field("axis", F::Vector3, "Its axis (default: the model's up)"),
        field("radius", F::Number, "Radius (model units)"), field("height", F::Number, "Height (model units)"),
        field("roi", F::Json, "One ROI {base, axis, radius, height}"), field("rois", F::Json, "A JSON array of {base, axis, radius, height}"),
        field("append", F::Flag, "Add to the ROIs instead of replacing them")},
       "roi set", "ROIs in model coordinates: one (base, radius, height, axis) or a list (rois)"},
      {C::RoiAdjust, "roi.adjust", true,
       {field("index", F::Integer, "Which ROI (default 0)"), field("move", F::Vector3, "Added to the base (model units)"),
        field("radius_delta", F::Number, "Added to the radius"), field("height_delta", F::Number, "Added to the height"),
        field("tilt", F::Vector3, "Rotation vector applied to the axis (radians)")},
       "roi adjust", "Move, resize or tilt an ROI"},
      {C::RoiClear, "roi.clear", true, {}, "roi clear", "Remove every ROI"},
      {C::Snapshot, "snapshot", true, {positional(field("name", F::String, "Snapshot name (default: snapshot-<UTC time>)"))}, "snapshot",
       "Write the current input and output frames into the state directory"},
      {C::Calibrate, "calibrate", true,
       {positional(field("action", F::String, "start, status, stop or cancel (default start)")),
        field("pattern", F::String, "KIND:COLUMNSxROWS:SPACING_MM, e.g. chessboard:9x6:25 (default: daemon.calibration_pattern)")},
       "calibrate", "Camera calibration from a pattern (start, stop, cancel, status)"},
      {C::ButtonPress, "button.press", true,
       {required(positional(field("button", F::String, "a, b, or ab (both held together: always long)"))),
        positional(field("press", F::String, "short or long (default short)"))},
       "button", "Act as if a kiosk button was pressed (runs its configured action)"},
      {C::ConfigGet, "config.get", false, {positional(field("key", F::String, "section.key (default: all of it, as TOML)"))}, "config get",
       "The daemon's effective configuration, or one option"},
      {C::SourceReplay, "source.replay", true, {positional(field("range", F::String, "A:B, 0-based frame indices, B exclusive"))}, "replay",
       "Play a replayed source again, on frames A:B (default: daemon.replay_range)"},
  };
}

bool hasType(const nlohmann::json& value, FieldType type) {
  switch (type) {
    case FieldType::String: return value.is_string();
    case FieldType::Number: return value.is_number() && std::isfinite(value.get<double>());
    case FieldType::Integer: return value.is_number_integer();
    case FieldType::Flag: return value.is_boolean();
    case FieldType::Vector3:
      if (!value.is_array() || value.size() != 3) return false;
      for (const auto& v : value)
        if (!v.is_number() || !std::isfinite(v.get<double>())) return false;
      return true;
    case FieldType::Json: return value.is_object() || value.is_array();
  }
  return false;
}

std::string typeError(const CommandField& f) {
  switch (f.type) {
    case FieldType::String: return "'" + f.name + "' must be a string";
    case FieldType::Number: return "'" + f.name + "' must be a number (a finite one)";
    case FieldType::Integer: return "'" + f.name + "' must be an integer";
    case FieldType::Flag: return "'" + f.name + "' must be true or false";
    case FieldType::Vector3: return "'" + f.name + "' must be [x, y, z] of finite numbers";
    case FieldType::Json: return "'" + f.name + "' must be a JSON object or array";
  }
  return "'" + f.name + "' has the wrong type";
}

}  // namespace

const std::vector<CommandSpec>& commandTable() {
  static const std::vector<CommandSpec> table = makeTable();
  return table;
}

const CommandSpec* findCommand(std::string_view name) {
  for (const CommandSpec& spec : commandTable())
    if (spec.name == name) return &spec;
  return nullptr;
}

std::string requestFieldError(const CommandSpec& spec, const nlohmann::json& request) {
  for (const CommandField& f : spec.fields) {
    if (!request.contains(f.name)) {
      if (f.required) return "'" + f.name + "' is required";
      continue;
    }
    if (!hasType(request[f.name], f.type)) return typeError(f);
  }
  return {};
}

}  // namespace diminish::daemon
