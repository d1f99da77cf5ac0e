// Pinhole camera with OpenCV's distortion model (k1 k2 p1 p2 k3 [k4 k5 k6]).
#pragma once

#include <array>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

namespace diminish {

struct CameraIntrinsics {
  int width = 0;
  int height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;
  // OpenCV order: k1, k2, p1, p2, k3, k4, k5, k6. Unused terms are zero.
  std::array<double, 8> distortion{};

  static CameraIntrinsics pinhole(int width, int height, double fx, double fy, double cx, double cy);

  Eigen::Matrix3d K() const;
  cv::Matx33d cameraMatrix() const;
  // 5 coefficients when k4..k6 are zero (the common case), else 8: what OpenCV expects.
  std::vector<double> distortionCoefficients() const;
  bool hasDistortion() const;

  // Empty when valid; otherwise says what is wrong (non-finite, non-positive focal, size...).
  std::string validationError() const;

  // Camera-frame point (z > 0) to distorted pixel coordinates.
  Eigen::Vector2d project(const Eigen::Vector3d& point_in_camera) const;
  // Distorted pixel to the normalised ray (x, y, 1): undistorts iteratively (OpenCV's solver).
  Eigen::Vector3d unproject(const Eigen::Vector2d& pixel) const;
  // Distorted pixels to undistorted pixels of the same K (ideal pinhole).
  std::vector<cv::Point2f> undistortPixels(const std::vector<cv::Point2f>& pixels) const;

  // Intrinsics for the image resized to (new_width, new_height): focal and centre scale,
  // distortion (on normalised coordinates) does not change. Uses OpenCV's pixel-centre convention.
  CameraIntrinsics resized(int new_width, int new_height) const;
  // The same camera with distortion removed (what an undistorted image is seen through).
  CameraIntrinsics withoutDistortion() const;
  // The same camera zoomed: both focal lengths times `focal_scale`, about the same principal point
  // (a zoom lens; its distortion is taken as unchanged).
  CameraIntrinsics zoomed(double focal_scale) const;

  bool operator==(const CameraIntrinsics&) const = default;
};

// Removes lens distortion from whole images. The remap tables are built once so that the
// per-frame call allocates nothing when `out` already has the right size and type.
class ImageUndistorter {
 public:
  explicit ImageUndistorter(const CameraIntrinsics& intrinsics);
  void undistort(const cv::Mat& in, cv::Mat& out) const;
  const CameraIntrinsics& outputIntrinsics() const { return output_; }

 private:
  CameraIntrinsics input_;
  CameraIntrinsics output_;
  cv::Mat map1_, map2_;
};

}  // namespace diminish
