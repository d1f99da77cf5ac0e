// Harris corners and pyramidal Lucas-Kanade tracking with a forward-backward and a photometric
// check (paper 3.1: "tracked points with large photometric error are discarded"). Buffers are
// kept between calls so that tracking a frame allocates nothing once sizes have settled.
#pragma once

#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

#include "algo/capture/capture_options.h"
#include "algo/core/camera_intrinsics.h"
#include "algo/core/lucas_kanade.h"

namespace diminish {

// An image pyramid for LK, built once per frame and reused by every tracking call on that frame:
// what cv::buildOpticalFlowPyramid makes with derivatives (levels[2 l] the image of level l,
// levels[2 l + 1] its Scharr derivatives, each a view with a window-wide border around it), but
// on buffers kept between builds, so that building one allocates nothing once sizes have settled.
struct LkPyramid {
  std::vector<cv::Mat> levels;
  cv::Size size;
  void build(const cv::Mat& grey, const CaptureOptions& options);
  bool empty() const { return levels.empty(); }

 private:
  std::vector<cv::Mat> bordered_;  // the whole images the levels are views of
  std::vector<int> columns_;       // the filters' scratch rows
  std::vector<int16_t> rows_;
};

// Keeps the tracks that `ok` marks after LkTracker::track from `current` into `next`: `origin`
// (where each track began) and `current` (set to its new position) are compacted to them, in
// order. Returns how many are kept.
size_t keepTracked(const std::vector<uchar>& ok, const std::vector<cv::Point2f>& next, std::vector<cv::Point2f>& origin,
                   std::vector<cv::Point2f>& current);

class LkTracker {
 public:
  explicit LkTracker(const CaptureOptions& options) : options_(options) {}
  // Tracks `from` (positions in `previous`) into `next`. `to` holds the result; when
  // `use_initial_guess`, it must already hold predicted positions. `ok[i]` is 1 for tracks that
  // pass the photometric and forward-backward checks and stay inside the image.
  void track(const LkPyramid& previous, const LkPyramid& next, const std::vector<cv::Point2f>& from,
             std::vector<cv::Point2f>& to, std::vector<uchar>& ok, bool use_initial_guess = false);

 private:
  // One contiguous share of the points, tracked by one thread with its own window buffers.
  struct Share {
    LucasKanade lk;
    std::vector<cv::Point2f> from, to, back;
    std::vector<uchar> status, back_status;
    std::vector<float> error, back_error;
  };
  CaptureOptions options_;
  std::vector<Share> shares_;
};

// Harris corners (goodFeaturesToTrack with the Harris score) where `mask` is non-zero (empty:
// everywhere), refined to sub-pixel accuracy. Appends to `corners`.
void detectHarrisCorners(const cv::Mat& grey, const cv::Mat& mask, int max_corners, const CaptureOptions& options,
                         std::vector<cv::Point2f>& corners);

// Distorted pixels to ideal pinhole pixels of the same K (reuses `out`).
void undistortToIdeal(const CameraIntrinsics& intrinsics, const std::vector<cv::Point2f>& in,
                      std::vector<cv::Point2f>& out);

// Grey view of a frame image (BGR is converted into `buffer`; grey is returned as is).
const cv::Mat& greyOf(const cv::Mat& image, cv::Mat& buffer);

}  // namespace diminish
