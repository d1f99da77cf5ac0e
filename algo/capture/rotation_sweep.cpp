#include "algo/capture/rotation_sweep.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>

#include <opencv2/calib3d.hpp>

#include "algo/capture/still_camera.h"
#include "algo/core/numbers.h"
#include "algo/core/zoom_fit.h"

namespace diminish {

namespace {

constexpr double kDegree = M_PI / 180.0;
constexpr int kSweepCorners = 300;
constexpr size_t kMinTracks = 20;
constexpr int kRansacIterations = 64;
constexpr double kRansacPx = 2.0;          // inlier distance of the RANSAC fit
constexpr double kMinInlierFraction = 0.5;
constexpr double kGridStepDeg = 2.5;       // the sphere's tessellation
constexpr double kMaxElevationDeg = 80;    // the grid stops short of the poles
constexpr double kSeenMargin = 0.15;       // a keyframe "sees" this far past its image
constexpr double kKeyframeZoom = 1.1;      // a keyframe every 10% of zoom
constexpr double kMinZoomPx = 1.0;         // a zoom that moves no image corner this far is none

double rotationAngleDeg(const Eigen::Matrix3d& r) {
  return std::acos(std::clamp((r.trace() - 1) / 2, -1.0, 1.0)) / kDegree;
}

Eigen::Vector3d rayOf(const CameraIntrinsics& k, const cv::Point2f& ideal) {
  return Eigen::Vector3d((ideal.x - k.cx) / k.fx, (ideal.y - k.cy) / k.fy, 1).normalized();
}

}  // namespace

Eigen::Matrix3d fitRotation(const std::vector<Eigen::Vector3d>& from, const std::vector<Eigen::Vector3d>& to) {
  Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
  for (size_t i = 0; i < from.size(); ++i) h += to[i] * from[i].transpose();
  return orthonormalize(h);  // Kabsch
}

Eigen::Matrix3d fitRotationRansac(const std::vector<Eigen::Vector3d>& from, const std::vector<Eigen::Vector3d>& to,
                                  double threshold_rad, std::vector<char>& inliers, unsigned seed) {
  const size_t n = from.size();
  inliers.assign(n, 0);
  if (n < 2) return Eigen::Matrix3d::Identity();
  std::mt19937 rng(seed);
  std::uniform_int_distribution<size_t> pick(0, n - 1);
  const double cos_threshold = std::cos(threshold_rad);
  size_t best_count = 0;
  Eigen::Matrix3d best = Eigen::Matrix3d::Identity();
  std::vector<Eigen::Vector3d> a(2), b(2);
  for (int it = 0; it < kRansacIterations; ++it) {
    const size_t i = pick(rng), j = pick(rng);
    if (i == j || from[i].cross(from[j]).norm() < 1e-3) continue;
    a = {from[i], from[j]};
    b = {to[i], to[j]};
    const Eigen::Matrix3d r = fitRotation(a, b);
    size_t count = 0;
    for (size_t k = 0; k < n; ++k) count += (r * from[k]).dot(to[k]) >= cos_threshold;
    if (count > best_count) best_count = count, best = r;
  }
  std::vector<Eigen::Vector3d> fa, fb;
  for (size_t k = 0; k < n; ++k)
    if ((best * from[k]).dot(to[k]) >= cos_threshold) {
      inliers[k] = 1;
      fa.push_back(from[k]);
      fb.push_back(to[k]);
    }
  return fa.size() >= 2 ? fitRotation(fa, fb) : best;
}

namespace {

// The zoom of a homography between two views of one centre: with pixels measured from the
// principal point and divided by the first view's focal lengths, H = diag(s, s, 1) R up to scale,
// so its first two rows are s times as long as its third. 0 when there is no homography.
double zoomOfHomography(const CameraIntrinsics& k, const std::vector<cv::Point2f>& first,
                        const std::vector<cv::Point2f>& second) {
  if (first.size() < 8) return 0;
  std::vector<cv::Point2f> a(first.size()), b(first.size());
  for (size_t i = 0; i < first.size(); ++i) {
    a[i] = {float((first[i].x - k.cx) / k.fx), float((first[i].y - k.cy) / k.fy)};
    b[i] = {float((second[i].x - k.cx) / k.fx), float((second[i].y - k.cy) / k.fy)};
  }
  const cv::Mat h = cv::findHomography(a, b, cv::RANSAC, kRansacPx / k.fx);
  if (h.empty()) return 0;
  const auto row = [&](int r) { return std::hypot(h.at<double>(r, 0), h.at<double>(r, 1), h.at<double>(r, 2)); };
  const double s = (row(0) + row(1)) / (2 * row(2));
  return std::isfinite(s) ? s : 0;
}

}  // namespace

RotationZoom fitPixelRotationZoom(const CameraIntrinsics& first_camera, const std::vector<cv::Point2f>& first,
                                  const std::vector<cv::Point2f>& second, unsigned seed, std::vector<double>& off_px,
                                  std::vector<char>& inliers, bool fit_zoom) {
  const size_t n = std::min(first.size(), second.size());
  const CameraIntrinsics& k = first_camera;
  std::vector<Eigen::Vector3d> from(n), to(n);
  for (size_t i = 0; i < n; ++i) from[i] = rayOf(k, first[i]);
  const auto raysAtScale = [&](double s) {
    const CameraIntrinsics zoomed = k.zoomed(s);
    for (size_t i = 0; i < n; ++i) to[i] = rayOf(zoomed, second[i]);
  };
  RotationZoom fit;
  const double from_homography = fit_zoom ? zoomOfHomography(k, first, second) : 0;
  if (from_homography > 0.5 && from_homography < 2) fit.focal_scale = from_homography;
  const double focal = 0.5 * (k.fx + k.fy);
  raysAtScale(fit.focal_scale);
  fit.rotation = fitRotationRansac(from, to, kRansacPx / (fit.focal_scale * focal), inliers, seed);

  // Refine in turn on the inliers: the zoom that best scales the turned rays' image-plane offsets
  // onto the second pixels' (least squares), then the rotation of the rays at that zoom.
  // (Without fit_zoom, RANSAC's fit is already the least-squares rotation of its inliers.)
  const double half_diagonal = 0.5 * std::hypot(k.width, k.height);
  std::vector<Eigen::Vector3d> in_from, in_to;
  for (int round = 0; fit_zoom && round < 4; ++round) {
    ZoomFit zoom;
    for (size_t i = 0; i < n; ++i)
      if (inliers[i]) zoom.add(fit.rotation * from[i], second[i].x, second[i].y, k.fx, k.fy, k.cx, k.cy);
    fit.focal_scale = zoom.scale(half_diagonal, kMinZoomPx);
    raysAtScale(fit.focal_scale);
    in_from.clear();
    in_to.clear();
    for (size_t i = 0; i < n; ++i)
      if (inliers[i]) in_from.push_back(from[i]), in_to.push_back(to[i]);
    if (in_from.size() >= 2) fit.rotation = fitRotation(in_from, in_to);
  }
  const double second_focal = fit.focal_scale * focal;
  off_px.resize(n);
  for (size_t i = 0; i < n; ++i)
    off_px[i] = std::acos(std::clamp((fit.rotation * from[i]).dot(to[i]), -1.0, 1.0)) * second_focal;
  return fit;
}

double medianOffRotationPx(const CameraIntrinsics& intrinsics, const std::vector<cv::Point2f>& first,
                           const std::vector<cv::Point2f>& second, bool fit_zoom) {
  const size_t n = std::min(first.size(), second.size());
  if (n < 2) return std::numeric_limits<double>::infinity();
  std::vector<double> off;
  std::vector<char> inliers;
  fitPixelRotationZoom(intrinsics, first, second, unsigned(n), off, inliers, fit_zoom);
  return medianInPlace(off);
}

RotationSweepTracker::RotationSweepTracker(const CameraIntrinsics& intrinsics, const CaptureOptions& options)
    : intrinsics_(intrinsics), options_(options), tracker_(options) {}

void RotationSweepTracker::breakSweep(std::string why) {
  broken_ = true;
  why_broken_ = std::move(why);
}

void RotationSweepTracker::addKeyframe(const cv::Mat& image, const cv::Mat& grey, int64_t timestamp_ns) {
  RotationKeyframe kf;
  kf.image = image.clone();
  kf.rotation = rotation_;
  kf.focal_scale = focal_scale_;
  kf.timestamp_ns = timestamp_ns;
  const Eigen::Vector3d axis = rotation_.row(2).transpose();
  for (const RotationKeyframe& other : keyframes_)
    sweep_deg_ = std::max(sweep_deg_, std::acos(std::clamp(axis.dot(other.rotation.row(2).transpose()), -1.0, 1.0)) / kDegree);
  keyframes_.push_back(std::move(kf));
  keyframe_rotation_ = rotation_;
  keyframe_focal_scale_ = focal_scale_;
  keyframe_pixels_.clear();
  detectHarrisCorners(grey, cv::Mat(), kSweepCorners, options_, keyframe_pixels_);
  current_ = keyframe_pixels_;
  keyframe_corners_ = keyframe_pixels_.size();
  if (keyframe_pixels_.size() < kMinTracks)
    breakSweep("only " + std::to_string(keyframe_pixels_.size()) + " corners in the view of keyframe " +
               std::to_string(keyframes_.size() - 1));
}

void RotationSweepTracker::feed(const cv::Mat& image, const cv::Mat& grey, const LkPyramid& pyramid,
                                const LkPyramid& previous, int64_t timestamp_ns) {
  ++frames_;
  if (broken_) return;
  if (keyframes_.empty() || previous.empty()) {
    if (keyframes_.empty()) addKeyframe(image, grey, timestamp_ns);
    return;
  }
  tracker_.track(previous, pyramid, current_, next_, ok_);
  const size_t kept = keepTracked(ok_, next_, keyframe_pixels_, current_);
  if (kept < kMinTracks) return breakSweep("the corners were lost (" + std::to_string(kept) + " tracked): too fast a turn");

  undistortToIdeal(intrinsics_, keyframe_pixels_, ideal_a_);
  undistortToIdeal(intrinsics_, current_, ideal_b_);
  const RotationZoom relative = fitPixelRotationZoom(intrinsics_.zoomed(keyframe_focal_scale_), ideal_a_, ideal_b_,
                                                     unsigned(frames_), off_px_, inliers_, options_.zoom_lens);
  size_t agreeing = 0;
  for (size_t i = 0; i < kept; ++i)
    if (inliers_[i]) off_px_[agreeing++] = off_px_[i];
  off_px_.resize(agreeing);
  const double fraction = double(agreeing) / double(kept);
  if (fraction < kMinInlierFraction)
    return breakSweep("only " + fixed(100 * fraction, 0) + "% of the corners moved as one rotation");
  residual_px_ = medianInPlace(off_px_);
  if (residual_px_ > options_.rotation_max_residual_px)
    return breakSweep("the view did not move as a pure rotation (the corners are " + fixed(residual_px_, 2) +
                      " px off the best rotation, more than " + fixed(options_.rotation_max_residual_px, 2) +
                      "): the camera moved as well as turned");
  rotation_ = relative.rotation * keyframe_rotation_;
  focal_scale_ = relative.focal_scale * keyframe_focal_scale_;
  if (rotationAngleDeg(relative.rotation) >= options_.rotation_keyframe_deg ||
      std::abs(std::log(relative.focal_scale)) >= std::log(kKeyframeZoom) || kept * 2 < keyframe_corners_)
    addKeyframe(image, grey, timestamp_ns);
}

std::pair<double, double> RotationSweepTracker::focalScaleRange() const {
  if (keyframes_.empty()) return {1, 1};
  const auto [lowest, highest] = std::minmax_element(
      keyframes_.begin(), keyframes_.end(),
      [](const RotationKeyframe& a, const RotationKeyframe& b) { return a.focal_scale < b.focal_scale; });
  return {lowest->focal_scale, highest->focal_scale};
}

std::string RotationSweepTracker::notSweepReason() const {
  if (isSweep()) return "";
  if (broken_) return "not a rotation sweep: " + why_broken_;
  return "turned " + fixed(sweep_deg_, 1) + " deg (a rotation-only model needs " + fixed(options_.min_rotation_sweep_deg, 1) +
         (options_.zoom_lens ? ", or a zoom over " + fixed(kMinZoomRange, 2) + "x)" : std::string(")"));
}

TexturedModel buildRotationModel(const std::vector<RotationKeyframe>& keyframes, const CameraIntrinsics& intrinsics) {
  if (keyframes.size() < 2) throw std::invalid_argument("buildRotationModel: fewer than 2 keyframes");
  TexturedModel model;
  for (size_t k = 0; k < keyframes.size(); ++k) {
    Keyframe kf;
    kf.id = int64_t(k);
    kf.intrinsics = intrinsics.zoomed(keyframes[k].focal_scale);
    kf.pose = WorldToCamera::fromRt(keyframes[k].rotation, Eigen::Vector3d::Zero());
    kf.timestamp_ns = keyframes[k].timestamp_ns;
    kf.image = keyframes[k].image;
    model.keyframes.push_back(std::move(kf));
  }
  const double w = intrinsics.width, h = intrinsics.height;
  const auto seen = [&](const Eigen::Vector3d& d) {
    for (const Keyframe& kf : model.keyframes) {
      const Eigen::Vector3d c = kf.pose.rotation * d;
      if (c.z() < 0.1) continue;
      const Eigen::Vector2d p = kf.intrinsics.withoutDistortion().project(c);
      if (p.x() >= -kSeenMargin * w && p.x() <= (1 + kSeenMargin) * w && p.y() >= -kSeenMargin * h &&
          p.y() <= (1 + kSeenMargin) * h)
        return true;
    }
    return false;
  };
  // Azimuth about the first camera's y axis (+ turns right), elevation about its x axis (+ looks down).
  const int columns = int(std::lround(360 / kGridStepDeg));
  const int rows = int(std::lround(2 * kMaxElevationDeg / kGridStepDeg)) + 1;
  std::vector<int32_t> index(size_t(rows * columns), -1);
  std::vector<Eigen::Vector3f> grid(size_t(rows * columns));
  std::vector<char> keep(size_t(rows * columns), 0);
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < columns; ++c) {
      const double el = (-kMaxElevationDeg + kGridStepDeg * r) * kDegree, az = (-180 + kGridStepDeg * c) * kDegree;
      const Eigen::Vector3d d(std::cos(el) * std::sin(az), std::sin(el), std::cos(el) * std::cos(az));
      grid[size_t(r * columns + c)] = d.cast<float>();
      keep[size_t(r * columns + c)] = seen(d);
    }
  const auto vertex = [&](int r, int c) -> uint32_t {
    const size_t i = size_t(r * columns + (c % columns));
    if (index[i] < 0) {
      index[i] = int32_t(model.vertices.size());
      model.vertices.push_back(grid[i]);
    }
    return uint32_t(index[i]);
  };
  for (int r = 0; r + 1 < rows; ++r)
    for (int c = 0; c < columns; ++c) {  // the last column wraps to the first: a full turn closes
      const int c1 = (c + 1) % columns;
      if (!keep[size_t(r * columns + c)] || !keep[size_t((r + 1) * columns + c)] || !keep[size_t(r * columns + c1)] ||
          !keep[size_t((r + 1) * columns + c1)])
        continue;
      // Counter-clockwise as displayed from the centre (az right, el down, like the image's x and y).
      model.triangles.push_back({vertex(r, c), vertex(r + 1, c), vertex(r, c1)});
      model.triangles.push_back({vertex(r, c1), vertex(r + 1, c), vertex(r + 1, c1)});
    }
  finishModelWithoutParallax(model, intrinsics, "rotation");
  return model;
}

}  // namespace diminish
