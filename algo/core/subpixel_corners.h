// Sub-pixel refinement of corners (Förstner's: each corner moved to the point that the image
// gradients around it point away from least, in a Gaussian-weighted window), as cv::cornerSubPix
// computes it with no zero zone, but on buffers kept between calls: cv::cornerSubPix allocates
// its window and mask on every call, which the tracker makes for every tracking reference.
#pragma once

#include <vector>

#include <opencv2/core.hpp>

namespace diminish {

class SubPixelCorners {
 public:
  // Moves each of `corners` in `grey` (CV_8UC1, at least 2 half_window + 5 pixels each way) to
  // its sub-pixel position: at most `max_iterations` steps, ending when a step is shorter than
  // `epsilon` pixels. A corner that would move more than half_window either way, or whose window
  // has no gradient, keeps where it was (as cv::cornerSubPix does).
  void refine(const cv::Mat& grey, std::vector<cv::Point2f>& corners, int half_window, int max_iterations, double epsilon);

 private:
  int mask_for_ = -1;
  std::vector<float> mask_;   // (2 half_window + 1)^2 Gaussian weights
  std::vector<float> patch_;  // the window and a pixel around it, sampled at the corner
};

}  // namespace diminish
