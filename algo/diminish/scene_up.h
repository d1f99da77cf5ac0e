// The scene's up axis, estimated from the T-3DM itself: the ROI cylinders of section 4.2 stand
// on the supporting surface and rise along its normal, and a monocular capture has no gravity.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>

#include <Eigen/Core>

#include "algo/model/textured_model.h"

namespace diminish {

struct SceneUpOptions {
  int iterations = 500;            // RANSAC hypotheses (three vertices each)
  // A vertex lies on the plane when nearer than this fraction of the scene's scale: the median
  // distance of the vertices from their median point.
  double relative_tolerance = 0.02;
  double min_fraction = 0.3;       // of all vertices, for the plane to count as dominant
  size_t min_inliers = 20;
  uint32_t seed = 1;               // the estimate is deterministic for a given model
};

struct ScenePlane {
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();  // unit normal, towards the keyframe cameras
  double offset = 0;               // plane: up . x = offset
  size_t inliers = 0;              // vertices within `tolerance` of the refined plane
  double fraction = 0;             // inliers / vertices
  double tolerance = 0;            // in model units
  size_t cameras_above = 0, cameras_below = 0;
};

// The dominant plane (RANSAC over the vertices, refined by least squares on its inliers) with
// its normal oriented towards the side where most keyframe cameras are. nullopt, with the reason
// in `why`, when the model has too few vertices, no plane holds enough of them, or no keyframe
// camera tells the two sides apart.
std::optional<ScenePlane> estimateScenePlane(const TexturedModel& model, const SceneUpOptions& options,
                                             std::string* why = nullptr);

// The scene's up axis from the model: normal of its dominant plane (RANSAC over the vertices), oriented towards the
// side where the keyframe cameras are. nullopt when no plane holds enough vertices (say why through an out-string).
std::optional<Eigen::Vector3d> estimateSceneUp(const TexturedModel& model, std::string* why = nullptr);

}  // namespace diminish
