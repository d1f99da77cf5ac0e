// The daemon's state directory: models/NAME.t3dm, snapshots/NAME-{input,output}.png and
// daemon-state.json (the active model and its ROIs, reloaded at start). Clients give names, never
// paths: a name is 1-64 characters of [A-Za-z0-9._-], not starting with a dot, so it cannot leave
// the directory.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "model/textured_model.h"

namespace diminish::daemon {

// Empty when `name` is acceptable, else why not.
std::string nameError(const std::string& name);

struct PersistentState {
  std::string model;  // active model name; empty: none
  std::vector<CylinderRoi> rois;
};

class StateDir {
 public:
  explicit StateDir(std::filesystem::path root) : root_(std::move(root)) {}
  const std::filesystem::path& root() const { return root_; }
  // Creates the folders; throws std::filesystem::filesystem_error.
  void prepare() const;
  // Removes *.partial files an interrupted save left behind; returns how many.
  int removePartialFiles() const;

  std::filesystem::path modelPath(const std::string& name) const { return root_ / "models" / (name + ".t3dm"); }
  std::filesystem::path snapshotPath(const std::string& name, const std::string& part) const {
    return root_ / "snapshots" / (name + "-" + part + ".png");
  }
  std::vector<std::string> modelNames() const;  // sorted

  std::optional<PersistentState> readState(std::string& error) const;  // nullopt: none (or unreadable, with `error`)
  void writeState(const PersistentState& state) const;                  // atomic; throws on failure

 private:
  std::filesystem::path root_;
};

}  // namespace diminish::daemon
