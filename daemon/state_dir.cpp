#include "daemon/state_dir.h"

#include <algorithm>
#include <cctype>
#include <cstring>
#include <fstream>

#include <nlohmann/json.hpp>

#include "algo/core/atomic_file.h"
#include "daemon/protocol_json.h"

namespace diminish::daemon {

namespace fs = std::filesystem;

std::string nameError(const std::string& name) {
  if (name.empty()) return "a name is needed";
  if (name.size() > 64) return "a name has at most 64 characters";
  if (name.front() == '.') return "a name may not start with '.'";
  for (char c : name)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-'))
      return "a name is made of letters, digits, '.', '_' and '-' (no paths)";
  return {};
}

void StateDir::prepare() const {
  fs::create_directories(root_ / "models");
  fs::create_directories(root_ / "snapshots");
}

namespace {

// What an interrupted write leaves: NAME.partial (a model or the state file), SQLite's files beside
// a partial model (NAME.t3dm.partial-journal, -wal, -shm) and NAME.partial.png (a snapshot). The
// journal of a real model (NAME.t3dm-journal) is never one of them: SQLite needs it to roll back.
bool leftByAnInterruptedWrite(const fs::path& file) {
  const std::string name = file.filename().string();
  for (const char* suffix : {".partial", ".partial-journal", ".partial-wal", ".partial-shm", ".partial.png"})
    if (name.size() > std::strlen(suffix) && name.ends_with(suffix)) return true;
  return false;
}

}  // namespace

int StateDir::removePartialFiles() const {
  int removed = 0;
  std::error_code ec;
  for (const auto& dir : {root_, root_ / "models", root_ / "snapshots"})
    for (const auto& entry : fs::directory_iterator(dir, ec))
      if (entry.is_regular_file(ec) && leftByAnInterruptedWrite(entry.path()) && fs::remove(entry.path(), ec)) ++removed;
  return removed;
}

std::vector<std::string> StateDir::modelNames() const {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(root_ / "models", ec))
    if (entry.is_regular_file() && entry.path().extension() == ".t3dm") names.push_back(entry.path().stem().string());
  std::sort(names.begin(), names.end());
  return names;
}

std::optional<PersistentState> StateDir::readState(std::vector<std::string>& problems) const {
  const fs::path file = root_ / "daemon-state.json";
  std::ifstream in(file);
  if (!in) return std::nullopt;
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
  } catch (const std::exception& e) {
    problems.push_back(file.string() + ": " + e.what());
    return std::nullopt;
  }
  if (!j.is_object()) {
    problems.push_back(file.string() + ": not a JSON object");
    return std::nullopt;
  }
  // Each field on its own: one bad ROI (or a bad list) never drops the model or the other ROIs.
  PersistentState state;
  if (j.contains("model")) {
    const nlohmann::json& model = j["model"];
    if (!model.is_string()) {
      problems.push_back(file.string() + ": 'model' must be a string");
    } else if (const std::string name = model.get<std::string>(); !name.empty()) {
      if (const std::string why = nameError(name); why.empty()) state.model = name;
      else problems.push_back(file.string() + ": 'model': " + why);
    }
  }
  if (j.contains("rois")) {
    if (!j["rois"].is_array()) {
      problems.push_back(file.string() + ": 'rois' must be an array");
    } else {
      for (size_t i = 0; i < j["rois"].size(); ++i) {
        try {
          state.rois.push_back(roiFromJson(j["rois"][i]));
        } catch (const std::exception& e) {
          problems.push_back(file.string() + ": ROI " + std::to_string(i) + " left out: " + e.what());
        }
      }
    }
  }
  return state;
}

void StateDir::writeState(const PersistentState& state) const {
  nlohmann::json j;
  j["model"] = state.model;
  j["rois"] = nlohmann::json::array();
  for (const auto& r : state.rois) j["rois"].push_back(roiToJson(r));
  if (const Result<void> written = writeFileAtomically(root_ / "daemon-state.json", j.dump(2) + "\n"); !written)
    throw std::runtime_error(written.error());
}

}  // namespace diminish::daemon
