// The control commands of diminishd, each once (in the manner of mpv's mp_cmds[]): its name on
// the wire, whether it changes state, its typed fields, its diminishctl form and one line of help.
// The daemon checks every request against it and dispatches on `Command` (a switch the compiler
// checks for completeness); diminishctl builds its subcommands and help from it; a test checks
// docs/protocol.md against it. It is plain data: diminishctl links it without the daemon.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json_fwd.hpp>

namespace diminish::daemon {

// The protocol's version, in the version object a client gets at connect and in `version`.
constexpr int kProtocolVersion = 1;

enum class Command {
  Status, Version, Subscribe, Unsubscribe,
  CaptureStart, CaptureStop, CaptureCancel,
  DiminishOn, DiminishOff,
  ModelSave, ModelLoad, ModelDelete, ModelList, ModelInfo,
  RoiPlace, RoiRegion, RoiSet, RoiAdjust, RoiClear,
  Snapshot, Calibrate, ButtonPress, ConfigGet, SourceReplay,
};

enum class FieldType {
  String,
  Number,   // any finite JSON number
  Integer,  // a JSON integer (signed or unsigned, any size)
  Flag,     // true or false
  Vector3,  // [x, y, z] of finite numbers; diminishctl takes X,Y,Z
  Json,     // an object or an array, checked by the command itself; diminishctl takes JSON text
};

struct CommandField {
  std::string name;      // in the request
  FieldType type = FieldType::String;
  bool required = false;
  bool positional = false;  // diminishctl takes it as a positional word, in table order
  std::string cli_name;     // diminishctl's --option when it differs from the field's name (dashes for '_')
  std::string help;
};

struct CommandSpec {
  Command id;
  std::string name;          // "capture.start"
  bool changes_state = true;  // false: anyone who may connect may run it
  std::vector<CommandField> fields;
  std::string cli;           // diminishctl words: "capture start"
  std::string help;
};

// Every command, in the order docs/protocol.md lists them.
const std::vector<CommandSpec>& commandTable();
// Null when there is no command of that name.
const CommandSpec* findCommand(std::string_view name);

// Checks `request`'s fields against `spec`: each field present has its type, each required one is
// there. Fields the command does not know are left alone (a newer client may send more). Empty
// when the request fits, else the error ("'name' must be a string", "'x' is required").
std::string requestFieldError(const CommandSpec& spec, const nlohmann::json& request);

}  // namespace diminish::daemon
