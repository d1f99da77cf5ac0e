// The daemon's state directory: models/NAME.t3dm, snapshots/NAME-{input,output}.png and
// daemon-state.json (the active model and its ROIs, reloaded at start). Clients give names, never
// paths: a name is 1-64 characters of [A-Za-z0-9._-], not starting with a dot, so it cannot leave
// the directory.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "algo/model/textured_model.h"

namespace diminish::daemon {

// Empty when `name` is acceptable, else why not.
std::string nameError(const std::string& name);

struct PersistentState {
  std::string model;  // active model name; empty: none
  std::vector<Roi> rois;
};

class StateDir {
 public:
  explicit StateDir(std::filesystem::path root) : root_(std::move(root)) {}
  const std::filesystem::path& root() const { return root_; }
  // Creates the folders; throws std::filesystem::filesystem_error.
  void prepare() const;
  // Removes what interrupted writes left behind (*.partial, the SQLite journal of a partial model,
  // *.partial.png snapshots); returns how many files.
  int removePartialFiles() const;

  std::filesystem::path modelPath(const std::string& name) const { return root_ / "models" / (name + ".t3dm"); }
  std::filesystem::path snapshotPath(const std::string& name, const std::string& part) const {
    return root_ / "snapshots" / (name + "-" + part + ".png");
  }
  std::vector<std::string> modelNames() const;  // sorted

  // nullopt: no state file, or one that is not JSON. A field that is wrong (a bad model name, an
  // ROI that fails validation) is left out with a line in `problems`; the rest is kept.
  std::optional<PersistentState> readState(std::vector<std::string>& problems) const;
  void writeState(const PersistentState& state) const;                  // atomic; throws on failure

 private:
  std::filesystem::path root_;
};

}  // namespace diminish::daemon
