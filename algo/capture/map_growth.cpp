#include "algo/capture/map_growth.h"

#include <cmath>

#include <opencv2/imgproc.hpp>

#include "algo/capture/two_view_geometry.h"

namespace diminish {

namespace {
constexpr double kDegree = M_PI / 180.0;
constexpr uint32_t kMaxCandidateAge = 12;  // keyframes a candidate may wait for its baseline
}  // namespace

MapGrowth::MapGrowth(const CameraIntrinsics& intrinsics, const CaptureOptions& options)
    : intrinsics_(intrinsics),
      ideal_(intrinsics.withoutDistortion()),
      k_(intrinsics.cameraMatrix()),
      options_(options),
      culling_(MeshCulling::from(options, intrinsics)) {}

void MapGrowth::clear() {
  pixels_.clear();
  origin_keyframe_.clear();
  origin_ideal_.clear();
}

void MapGrowth::track(LkTracker& tracker, const LkPyramid& previous, const LkPyramid& current,
                      const cv::Matx33d& prediction) {
  if (pixels_.empty()) return;
  next_.resize(pixels_.size());
  for (size_t i = 0; i < pixels_.size(); ++i) {
    const cv::Vec3d q = prediction * cv::Vec3d(pixels_[i].x, pixels_[i].y, 1);
    const bool usable = q[2] > 1e-9 && std::abs(q[0] / q[2]) < 1e5 && std::abs(q[1] / q[2]) < 1e5;
    next_[i] = usable ? cv::Point2f(float(q[0] / q[2]), float(q[1] / q[2])) : pixels_[i];
  }
  tracker.track(previous, current, pixels_, next_, ok_, true);
  size_t kept = 0;
  for (size_t i = 0; i < pixels_.size(); ++i)
    if (ok_[i]) {
      pixels_[kept] = next_[i];
      origin_keyframe_[kept] = origin_keyframe_[i];
      origin_ideal_[kept] = origin_ideal_[i];
      ++kept;
    }
  pixels_.resize(kept);
  origin_keyframe_.resize(kept);
  origin_ideal_.resize(kept);
}

GrowthStep MapGrowth::onKeyframe(TexturedModel& model, std::vector<Observation>& observations, uint32_t keyframe,
                                 const cv::Mat& grey, const std::vector<cv::Point2f>& occupied,
                                 std::vector<uint32_t>& new_vertices, std::vector<cv::Point2f>& new_pixels) {
  GrowthStep step;
  const WorldToCamera& pose = model.keyframes[keyframe].pose;
  const Eigen::Vector3d centre = pose.cameraCentre();
  undistortToIdeal(intrinsics_, pixels_, ideal_now_);

  // 1. Triangulate the candidates whose baseline is now enough.
  std::vector<uint32_t> added;
  size_t kept = 0;
  for (size_t i = 0; i < pixels_.size(); ++i) {
    const uint32_t origin = origin_keyframe_[i];
    bool keep = true;
    if (origin != keyframe && model.vertices.size() < size_t(options_.max_vertices)) {
      const WorldToCamera& origin_pose = model.keyframes[origin].pose;
      const Eigen::Vector2d a = toNormalised(k_, origin_ideal_[i]), b = toNormalised(k_, ideal_now_[i]);
      const Eigen::Vector3d x = triangulateLinear({origin_pose, pose}, {a, b});
      const bool in_front = x.allFinite() && origin_pose.apply(x).z() > 0 && pose.apply(x).z() > 0;
      const double angle = in_front ? triangulationAngle(x, origin_pose.cameraCentre(), centre) : 0;
      if (in_front && angle >= options_.growth_min_angle_deg * kDegree) {
        const double e1 = (projectIdeal(k_, origin_pose, x) - Eigen::Vector2d(origin_ideal_[i].x, origin_ideal_[i].y)).norm();
        const double e2 = (projectIdeal(k_, pose, x) - Eigen::Vector2d(ideal_now_[i].x, ideal_now_[i].y)).norm();
        keep = false;
        if (e1 <= options_.max_reprojection_px && e2 <= options_.max_reprojection_px) {
          const uint32_t id = uint32_t(model.vertices.size());
          model.vertices.push_back(x.cast<float>());
          observations.push_back({origin, id, Eigen::Vector2d(origin_ideal_[i].x, origin_ideal_[i].y)});
          observations.push_back({keyframe, id, Eigen::Vector2d(ideal_now_[i].x, ideal_now_[i].y)});
          added.push_back(id);
          new_vertices.push_back(id);
          new_pixels.push_back(pixels_[i]);
          ++step.triangulated;
        } else {
          ++step.rejected;
        }
      } else if (keyframe - origin > kMaxCandidateAge) {
        keep = false;
        ++step.rejected;
      }
    }
    if (keep) {
      pixels_[kept] = pixels_[i];
      origin_keyframe_[kept] = origin_keyframe_[i];
      origin_ideal_[kept] = origin_ideal_[i];
      ++kept;
    }
  }
  pixels_.resize(kept);
  origin_keyframe_.resize(kept);
  origin_ideal_.resize(kept);

  // 2. Mesh the new vertices in this keyframe, around and against the existing mesh.
  if (!added.empty()) step.mesh = extendMeshInView(model.triangles, model.vertices, added, pose, ideal_, culling_);

  // 3. New candidates where the mesh does not reach, away from what is already tracked.
  const int budget = options_.max_corners - int(occupied.size() + pixels_.size() + new_pixels.size());
  if (budget > 0 && model.vertices.size() < size_t(options_.max_vertices)) {
    rasteriseMesh(model.triangles, model.vertices, pose, ideal_, coverage_, 1);
    cv::bitwise_not(coverage_, mask_);
    const int radius = std::max(1, int(std::lround(options_.corner_min_distance_px)));
    const auto block = [&](const cv::Point2f& p) { cv::circle(mask_, cv::Point(int(p.x), int(p.y)), radius, 0, -1); };
    for (const auto& p : occupied) block(p);
    for (const auto& p : pixels_) block(p);
    for (const auto& p : new_pixels) block(p);
    std::vector<cv::Point2f> corners;
    detectHarrisCorners(grey, mask_, budget, options_, corners);
    std::vector<cv::Point2f> ideal;
    undistortToIdeal(intrinsics_, corners, ideal);
    for (size_t i = 0; i < corners.size(); ++i) {
      pixels_.push_back(corners[i]);
      origin_keyframe_.push_back(keyframe);
      origin_ideal_.push_back(ideal[i]);
    }
    step.new_candidates = corners.size();
  }
  return step;
}

}  // namespace diminish
