// Camera pose from 3D-2D correspondences without heap allocation once its buffers have grown:
// EPnP (Lepetit, Moreno-Noguer and Fua 2009, "EPnP: An Accurate O(n) Solution to the PnP
// Problem"; the same steps as OpenCV's port of the authors' code, on fixed-size Eigen matrices)
// inside RANSAC on 5-point samples with the adaptive iteration count of cv::solvePnPRansac, then
// EPnP again on all the inliers and Levenberg-Marquardt on them. It replaces cv::solvePnPRansac(SOLVEPNP_EPNP) on the frame path,
// which allocates ~190 times a call (issue 19).
#pragma once

#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

#include "algo/core/pose.h"

namespace diminish {

// EPnP on every correspondence given (at least 4; pinhole pixels of `k`). Returns false when the
// points are degenerate (fewer than 4, all at one place, or the solve is not finite).
class Epnp {
 public:
  bool solve(const std::vector<cv::Point3f>& object, const std::vector<cv::Point2f>& image, const cv::Matx33d& k,
             WorldToCamera& pose);
  // The same on the correspondences object[index[i]] <-> image[index[i]].
  bool solve(const std::vector<cv::Point3f>& object, const std::vector<cv::Point2f>& image, const int* index, size_t count,
             const cv::Matx33d& k, WorldToCamera& pose);

 private:
  std::vector<double> alphas_;  // 4 barycentric coordinates per correspondence
};

// Levenberg-Marquardt on the reprojection error of the given correspondences (pinhole pixels of
// `k`), from `pose`: what cv::solvePnPRefineLM does (at most 20 iterations, the same minimum)
// without its heap buffers: one 6x6 system on the stack. The update is a rotation and shift
// applied to the whole camera transform, on the left. Leaves `pose` as it is when a point is
// behind the camera at the start.
void refinePoseLm(const std::vector<cv::Point3f>& object, const std::vector<cv::Point2f>& image, const cv::Matx33d& k,
                  WorldToCamera& pose);

struct PnpRansacOptions {
  int max_iterations = 100;
  double reprojection_px = 8;  // inlier when the reprojection error is at most this
  double confidence = 0.99;    // stop when an all-inlier sample has been drawn with this probability
  uint64_t seed = 0x5eed;      // the same draws on every call, as cv::solvePnPRansac's fixed RNG
};

class PnpRansac {
 public:
  // false when no sample gave a pose; `inliers` then is empty. `pose` is the best hypothesis,
  // re-estimated with EPnP on its inliers and refined with refinePoseLm on them (each step kept
  // only when it keeps at least as many inliers); `inliers` are those of `pose`. `guess` (may be
  // null) is one more hypothesis, tried first: a prediction that already holds wins the ties.
  bool solve(const std::vector<cv::Point3f>& object, const std::vector<cv::Point2f>& image, const cv::Matx33d& k,
             const PnpRansacOptions& options, const WorldToCamera* guess, WorldToCamera& pose, std::vector<int>& inliers);

 private:
  // Indices of the correspondences within `threshold2` (squared pixels) at `pose`, into `out`.
  static size_t countInliers(const std::vector<cv::Point3f>& object, const std::vector<cv::Point2f>& image,
                             const cv::Matx33d& k, const WorldToCamera& pose, double threshold2, std::vector<int>* out);
  Epnp epnp_;
  std::vector<int> best_inliers_;
  std::vector<cv::Point3f> in_object_;
  std::vector<cv::Point2f> in_image_;
};

}  // namespace diminish
