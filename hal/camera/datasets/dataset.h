// A recorded sequence of views as the dataset readers produce it: image files, with the
// calibration, ground-truth poses and capture times the dataset knows. ReplaySource plays one.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "algo/core/camera_intrinsics.h"
#include "algo/core/pose.h"

namespace diminish::hal {

// One image of a dataset. Its source index is its position in Dataset::views (from 0).
struct DatasetView {
  std::filesystem::path image_path;            // ready to open (the dataset folder joined with its name)
  std::string name;                            // as the dataset names it: file name, COLMAP NAME, file_path
  std::optional<int64_t> timestamp_ns;         // recorded capture time, when the dataset has one
  std::optional<CameraIntrinsics> intrinsics;  // set only when views differ; else Dataset::intrinsics
  std::optional<WorldToCamera> ground_truth;   // OpenCV camera axes: x right, y down, z forward
};

struct Dataset {
  std::string format;                          // "middlebury", "nerf", "colmap", "tum", "visp", "image-dir"
  std::filesystem::path origin;                // the file or folder it was read from
  std::optional<CameraIntrinsics> intrinsics;  // shared by every view that has none of its own
  std::vector<DatasetView> views;

  // The calibration of view `index`: its own, else the shared one; null when unknown.
  const CameraIntrinsics* intrinsicsOf(size_t index) const {
    if (index >= views.size()) return nullptr;
    if (views[index].intrinsics) return &*views[index].intrinsics;
    return intrinsics ? &*intrinsics : nullptr;
  }
  // True when every view has a recorded timestamp (otherwise replay makes them from a rate).
  bool hasTimestamps() const {
    for (const auto& v : views)
      if (!v.timestamp_ns) return false;
    return !views.empty();
  }
  size_t groundTruthCount() const {
    size_t n = 0;
    for (const auto& v : views) n += v.ground_truth.has_value();
    return n;
  }
};

}  // namespace diminish::hal
