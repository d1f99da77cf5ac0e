// The mean (or sum) of a CV_32F image over square windows, borders reflected as OpenCV's
// BORDER_REFLECT_101: what cv::boxFilter computes, with double accumulators as it uses for float,
// but on buffers kept between calls. cv::boxFilter builds a filter engine, and allocates, on every
// call; on the frame path that was 25 heap allocations a frame for the stale-model check alone
// (docs/performance.md).
#pragma once

#include <vector>

#include <opencv2/core.hpp>

namespace diminish {

class BoxFilter {
 public:
  // dst (CV_32F, src's size; created when it has another size or type, so pass a view of a kept
  // buffer to avoid that) = the mean (`normalize`) or sum of src over the (2 radius + 1)^2 window
  // around each pixel. src: CV_32FC1, at least radius + 1 pixels each way, else cv::boxFilter is used.
  void apply(const cv::Mat& src, cv::Mat& dst, int radius, bool normalize);

 private:
  std::vector<double> columns_;  // per column: the sum over the window's rows
};

}  // namespace diminish
