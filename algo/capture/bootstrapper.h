// Bootstrap of a monocular capture (paper 3.1): Harris corners of an initial frame are tracked
// frame by frame with LK; once they have moved enough, an essential matrix (RANSAC) gives the
// relative pose, and the corners are triangulated and culled (cheirality, reprojection error,
// triangulation angle). The scale is fixed so that the median depth in the initial frame is 1.
// A failed attempt (too few tracks, too little parallax) is reported and retried from a new
// initial frame: the bootstrapper never gives up on its own.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "algo/capture/capture_options.h"
#include "algo/capture/feature_tracking.h"
#include "algo/core/camera_intrinsics.h"
#include "algo/core/pose.h"

namespace diminish {

struct BootstrapResult {
  cv::Mat initial_image, final_image;  // the frames as given (grey or BGR), deep copies
  int64_t initial_index = -1, final_index = -1;
  int64_t initial_timestamp_ns = 0, final_timestamp_ns = 0;
  WorldToCamera initial_pose;  // identity: the world is the initial camera's frame
  WorldToCamera final_pose;
  // One entry per triangulated corner (world = initial camera frame, median depth there = 1).
  std::vector<Eigen::Vector3d> points;
  std::vector<cv::Point2f> initial_pixels, final_pixels;  // as seen in the images (distorted)
  std::vector<cv::Point2f> initial_ideal, final_ideal;    // distortion removed
  double median_angle_deg = 0;
  double median_parallax_px = 0;  // displacement not explained by the rotation
  size_t essential_inliers = 0;
  double metric_baseline = 0;     // the baseline's length in model units (after scaling)
};

enum class BootstrapStatus { Waiting, Succeeded, Failed };

struct BootstrapUpdate {
  BootstrapStatus status = BootstrapStatus::Waiting;
  // Why it is waiting or what failed ("too little parallax: ...", "too few tracks: ...").
  std::string message;
  int frames_since_initial = 0;
  size_t tracks = 0;
  double median_displacement_px = 0;
};

class Bootstrapper {
 public:
  Bootstrapper(const CameraIntrinsics& intrinsics, const CaptureOptions& options);

  // One frame. `pyramid` is this frame's LK pyramid, `previous` the last frame's (ignored on
  // the first call and after a failure, when this frame becomes the new initial frame).
  BootstrapUpdate feed(const cv::Mat& image, const cv::Mat& grey, const LkPyramid& pyramid,
                       const LkPyramid& previous, int64_t index, int64_t timestamp_ns);

  const BootstrapResult& result() const { return result_; }
  int attempts() const { return attempts_; }
  // The failure messages so far, oldest first.
  const std::vector<std::string>& failures() const { return failures_; }

 private:
  BootstrapUpdate start(const cv::Mat& image, const cv::Mat& grey, int64_t index, int64_t timestamp_ns);
  BootstrapUpdate fail(std::string message, const cv::Mat& image, const cv::Mat& grey, int64_t index,
                       int64_t timestamp_ns);

  CameraIntrinsics intrinsics_;
  cv::Matx33d k_;
  CaptureOptions options_;
  LkTracker tracker_;
  bool started_ = false;
  int attempts_ = 0;
  int frames_ = 0;
  cv::Mat initial_image_;
  int64_t initial_index_ = -1, initial_timestamp_ = 0;
  std::vector<cv::Point2f> initial_pixels_, current_pixels_, next_pixels_;
  std::vector<uchar> ok_;
  std::vector<std::string> failures_;
  BootstrapResult result_;
};

}  // namespace diminish
