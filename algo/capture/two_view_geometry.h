// Two-view and multi-view geometry used by the bootstrap, map growth and the offline build.
// Points are "ideal" pixels: lens distortion removed, same camera matrix K.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "algo/capture/capture_options.h"
#include "algo/core/pose.h"

namespace diminish {

// Essential matrix by RANSAC: five-point (Nister, OpenCV) or eight-point (the paper's:
// Hartley-normalised eight-point inside our own RANSAC loop, projected onto the essential
// manifold). `inliers[i]` = 1 for points within `threshold_px` (Sampson distance).
std::optional<Eigen::Matrix3d> estimateEssential(const std::vector<cv::Point2f>& first,
                                                 const std::vector<cv::Point2f>& second, const cv::Matx33d& k,
                                                 EssentialSolver solver, double threshold_px,
                                                 std::vector<uchar>& inliers, unsigned seed = 1);

// The one of E's four decompositions that puts the most inliers in front of both cameras.
// Clears inliers behind a camera. Translation has unit length.
RelativePose recoverPoseFromEssential(const Eigen::Matrix3d& e, const std::vector<cv::Point2f>& first,
                                      const std::vector<cv::Point2f>& second, const cv::Matx33d& k,
                                      std::vector<uchar>& inliers);

// Linear (DLT) triangulation of one point seen in several views (normalised coordinates x/z, y/z).
Eigen::Vector3d triangulateLinear(const std::vector<WorldToCamera>& poses, const std::vector<Eigen::Vector2d>& normalised);

// Ideal pixel to normalised coordinates and back.
Eigen::Vector2d toNormalised(const cv::Matx33d& k, const cv::Point2f& pixel);
Eigen::Vector2d projectIdeal(const cv::Matx33d& k, const WorldToCamera& pose, const Eigen::Vector3d& world);

// Angle (radians) at `point` between the rays to two camera centres.
double triangulationAngle(const Eigen::Vector3d& point, const Eigen::Vector3d& centre_a, const Eigen::Vector3d& centre_b);

}  // namespace diminish
