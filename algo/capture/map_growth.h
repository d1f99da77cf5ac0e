// Map growth (beyond the paper): as the camera explores, corners detected in keyframes where
// the mesh does not reach are tracked as candidates; at a later keyframe with enough baseline
// they are triangulated from the two keyframe poses and join the one model: new vertices
// (never a second copy of an existing one) and new triangles meshed in the later keyframe,
// only where the existing mesh does not already cover that view (no overlapping triangles).
#pragma once

#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

#include "algo/capture/bundle_adjustment.h"
#include "algo/capture/capture_options.h"
#include "algo/capture/feature_tracking.h"
#include "algo/capture/mesh_builder.h"
#include "algo/model/textured_model.h"

namespace diminish {

struct GrowthStep {
  size_t triangulated = 0;     // candidates that became vertices
  size_t rejected = 0;         // candidates dropped (reprojection, cheirality, too old)
  size_t new_candidates = 0;   // corners detected in this keyframe's uncovered area
  MeshStats mesh;
};

class MapGrowth {
 public:
  MapGrowth(const CameraIntrinsics& intrinsics, const CaptureOptions& options);

  // Follows the candidates from the previous frame into this one (drops lost ones); LK starts
  // from `prediction` applied to their previous positions (a homography; identity: none).
  void track(LkTracker& tracker, const LkPyramid& previous, const LkPyramid& current,
             const cv::Matx33d& prediction = cv::Matx33d::eye());

  // At keyframe `keyframe` (already in `model`): triangulates the candidates that have enough
  // baseline since their origin keyframe, adds them as vertices with their two observations,
  // meshes them in this keyframe, then detects new candidates in this keyframe's grey image
  // where the mesh does not reach and away from `occupied` (pixels already tracked). The new
  // vertices' ids and their pixels in this frame (as seen, distorted) are appended to the last
  // two arguments.
  GrowthStep onKeyframe(TexturedModel& model, std::vector<Observation>& observations, uint32_t keyframe,
                        const cv::Mat& grey, const std::vector<cv::Point2f>& occupied,
                        std::vector<uint32_t>& new_vertices, std::vector<cv::Point2f>& new_pixels);

  size_t candidates() const { return pixels_.size(); }
  const std::vector<cv::Point2f>& candidatePixels() const { return pixels_; }
  void clear();

 private:
  CameraIntrinsics intrinsics_, ideal_;
  cv::Matx33d k_;
  CaptureOptions options_;
  MeshCulling culling_;
  // One entry per candidate: where it is now (distorted), where it started.
  std::vector<cv::Point2f> pixels_, next_;
  std::vector<uint32_t> origin_keyframe_;
  std::vector<cv::Point2f> origin_ideal_;
  std::vector<uchar> ok_;
  cv::Mat mask_, coverage_;
  std::vector<cv::Point2f> ideal_now_;
};

}  // namespace diminish
