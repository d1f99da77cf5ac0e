// Bundle adjustment of keyframe poses and points (Ceres), run before a captured model is
// saved (beyond the paper). Residuals are in ideal pixels (distortion removed) of each
// keyframe's camera matrix; a Huber loss keeps the odd bad track from pulling the solution.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "algo/model/textured_model.h"

namespace diminish {

// Vertex `vertex` seen at ideal pixel `pixel` in keyframe `keyframe` (an index into
// TexturedModel::keyframes).
struct Observation {
  uint32_t keyframe = 0;
  uint32_t vertex = 0;
  Eigen::Vector2d pixel;
};

struct BundleOptions {
  int max_iterations = 50;
  double huber_px = 1.5;
  bool refine_poses = true;   // false: points only (known poses, e.g. an offline build)
  int fixed_keyframes = 1;    // the first keyframes stay put (the gauge: origin and orientation)
  // > 0: a local adjustment of the last this many keyframes and the points they see; older
  // keyframes stay put and only constrain (what the capture runs at each new keyframe).
  int window_keyframes = 0;
  int threads = 2;
};

struct BundleReport {
  bool ran = false;
  std::string message;        // why it did not run, or Ceres's brief report
  size_t observations = 0;
  double rms_before_px = 0, rms_after_px = 0;
  double median_before_px = 0, median_after_px = 0;
  int iterations = 0;
};

// RMS and median reprojection error (ideal pixels) of the observations.
void reprojectionStatistics(const TexturedModel& model, const std::vector<Observation>& observations, double& rms,
                            double& median);

// Refines the keyframe poses (unless !refine_poses) and vertices in place.
BundleReport bundleAdjust(TexturedModel& model, const std::vector<Observation>& observations,
                          const BundleOptions& options = {});

}  // namespace diminish
