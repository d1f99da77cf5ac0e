#include "algo/capture/bootstrapper.h"

#include <algorithm>
#include <cmath>

#include "algo/capture/rotation_sweep.h"
#include "algo/capture/two_view_geometry.h"
#include "algo/core/numbers.h"

namespace diminish {

namespace {

constexpr double kDegree = M_PI / 180.0;

}  // namespace

Bootstrapper::Bootstrapper(const CameraIntrinsics& intrinsics, const CaptureOptions& options)
    : intrinsics_(intrinsics), k_(intrinsics.cameraMatrix()), options_(options), tracker_(options) {}

BootstrapUpdate Bootstrapper::start(const cv::Mat& image, const cv::Mat& grey, int64_t index, int64_t timestamp_ns) {
  ++attempts_;
  frames_ = 0;
  initial_pixels_.clear();
  detectHarrisCorners(grey, cv::Mat(), options_.max_corners, options_, initial_pixels_);
  current_pixels_ = initial_pixels_;
  image.copyTo(initial_image_);
  initial_index_ = index;
  initial_timestamp_ = timestamp_ns;
  BootstrapUpdate update;
  update.tracks = initial_pixels_.size();
  if (int(initial_pixels_.size()) < options_.min_tracks) {
    started_ = false;
    update.status = BootstrapStatus::Failed;
    update.message = "too few tracks: only " + std::to_string(initial_pixels_.size()) + " corners in frame " +
                     std::to_string(index) + " (need " + std::to_string(options_.min_tracks) + ")";
    failures_.push_back(update.message);
    return update;
  }
  started_ = true;
  update.message = "initial frame " + std::to_string(index) + ": " + std::to_string(initial_pixels_.size()) + " corners";
  return update;
}

BootstrapUpdate Bootstrapper::fail(std::string message, const cv::Mat& image, const cv::Mat& grey, int64_t index,
                                   int64_t timestamp_ns) {
  failures_.push_back(message);
  const size_t tracks = current_pixels_.size();
  const int frames = frames_;
  BootstrapUpdate restarted = start(image, grey, index, timestamp_ns);
  BootstrapUpdate update;
  update.status = BootstrapStatus::Failed;
  update.message = message + "; retrying from frame " + std::to_string(index);
  if (restarted.status == BootstrapStatus::Failed) update.message += " (" + restarted.message + ")";
  update.tracks = tracks;
  update.frames_since_initial = frames;
  return update;
}

BootstrapUpdate Bootstrapper::feed(const cv::Mat& image, const cv::Mat& grey, const LkPyramid& pyramid,
                                   const LkPyramid& previous, int64_t index, int64_t timestamp_ns) {
  if (!started_ || previous.empty()) return start(image, grey, index, timestamp_ns);

  tracker_.track(previous, pyramid, current_pixels_, next_pixels_, ok_);
  const size_t kept = keepTracked(ok_, next_pixels_, initial_pixels_, current_pixels_);
  ++frames_;
  const bool timed_out = frames_ >= options_.max_bootstrap_frames;

  BootstrapUpdate update;
  update.frames_since_initial = frames_;
  update.tracks = kept;
  if (int(kept) < options_.min_tracks)
    return fail("too few tracks: " + std::to_string(kept) + " left after " + std::to_string(frames_) +
                    " frames from frame " + std::to_string(initial_index_) + " (need " +
                    std::to_string(options_.min_tracks) + ")",
                image, grey, index, timestamp_ns);

  std::vector<cv::Point2f> first, second;
  undistortToIdeal(intrinsics_, initial_pixels_, first);
  undistortToIdeal(intrinsics_, current_pixels_, second);
  std::vector<double> displacement(kept);
  for (size_t i = 0; i < kept; ++i) displacement[i] = cv::norm(second[i] - first[i]);
  update.median_displacement_px = medianInPlace(displacement);
  const auto too_little_parallax = [&](const std::string& what) {
    return "too little parallax: " + what + " after " + std::to_string(frames_) + " frames from frame " +
           std::to_string(initial_index_);
  };

  // A still camera watching something move (a hand sliding a sheet) shows corners that do not
  // move at all beside corners that move a lot: that is no parallax, whatever E would say.
  const size_t still = size_t(std::count_if(displacement.begin(), displacement.end(),
                                            [&](double d) { return d < options_.still_corner_px; }));
  const double still_fraction = double(still) / double(kept);
  if (update.median_displacement_px >= options_.min_parallax_px && still_fraction >= options_.max_still_fraction) {
    update.message = "waiting: the camera is not moving (" + fixed(100 * still_fraction, 0) +
                     "% of the corners stayed within " + fixed(options_.still_corner_px, 1) + " px; the rest move with an object)";
    if (timed_out)
      return fail(too_little_parallax(fixed(100 * still_fraction, 0) + "% of the corners did not move: a still camera"),
                  image, grey, index, timestamp_ns);
    return update;
  }
  if (update.median_displacement_px < options_.min_parallax_px) {
    update.message = "waiting for parallax: corners moved " + fixed(update.median_displacement_px, 1) + " px (need " +
                     fixed(options_.min_parallax_px, 1) + ")";
    if (timed_out)
      return fail(too_little_parallax("median corner motion " + fixed(update.median_displacement_px, 1) + " px < " +
                                      fixed(options_.min_parallax_px, 1) + " px"),
                  image, grey, index, timestamp_ns);
    return update;
  }

  // A camera that only turned (or, with zoom_lens, zoomed) moves every corner by one rotation's
  // (and zoom's) homography, however far they moved: there is nothing to triangulate, and an
  // essential matrix fitted to that would be a false bootstrap (a pan makes one of 19 keyframes
  // with centres 0.01 apart; a zoom 1.0 -> 1.3 one of 7). Real parallax leaves the corners several
  // pixels off the best rotation (and zoom) by the time the triangulation angle is enough.
  const double off_rotation = medianOffRotationPx(intrinsics_, first, second, options_.zoom_lens);
  if (off_rotation < options_.rotation_max_residual_px) {
    const std::string turned = options_.zoom_lens ? "turned or zoomed" : "turned";
    const std::string fit = options_.zoom_lens ? "a rotation and zoom" : "a rotation";
    update.message = "waiting: the camera only " + turned + " (the corners moved " +
                     fixed(update.median_displacement_px, 1) + " px but stay within " + fixed(off_rotation, 2) +
                     " px of " + fit + ")";
    if (timed_out)
      return fail(too_little_parallax("the camera only " + turned + " (corners " + fixed(off_rotation, 2) + " px off " +
                                      fit + ")"),
                  image, grey, index, timestamp_ns);
    return update;
  }

  // Essential matrix, pose, triangulation.
  std::vector<uchar> inliers;
  const auto e = estimateEssential(first, second, k_, options_.essential_solver, options_.essential_threshold_px,
                                   inliers, unsigned(attempts_ * 7919 + frames_));
  std::string reason;
  bool parallax_problem = false;
  if (!e) {
    reason = "no essential matrix found";
  } else {
    const RelativePose motion = recoverPoseFromEssential(*e, first, second, k_, inliers);
    WorldToCamera second_pose = WorldToCamera::fromRt(motion.rotation, motion.translation);
    const WorldToCamera first_pose;
    const Eigen::Vector3d c1 = first_pose.cameraCentre(), c2 = second_pose.cameraCentre();
    std::vector<size_t> good;
    std::vector<Eigen::Vector3d> points;
    std::vector<double> angles, parallax;
    const double per_point_min_angle = options_.min_triangulation_angle_deg / 4 * kDegree;
    for (size_t i = 0; i < kept; ++i) {
      if (!inliers[i]) continue;
      const Eigen::Vector2d a = toNormalised(k_, first[i]), b = toNormalised(k_, second[i]);
      const Eigen::Vector3d x = triangulateLinear({first_pose, second_pose}, {a, b});
      if (!x.allFinite() || x.z() <= 0 || second_pose.apply(x).z() <= 0) continue;
      const double angle = triangulationAngle(x, c1, c2);
      const double e1 = (projectIdeal(k_, first_pose, x) - Eigen::Vector2d(first[i].x, first[i].y)).norm();
      const double e2 = (projectIdeal(k_, second_pose, x) - Eigen::Vector2d(second[i].x, second[i].y)).norm();
      if (e1 > options_.max_reprojection_px || e2 > options_.max_reprojection_px) continue;
      angles.push_back(angle);
      // Displacement the rotation alone does not explain: the image of the ray rotated into view 2.
      const Eigen::Vector3d rotated = motion.rotation * Eigen::Vector3d(a.x(), a.y(), 1);
      const Eigen::Vector2d rp(k_(0, 0) * rotated.x() / rotated.z() + k_(0, 2), k_(1, 1) * rotated.y() / rotated.z() + k_(1, 2));
      parallax.push_back((rp - Eigen::Vector2d(second[i].x, second[i].y)).norm());
      if (angle < per_point_min_angle) continue;
      good.push_back(i);
      points.push_back(x);
    }
    const double median_angle = medianInPlace(angles) / kDegree;
    const double median_parallax = medianInPlace(parallax);
    if (median_angle < options_.min_triangulation_angle_deg) {
      parallax_problem = true;
      reason = "median triangulation angle " + fixed(median_angle, 2) + " deg < " +
               fixed(options_.min_triangulation_angle_deg, 2) + " deg (rotation-free motion " +
               fixed(median_parallax, 1) + " px)";
    } else if (int(points.size()) < options_.min_points) {
      reason = "only " + std::to_string(points.size()) + " points triangulated (need " +
               std::to_string(options_.min_points) + ")";
    } else {
      // Fix the scale: median depth in the initial frame = 1.
      std::vector<double> depths;
      for (const auto& p : points) depths.push_back(p.z());
      const double scale = 1.0 / medianInPlace(depths);
      result_ = BootstrapResult{};
      result_.initial_image = initial_image_;
      image.copyTo(result_.final_image);
      result_.initial_index = initial_index_;
      result_.final_index = index;
      result_.initial_timestamp_ns = initial_timestamp_;
      result_.final_timestamp_ns = timestamp_ns;
      second_pose.translation *= scale;
      result_.final_pose = second_pose;
      result_.metric_baseline = second_pose.translation.norm();
      for (size_t j = 0; j < good.size(); ++j) {
        const size_t i = good[j];
        result_.points.push_back(points[j] * scale);
        result_.initial_pixels.push_back(initial_pixels_[i]);
        result_.final_pixels.push_back(current_pixels_[i]);
        result_.initial_ideal.push_back(first[i]);
        result_.final_ideal.push_back(second[i]);
      }
      result_.median_angle_deg = median_angle;
      result_.median_parallax_px = median_parallax;
      result_.essential_inliers = size_t(std::count(inliers.begin(), inliers.end(), 1));
      started_ = false;
      update.status = BootstrapStatus::Succeeded;
      update.message = "bootstrapped frames " + std::to_string(initial_index_) + "-" + std::to_string(index) + ": " +
                       std::to_string(result_.points.size()) + " points, median angle " + fixed(median_angle, 2) +
                       " deg";
      return update;
    }
  }
  update.message = "waiting: " + reason;
  if (timed_out)
    return fail(parallax_problem ? too_little_parallax(reason) : "bootstrap failed: " + reason + " after " +
                                                                     std::to_string(frames_) + " frames from frame " +
                                                                     std::to_string(initial_index_),
                image, grey, index, timestamp_ns);
  return update;
}

}  // namespace diminish
