// Opens a replay source from a path, telling the kind from what the path holds (or from an
// explicit kind: "middlebury:path" or ReplaySourceOptions::kind). docs/datasets.md has the rules.
#pragma once

#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "hal/camera/datasets/readers.h"
#include "hal/camera/replay/replay_source.h"

namespace diminish::hal {

// The kinds a spec may name: video, image-dir, middlebury, nerf, colmap, tum, visp.
const std::vector<std::string>& replayKinds();

struct ReplaySourceOptions {
  std::string kind;  // empty: detect it from the path
  // Calibration for kinds whose files carry none (video, image-dir, tum): the shared-data text
  // file `fx fy cx cy [k1 ...]`, or a value (e.g. tumFreiburgIntrinsics("fr1")). Not both.
  std::filesystem::path intrinsics_file;
  std::optional<CameraIntrinsics> intrinsics;
  // A ViSP camera XML: makes an image folder a "visp" source.
  std::filesystem::path visp_xml;
  VispCameraSelection visp_camera;
  std::filesystem::path colmap_image_root;  // see ColmapOptions
  double tum_max_time_difference_s = 0.02;
  ReplayOptions replay;
};

// What a spec names, before anything is read: the kind and the path its reader takes.
struct SourceLocation {
  std::string kind;
  std::filesystem::path path;
};
Result<SourceLocation> locateReplaySource(const std::string& spec, const ReplaySourceOptions& options);

// The dataset a spec names (every kind but video), with the calibration the options add.
Result<Dataset> openDataset(const std::string& spec, const ReplaySourceOptions& options);

Result<std::unique_ptr<ReplaySource>> openReplaySource(const std::string& spec, const ReplaySourceOptions& options);

}  // namespace diminish::hal
