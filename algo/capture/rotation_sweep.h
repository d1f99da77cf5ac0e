// Pre-observation with a camera that only turns (a pan-tilt head; issue 20): every view is the
// same centre looking another way, so there is no parallax to build structure from, but none is
// needed either. Two views of a pure rotation R are related by the homography K R K^-1 whatever
// the depth: the scene can be drawn on any surface around the centre.
//
// While a capture bootstraps, RotationSweepTracker follows corners from its last keyframe by LK and
// fits the rotation that maps their rays onto the current frame's (RANSAC on pairs, then the
// least-squares rotation of the inliers), and with CaptureOptions::zoom_lens a change of focal
// length too: a pan-tilt-zoom camera's views are related by K' R K^-1 with K' the zoomed K,
// whatever the depth. (Not by default: moving towards a scene also magnifies it, and from a few
// frames the two cannot be told apart; see docs/capture.md.) A fit whose rays disagree by more
// than rotation_max_residual_px is not a rotation (the camera translated, or the view is too
// blurred to tell) and ends the sweep. A keyframe is added every rotation_keyframe_deg and every
// 10% of zoom; each keyframe keeps the focal length it was seen with.
//
// buildRotationModel makes the model: the keyframes at their rotations (centre at the origin) on a
// sphere of radius 1 around it, tessellated over the directions the keyframes saw.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "algo/capture/capture_options.h"
#include "algo/capture/feature_tracking.h"
#include "algo/core/camera_intrinsics.h"
#include "algo/core/pose.h"
#include "algo/model/textured_model.h"

namespace diminish {

struct RotationKeyframe {
  cv::Mat image;                 // as given (grey or BGR), a deep copy
  Eigen::Matrix3d rotation;      // world (the first frame's camera) to this camera
  double focal_scale = 1;        // its focal length / the calibration's (a zoom)
  int64_t timestamp_ns = 0;
};

// A view turned and zoomed against another: the rotation (first camera to second) and the second
// view's focal length over the first's.
struct RotationZoom {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  double focal_scale = 1;
};

class RotationSweepTracker {
 public:
  RotationSweepTracker(const CameraIntrinsics& intrinsics, const CaptureOptions& options);

  // One frame; `previous` is the last frame's pyramid (empty on the first call).
  void feed(const cv::Mat& image, const cv::Mat& grey, const LkPyramid& pyramid, const LkPyramid& previous,
            int64_t timestamp_ns);

  // A rotation of at least min_rotation_sweep_deg, or a zoom over at least kMinZoomRange,
  // uninterrupted since the first frame.
  bool isSweep() const {
    return !broken_ && keyframes_.size() >= 2 && (sweep_deg_ >= options_.min_rotation_sweep_deg || zoomRange() >= kMinZoomRange);
  }
  static constexpr double kMinZoomRange = 1.1;
  bool broken() const { return broken_; }
  double sweepDeg() const { return sweep_deg_; }  // largest angle between two keyframes' optical axes
  // The keyframes' smallest and largest focal_scale ({1, 1} before the first).
  std::pair<double, double> focalScaleRange() const;
  // The largest over the smallest (1: the zoom never changed).
  double zoomRange() const {
    const auto [lowest, highest] = focalScaleRange();
    return highest / lowest;
  }
  // The current frame's focal length over the calibration's.
  double focalScale() const { return focal_scale_; }
  // The current frame's rotation (world to camera), the last fit's median residual (pixels).
  const Eigen::Matrix3d& rotation() const { return rotation_; }
  double residualPx() const { return residual_px_; }
  const std::vector<RotationKeyframe>& keyframes() const { return keyframes_; }
  // Why this is not (or no longer) a rotation sweep; empty when isSweep().
  std::string notSweepReason() const;

 private:
  void addKeyframe(const cv::Mat& image, const cv::Mat& grey, int64_t timestamp_ns);
  void breakSweep(std::string why);

  CameraIntrinsics intrinsics_;
  CaptureOptions options_;
  LkTracker tracker_;
  std::vector<cv::Point2f> keyframe_pixels_, current_, next_, ideal_a_, ideal_b_;
  std::vector<double> off_px_;  // each corner's distance from the fitted rotation
  std::vector<char> inliers_;
  std::vector<uchar> ok_;
  size_t keyframe_corners_ = 0;  // detected in the last keyframe: a new one when half are lost
  std::vector<RotationKeyframe> keyframes_;
  Eigen::Matrix3d keyframe_rotation_ = Eigen::Matrix3d::Identity();
  Eigen::Matrix3d rotation_ = Eigen::Matrix3d::Identity();
  double keyframe_focal_scale_ = 1, focal_scale_ = 1;
  double sweep_deg_ = 0;
  double residual_px_ = 0;
  bool broken_ = false;
  std::string why_broken_;
  uint64_t frames_ = 0;
};

// The rotation that maps unit rays `from` onto `to` best (least squares, Kabsch), or with RANSAC
// over pairs first: `inliers` gets the rays within `threshold_rad` of the fit. Needs 2 rays.
Eigen::Matrix3d fitRotation(const std::vector<Eigen::Vector3d>& from, const std::vector<Eigen::Vector3d>& to);
Eigen::Matrix3d fitRotationRansac(const std::vector<Eigen::Vector3d>& from, const std::vector<Eigen::Vector3d>& to,
                                  double threshold_rad, std::vector<char>& inliers, unsigned seed = 1);

// The rotation and zoom that best map the ideal pixels `first` (seen through `first_camera`) onto
// `second` (the same camera, zoomed): the zoom from the homography of the two (RANSAC), the
// rotation by RANSAC on the rays, then both refined in turn on the inliers. A zoom that moves no
// image corner by 1 px is taken as none (so that a fixed lens does not drift). `off_px` gets each
// pair's distance from the fit (pixels of the second view), `inliers` RANSAC's verdict. With
// fit_zoom false, the rotation alone.
RotationZoom fitPixelRotationZoom(const CameraIntrinsics& first_camera, const std::vector<cv::Point2f>& first,
                                  const std::vector<cv::Point2f>& second, unsigned seed, std::vector<double>& off_px,
                                  std::vector<char>& inliers, bool fit_zoom);

// How far (median, pixels) the ideal pixels `second` are from `first` turned (and with fit_zoom
// zoomed) by the best rotation (and zoom) fitting them (fitPixelRotationZoom): near 0 for a camera
// that only turned (or zoomed), whatever the depths; grows with parallax. Infinity for fewer than
// 2 points.
double medianOffRotationPx(const CameraIntrinsics& intrinsics, const std::vector<cv::Point2f>& first,
                           const std::vector<cv::Point2f>& second, bool fit_zoom);

// The model of a rotation sweep: its keyframes (poses R, centre 0, each at its own focal length)
// on a sphere of radius 1 about the centre, a grid in azimuth and elevation (about the first
// camera's y and x axes) every 2.5 degrees, kept where some keyframe sees it (its image grown by
// 15% on each side). Scene up is the first
// camera's up (-y). metadata.camera_motion = "rotation". Throws std::invalid_argument on fewer than
// 2 keyframes.
TexturedModel buildRotationModel(const std::vector<RotationKeyframe>& keyframes, const CameraIntrinsics& intrinsics);

}  // namespace diminish
