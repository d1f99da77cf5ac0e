#include "state_dir.h"

#include <algorithm>
#include <cctype>
#include <fstream>

#include <nlohmann/json.hpp>

#include "core/atomic_file.h"
#include "protocol_json.h"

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

int StateDir::removePartialFiles() const {
  int removed = 0;
  std::error_code ec;
  for (const auto& dir : {root_, root_ / "models"})
    for (const auto& entry : fs::directory_iterator(dir, ec))
      if (entry.path().extension() == ".partial" && fs::remove(entry.path(), ec)) ++removed;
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

std::optional<PersistentState> StateDir::readState(std::string& error) const {
  const fs::path file = root_ / "daemon-state.json";
  std::ifstream in(file);
  if (!in) return std::nullopt;
  try {
    const nlohmann::json j = nlohmann::json::parse(in);
    PersistentState state;
    state.model = j.value("model", "");
    if (!state.model.empty() && !nameError(state.model).empty()) throw std::runtime_error("bad model name");
    for (const auto& r : j.value("rois", nlohmann::json::array())) state.rois.push_back(roiFromJson(r));
    return state;
  } catch (const std::exception& e) {
    error = file.string() + ": " + e.what();
    return std::nullopt;
  }
}

void StateDir::writeState(const PersistentState& state) const {
  nlohmann::json j;
  j["model"] = state.model;
  j["rois"] = nlohmann::json::array();
  for (const auto& r : state.rois) j["rois"].push_back(roiToJson(r));
  if (const std::string error = writeFileAtomically(root_ / "daemon-state.json", j.dump(2) + "\n"); !error.empty())
    throw std::runtime_error(error);
}

}  // namespace diminish::daemon
