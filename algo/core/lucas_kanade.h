// Pyramidal Lucas-Kanade point tracking (Bouguet's iterative scheme, as cv::calcOpticalFlowPyrLK
// computes it: 14-bit bilinear weights, intensities with 5 fractional bits, Scharr derivatives of
// the previous image, the same stopping rules and error), on buffers kept between calls.
// calcOpticalFlowPyrLK allocates its window buffers per level and its pyramid vectors on every
// call: 28 heap allocations a frame on the diminish path (docs/performance.md).
#pragma once

#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

namespace diminish {

struct LucasKanadeOptions {
  int window = 21;           // the window's side, odd
  int max_iterations = 30;   // per level
  double epsilon = 0.01;     // a step shorter than this (pixels) ends a level
  double min_eigen = 1e-4;   // the window's gradient matrix must be this well conditioned
};

class LucasKanade {
 public:
  LucasKanade() = default;
  explicit LucasKanade(const LucasKanadeOptions& options) : options_(options) {}

  // `previous` and `next`: pyramids laid out as cv::buildOpticalFlowPyramid lays them out with
  // derivatives (LkPyramid::levels: image, Scharr derivatives, image, ...), every level a view
  // with a border of at least the window around it. Tracks from[i] (previous's pixels) into
  // to[i], which holds the starting guess, from level `levels` (or the highest both have) down
  // to the base. status[i] = 1 when it was tracked (inside the image, a well-conditioned window)
  // and then error[i] = the mean absolute intensity difference over the window at the base.
  void track(const std::vector<cv::Mat>& previous, const std::vector<cv::Mat>& next, int levels, const cv::Point2f* from,
             cv::Point2f* to, uint8_t* status, float* error, size_t count);

 private:
  LucasKanadeOptions options_;
  std::vector<int16_t> window_;       // the previous image over the window, 5 fractional bits
  std::vector<int16_t> derivatives_;  // its (dx, dy) over the window
};

}  // namespace diminish
