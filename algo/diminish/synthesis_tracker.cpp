#include "algo/diminish/synthesis_tracker.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

#include <Eigen/Geometry>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "algo/core/pnp_ransac.h"
#include "algo/core/stage_clock.h"
#include "algo/core/zoom_fit.h"
#include "algo/diminish/mesh_depth.h"

namespace diminish {

namespace {

// What capture's LK tracker takes, from the tracking options.
CaptureOptions lkOptionsFrom(const TrackingOptions& o) {
  CaptureOptions c;
  c.lk_window_px = o.lk_window;
  c.lk_levels = o.lk_levels;
  c.max_photometric_error = o.max_photometric_error;
  c.max_forward_backward_px = o.max_forward_backward_px;
  return c;
}

bool samePose(const WorldToCamera& a, const WorldToCamera& b) {
  return (a.rotation - b.rotation).cwiseAbs().maxCoeff() < 1e-12 && (a.translation - b.translation).cwiseAbs().maxCoeff() < 1e-12;
}

}  // namespace

// ---------------------------------------------------------------------------------------------

void PoseSolver::solve(const std::vector<cv::Point3f>& object, const std::vector<cv::Point2f>& image,
                       const cv::Matx33d& k, const WorldToCamera* guess, const Gate& gate, TrackingResult& result) {
  result.ok = false;
  result.inliers = 0;
  result.inlier_ratio = 0;
  result.rms_px = 0;
  const size_t n = std::min(object.size(), image.size());
  inlier_mask_.assign(n, 0);
  if (n < 6 || int(n) < gate.min_inliers) {
    result.failure = "too few 3D-2D correspondences";
    return;
  }
  bool found = false;
  if (ransac_kind_ == Ransac::Ours) {
    PnpRansacOptions ransac;
    ransac.max_iterations = gate.iterations;
    ransac.reprojection_px = gate.reprojection_px;
    WorldToCamera found_pose;
    found = ransac_.solve(object, image, k, ransac, guess, found_pose, ransac_inliers_);
    if (found) setPose(found_pose);
  } else {
    if (guess) {
      setPose(*guess);
    } else {
      rotation_vector_.setZero();
      translation_.setZero();
    }
    cv::Mat rvec(3, 1, CV_64F), tvec(3, 1, CV_64F);
    for (int i = 0; i < 3; ++i) {
      rvec.at<double>(i) = rotation_vector_(i);
      tvec.at<double>(i) = translation_(i);
    }
    found = cv::solvePnPRansac(object, image, k, cv::noArray(), rvec, tvec, guess != nullptr, gate.iterations,
                               float(gate.reprojection_px), 0.99, ransac_inliers_, cv::SOLVEPNP_EPNP);
    for (int i = 0; i < 3; ++i) {
      rotation_vector_(i) = rvec.at<double>(i);
      translation_(i) = tvec.at<double>(i);
    }
  }
  if (!found || ransac_inliers_.size() < 6) {
    result.failure = "EPnP + RANSAC found no consistent pose";
    return;
  }
  in_object_.clear();
  in_image_.clear();
  for (int i : ransac_inliers_) {
    in_object_.push_back(object[i]);
    in_image_.push_back(image[i]);
  }
  refineFrom(object, image, k, gate, result);
}

WorldToCamera PoseSolver::fitRotationAboutCentre(const cv::Matx33d& k) const {
  const Eigen::Vector3d& centre = *fixed_centre_;
  Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
  for (size_t i = 0; i < in_object_.size(); ++i) {
    const Eigen::Vector3d from = (Eigen::Vector3d(in_object_[i].x, in_object_[i].y, in_object_[i].z) - centre).normalized();
    const Eigen::Vector3d to =
        Eigen::Vector3d((in_image_[i].x - k(0, 2)) / k(0, 0), (in_image_[i].y - k(1, 2)) / k(1, 1), 1).normalized();
    h += to * from.transpose();
  }
  const Eigen::Matrix3d rotation = orthonormalize(h);  // Kabsch
  return WorldToCamera::fromRt(rotation, -rotation * centre);
}

double PoseSolver::fitZoom(const cv::Matx33d& k, const WorldToCamera& pose) const {
  ZoomFit fit;
  for (size_t i = 0; i < in_object_.size(); ++i)
    fit.add(pose.apply(Eigen::Vector3d(in_object_[i].x, in_object_[i].y, in_object_[i].z)), in_image_[i].x, in_image_[i].y,
            k(0, 0), k(1, 1), k(0, 2), k(1, 2));
  return fit.scale(std::hypot(k(0, 2), k(1, 2)), kMinZoomPx);  // the principal point is near the middle
}

void PoseSolver::setPose(const WorldToCamera& pose) {
  const Eigen::AngleAxisd turn(pose.rotation);
  for (int i = 0; i < 3; ++i) {
    rotation_vector_(i) = turn.angle() * turn.axis()(i);
    translation_(i) = pose.translation(i);
  }
}

double PoseSolver::judge(const std::vector<cv::Point3f>& object, const std::vector<cv::Point2f>& image,
                         const cv::Matx33d& k, const WorldToCamera& pose, double max_error_px) {
  const double fx = k(0, 0), fy = k(1, 1), cx = k(0, 2), cy = k(1, 2);
  const double max_error2 = max_error_px * max_error_px;
  const size_t n = std::min(object.size(), image.size());
  double sum2 = 0;
  in_object_.clear();
  in_image_.clear();
  for (size_t i = 0; i < n; ++i) {
    inlier_mask_[i] = 0;
    const Eigen::Vector3d c = pose.apply(Eigen::Vector3d(object[i].x, object[i].y, object[i].z));
    if (!(c.z() > 0)) continue;
    const double du = fx * c.x() / c.z() + cx - image[i].x, dv = fy * c.y() / c.z() + cy - image[i].y;
    const double e2 = du * du + dv * dv;
    if (!(e2 <= max_error2)) continue;
    inlier_mask_[i] = 1;
    sum2 += e2;
    in_object_.push_back(object[i]);
    in_image_.push_back(image[i]);
  }
  return sum2;
}

void PoseSolver::refineFrom(const std::vector<cv::Point3f>& object, const std::vector<cv::Point2f>& image,
                            const cv::Matx33d& k, const Gate& gate, TrackingResult& result) {
  const size_t n = std::min(object.size(), image.size());
  WorldToCamera pose;
  double sum2 = 0;
  double zoom = 1;
  cv::Matx33d zoomed = k;  // k at the zoom fitted (k itself without setFitZoom)
  // Refine on the points in in_object_ / in_image_, judge every point against the refined pose,
  // and once more on the points that agree with it (the refined pose usually wins back a few).
  for (int round = 0; round < 2 && in_object_.size() >= 6; ++round) {
    // From the current estimate (RANSAC's, or the last round's).
    const double angle = rotation_vector_.norm();
    pose.rotation = angle > 0 ? Eigen::AngleAxisd(angle, rotation_vector_ / angle).toRotationMatrix() : Eigen::Matrix3d::Identity();
    pose.translation = translation_;
    if (fixed_centre_) {
      pose = fitRotationAboutCentre(zoomed);
      for (int turn = 0; fit_zoom_ && turn < 3; ++turn) {  // converges in two or three: the two barely interact
        zoom = fitZoom(k, pose);
        zoomed = k;
        zoomed(0, 0) *= zoom;
        zoomed(1, 1) *= zoom;
        pose = fitRotationAboutCentre(zoomed);
      }
    } else {
      refinePoseLm(in_object_, in_image_, k, pose);
    }
    setPose(pose);
    if (!pose.isFinite()) {
      result.failure = "pose refinement diverged";
      return;
    }
    sum2 = judge(object, image, zoomed, pose, gate.reprojection_px);
  }
  result.focal_scale = zoom;
  const int count = int(in_object_.size());
  result.pose = pose;
  result.inliers = count;
  result.inlier_ratio = n ? double(count) / double(n) : 0;
  result.rms_px = count > 0 ? std::sqrt(sum2 / count) : 0;
  if (count < gate.min_inliers) {
    result.failure = "too few inliers";
  } else if (result.inlier_ratio < gate.min_inlier_ratio) {
    result.failure = "inlier ratio too low";
  } else if (result.rms_px > gate.max_rms_px) {
    result.failure = "reprojection error too high";
  } else {
    result.ok = true;
    result.failure = "";
  }
}

// ---------------------------------------------------------------------------------------------

void HarrisCorners::detect(const cv::Mat& grey, const cv::Mat& mask, int max_corners, double quality,
                           double min_distance, std::vector<cv::Point2f>& corners) {
  corners.clear();
  if (max_corners <= 0 || grey.rows < 3 || grey.cols < 3) return;
  // Structure tensor summed over 3x3, then det - k trace^2 (cornerHarris with blockSize 3,
  // ksize 3; the same scale so that responses compare with OpenCV's).
  const double scale = 1.0 / (4.0 * 3.0 * 255.0);
  sobel_.compute(grey, float(scale), dxx_, dxy_, dyy_);
  // The 3x3 sums on kept buffers (cv::boxFilter builds a filter engine each call); not in place.
  box_.apply(dxx_, sxx_, 1, false);
  box_.apply(dxy_, sxy_, 1, false);
  box_.apply(dyy_, syy_, 1, false);
  response_.create(grey.size(), CV_32F);
  const float k = 0.04f;
  for (int y = 0; y < grey.rows; ++y) {
    const float *a = sxx_.ptr<float>(y), *b = sxy_.ptr<float>(y), *c = syy_.ptr<float>(y);
    float* r = response_.ptr<float>(y);
    for (int x = 0; x < grey.cols; ++x) r[x] = a[x] * c[x] - b[x] * b[x] - k * (a[x] + c[x]) * (a[x] + c[x]);
  }
  double max_response = 0;
  if (mask.empty()) {
    cv::minMaxLoc(response_, nullptr, &max_response);
  } else {
    cv::minMaxLoc(response_, nullptr, &max_response, nullptr, nullptr, mask);
  }
  if (!(max_response > 0)) return;
  const float threshold = float(max_response * quality);
  // Local maxima of the 3x3 neighbourhood above the threshold, inside the mask, strongest first:
  // no smaller than any of the 8 neighbours, which is what r == dilate(r) tested (every pixel
  // looked at has all 8 inside the image), without a dilated copy of the whole image.
  candidates_.clear();
  for (int y = 1; y + 1 < grey.rows; ++y) {
    const float *above = response_.ptr<float>(y - 1), *r = response_.ptr<float>(y), *below = response_.ptr<float>(y + 1);
    const uchar* m = mask.empty() ? nullptr : mask.ptr<uchar>(y);
    for (int x = 1; x + 1 < grey.cols; ++x) {
      const float v = r[x];
      if (!(v > threshold) || (m && !m[x])) continue;
      if (v < r[x - 1] || v < r[x + 1] || v < above[x - 1] || v < above[x] || v < above[x + 1] || v < below[x - 1] ||
          v < below[x] || v < below[x + 1])
        continue;
      candidates_.emplace_back(v, y * grey.cols + x);
    }
  }
  std::sort(candidates_.begin(), candidates_.end(),
            [](const auto& a, const auto& b) { return a.first > b.first || (a.first == b.first && a.second < b.second); });
  // Minimum distance (as OpenCV: a corner closer than min_distance to a stronger one is dropped):
  // each accepted corner blocks the pixels at squared distance below min_distance^2.
  if (blocked_for_ != min_distance) {
    blocked_.clear();
    const int reach = int(std::ceil(min_distance));
    for (int dy = -reach; dy <= reach; ++dy)
      for (int dx = -reach; dx <= reach; ++dx)
        if (double(dx * dx + dy * dy) < min_distance * min_distance) blocked_.emplace_back(dx, dy);
    blocked_for_ = min_distance;
  }
  occupied_.create(grey.size(), CV_8U);
  for (int y = 0; y < occupied_.rows; ++y) std::fill_n(occupied_.ptr<uchar>(y), occupied_.cols, uchar(0));  // setTo allocates
  for (const auto& [response, index] : candidates_) {
    const int x = index % grey.cols, y = index / grey.cols;
    if (occupied_.at<uchar>(y, x)) continue;
    corners.emplace_back(float(x), float(y));
    if (int(corners.size()) >= max_corners) break;
    for (const cv::Point& d : blocked_) {
      const int bx = x + d.x, by = y + d.y;
      if (bx >= 0 && by >= 0 && bx < grey.cols && by < grey.rows) occupied_.at<uchar>(by, bx) = 1;
    }
  }
}

// ---------------------------------------------------------------------------------------------

SynthesisTracker::SynthesisTracker(const TrackingOptions& options)
    : options_(options),
      lk_options_(lkOptionsFrom(options)),
      lk_(lk_options_),
      coverage_radius_(std::max(0, options.coverage_margin_px)),
      roi_radius_(std::max(0, options.roi_margin_px)) {}

void SynthesisTracker::buildCornerMask(const cv::Mat& ibr_colour, const cv::Mat& ibr_depth, const cv::Mat& exclude) {
  // Covered by the render (alpha 255) and with a surface depth.
  cv::extractChannel(ibr_colour, alpha_, 3);
  cv::compare(alpha_, 255, alpha_, cv::CMP_EQ);
  cv::compare(ibr_depth, 0, valid_depth_, cv::CMP_GT);
  cv::bitwise_and(alpha_, valid_depth_, mask_);
  morphology_.erode(mask_, corner_mask_, coverage_radius_);  // radius 0 copies
  if (!exclude.empty()) {
    if (roi_radius_ == 0) {
      cv::compare(exclude, 0, exclude_dilated_, cv::CMP_NE);
    } else {
      morphology_.dilate(exclude, exclude_dilated_, roi_radius_);
    }
    // corner_mask_.setTo(0, exclude_dilated_) without its per-call buffer.
    for (int y = 0; y < corner_mask_.rows; ++y) {
      uchar* m = corner_mask_.ptr<uchar>(y);
      const uchar* e = exclude_dilated_.ptr<uchar>(y);
      for (int x = 0; x < corner_mask_.cols; ++x) m[x] = e[x] ? 0 : m[x];
    }
  }
}

TrackingResult SynthesisTracker::track(const cv::Mat& ibr_colour, const cv::Mat& ibr_depth,
                                       const CameraIntrinsics& ibr_view, const WorldToCamera& previous_pose,
                                       const cv::Mat& exclude, const cv::Mat& live_grey,
                                       const CameraIntrinsics& live_view) {
  prepareReference(ibr_colour, ibr_depth, ibr_view, previous_pose, exclude);
  return trackPrepared(live_grey, live_view);
}

void SynthesisTracker::prepareReference(const cv::Mat& ibr_colour, const cv::Mat& ibr_depth,
                                        const CameraIntrinsics& ibr_view, const WorldToCamera& previous_pose,
                                        const cv::Mat& exclude) {
  const auto begin = std::chrono::steady_clock::now();
  auto clock = begin;
  reference_ = {};
  reference_.pose = previous_pose;
  reference_times_ = {};
  corners_.clear();
  lifted_.clear();
  tracked_.clear();
  reference_.failure = [&]() -> const char* {
    // ---- Input checks: each names what is wrong ----
    if (ibr_colour.empty() || ibr_colour.type() != CV_8UC4) return "IBR colour is not a CV_8UC4 (BGRA) image";
    if (ibr_depth.type() != CV_32F || ibr_depth.size() != ibr_colour.size())
      return "IBR depth is not CV_32F of the IBR colour's size";
    if (ibr_view.width != ibr_colour.cols || ibr_view.height != ibr_colour.rows)
      return "IBR view intrinsics do not match the IBR image size";
    if (ibr_view.hasDistortion()) return "IBR and live views must be pinhole (undistort the live frame first)";
    if (!exclude.empty() && (exclude.type() != CV_8UC1 || exclude.size() != ibr_colour.size()))
      return "exclude mask is not CV_8U of the IBR image's size";
    return nullptr;
  }();
  reference_.ready = true;  // failed or not: the next frame reports it
  if (reference_.failure) return;
  reference_.size = ibr_colour.size();

  // ---- Feature extraction in the IBR image, back-projection through its depth map ----
  cv::cvtColor(ibr_colour, ibr_grey_, cv::COLOR_BGRA2GRAY);
  buildCornerMask(ibr_colour, ibr_depth, exclude);
  reference_times_.prepare_ms = msSince(clock);
  harris_.detect(ibr_grey_, corner_mask_, options_.max_corners, options_.corner_quality, options_.corner_min_distance,
                 tracked_);
  if (!tracked_.empty())
    subpixel_.refine(ibr_grey_, tracked_, 4, 20, 0.01);
  const CameraToWorld camera_to_world = previous_pose.inverse();
  for (const cv::Point2f& p : tracked_) {
    // Sub-pixel refinement can move a corner by a few pixels: into the ROI's margin or off the
    // coverage, where it must not be used.
    const int x = int(std::lround(p.x)), y = int(std::lround(p.y));
    if (x < 0 || y < 0 || x >= corner_mask_.cols || y >= corner_mask_.rows || !corner_mask_.at<uchar>(y, x)) continue;
    const float z = surfaceDepthAt(ibr_depth, p, options_.max_depth_step);
    if (!(z > 0)) continue;
    const Eigen::Vector3d c((p.x - ibr_view.cx) / ibr_view.fx * z, (p.y - ibr_view.cy) / ibr_view.fy * z, z);
    const Eigen::Vector3d w = camera_to_world.apply(c);
    corners_.push_back(p);
    lifted_.emplace_back(float(w.x()), float(w.y()), float(w.z()));
  }
  tracked_.clear();
  reference_.corners = int(corners_.size());
  if (reference_.corners < options_.min_inliers) {
    reference_.failure = "too few corners with depth in the IBR image";
  } else {
    ibr_pyramid_.build(ibr_grey_, lk_options_);  // LK's side of the reference
  }
  reference_times_.corners_ms = msSince(clock);
  reference_times_.reference_ms = std::chrono::duration<double, std::milli>(clock - begin).count();
}

void SynthesisTracker::prepareFromPoints(const cv::Mat& grey, cv::Size size, const WorldToCamera& pose,
                                         const std::vector<cv::Point2f>& pixels, const std::vector<cv::Point3f>& points) {
  auto begin = std::chrono::steady_clock::now();
  reference_ = {};
  reference_.pose = pose;
  reference_.size = size;
  reference_.ready = true;  // failed or not: the next frame reports it
  reference_times_ = {};
  corners_.clear();
  lifted_.clear();
  tracked_.clear();
  const int factor = size.width > 0 ? grey.cols / size.width : 0;
  if (grey.type() != CV_8UC1 || factor < 1 || grey.cols != factor * size.width || grey.rows != factor * size.height) {
    reference_.failure = "the points' frame is not a CV_8UC1 image at the tracking size times an integer";
    return;
  }
  if (pixels.size() != points.size()) {
    reference_.failure = "as many pixels as points are needed";
    return;
  }
  if (factor > 1) {
    cv::resize(grey, ibr_grey_, size, 0, 0, cv::INTER_AREA);
  } else {
    grey.copyTo(ibr_grey_);
  }
  for (size_t i = 0; i < pixels.size(); ++i) {
    const cv::Point2f& p = pixels[i];
    if (p.x < 0 || p.y < 0 || p.x > float(size.width - 1) || p.y > float(size.height - 1)) continue;
    corners_.push_back(p);
    lifted_.push_back(points[i]);
  }
  reference_.corners = int(corners_.size());
  if (reference_.corners < options_.min_inliers) {
    reference_.failure = "too few points to track";
  } else {
    ibr_pyramid_.build(ibr_grey_, lk_options_);
  }
  reference_times_.reference_ms = msSince(begin);
}

bool SynthesisTracker::rearm(const WorldToCamera& pose) {
  if (reference_.failure || reference_.corners == 0 || corners_.empty()) return false;
  reference_.pose = pose;
  reference_.ready = true;
  return true;
}

TrackingResult SynthesisTracker::trackPrepared(const cv::Mat& live_grey, const CameraIntrinsics& live_view) {
  TrackingResult result;
  times_ = reference_times_;
  const auto begin = std::chrono::steady_clock::now();
  auto clock = begin;
  if (!reference_.ready) {
    result.failure = "no reference prepared";
    return result;
  }
  reference_.ready = false;  // one frame per reference: the prediction below consumes it
  const WorldToCamera& previous_pose = reference_.pose;
  result.pose = previous_pose;
  predicted_ = previous_pose;
  if (reference_.failure) {
    result.corners = reference_.corners;
    result.failure = reference_.failure;
    have_last_ = false;
    return result;
  }
  if (live_grey.empty() || live_grey.type() != CV_8UC1) {
    result.failure = "live frame is not a CV_8UC1 grey image";
    return result;
  }
  if (live_view.width != live_grey.cols || live_view.height != live_grey.rows) {
    result.failure = "live view intrinsics do not match the live frame size";
    return result;
  }
  if (live_view.hasDistortion()) {
    result.failure = "IBR and live views must be pinhole (undistort the live frame first)";
    return result;
  }
  const cv::Size ibr_size = reference_.size;
  const int factor = live_grey.cols / ibr_size.width;
  if (factor < 1 || live_grey.cols != factor * ibr_size.width || live_grey.rows != factor * ibr_size.height) {
    result.failure = "live frame is not the IBR image's size times an integer";
    return result;
  }

  // ---- Prediction: the previous pose, moved on by the last motion when frames follow on ----
  const bool continues = have_last_ && samePose(previous_pose, last_result_);
  if (options_.constant_velocity && continues && last_continued_)
    predicted_ = applyMotion(previous_pose, relativePose(last_previous_, previous_pose));
  const WorldToCamera& predicted = predicted_;
  have_last_ = false;  // set again on success

  // Track at the IBR's scale: a larger live frame is shrunk (its pinhole scales with it).
  const cv::Mat* live = &live_grey;
  if (factor > 1) {
    cv::resize(live_grey, live_small_, ibr_size, 0, 0, cv::INTER_AREA);
    live = &live_small_;
  }
  const CameraIntrinsics live_at_ibr = factor > 1 ? live_view.resized(ibr_size.width, ibr_size.height) : live_view;
  times_.prepare_ms += msSince(clock);
  result.corners = reference_.corners;

  // ---- Matching: LK from the IBR image into the live frame, starting at the prediction ----
  live_pyramid_.build(*live, lk_options_);
  tracked_.resize(corners_.size());
  for (size_t i = 0; i < corners_.size(); ++i) {
    tracked_[i] = corners_[i];
    const Eigen::Vector3d c = predicted.apply(Eigen::Vector3d(lifted_[i].x, lifted_[i].y, lifted_[i].z));
    if (!(c.z() > 0)) continue;
    const float u = float(live_at_ibr.fx * c.x() / c.z() + live_at_ibr.cx);
    const float v = float(live_at_ibr.fy * c.y() / c.z() + live_at_ibr.cy);
    if (u >= 0 && v >= 0 && u < float(live->cols) && v < float(live->rows)) tracked_[i] = cv::Point2f(u, v);
  }
  lk_.track(ibr_pyramid_, live_pyramid_, corners_, tracked_, ok_, true);
  object_points_.clear();
  image_points_.clear();
  for (size_t i = 0; i < corners_.size(); ++i)
    if (ok_[i]) {
      object_points_.push_back(lifted_[i]);
      image_points_.push_back(tracked_[i]);
    }
  result.tracked = int(object_points_.size());
  times_.lk_ms = msSince(clock);
  if (result.tracked < options_.min_inliers) {
    result.failure = "too few corners tracked into the live frame";
    times_.live_ms = std::chrono::duration<double, std::milli>(clock - begin).count();
    return result;
  }

  // ---- 3D-2D registration and the quality gate ----
  PoseSolver::Gate gate;
  gate.reprojection_px = options_.ransac_reprojection_px;
  gate.iterations = options_.ransac_iterations;
  gate.min_inliers = options_.min_inliers;
  gate.min_inlier_ratio = options_.min_inlier_ratio;
  gate.max_rms_px = options_.max_rms_px;
  solver_.solve(object_points_, image_points_, live_at_ibr.cameraMatrix(), &predicted, gate, result);
  times_.pose_ms = msSince(clock);
  times_.live_ms = std::chrono::duration<double, std::milli>(clock - begin).count();
  if (result.ok) {
    have_last_ = true;
    last_continued_ = continues;
    last_previous_ = previous_pose;
    last_result_ = result.pose;
  }
  return result;
}

}  // namespace diminish
