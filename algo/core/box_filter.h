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

  // dst (CV_8UC1, src's size; created as above) = the mean of src (CV_8UC1) over the window,
  // rounded to the nearest: what cv::blur computes with BORDER_REPLICATE, that is borders
  // replicated at the edges of src's whole image, and where src is a view, the pixels around it
  // read from the image it is a view of (as OpenCV's filters do). src and dst must not overlap.
  void meanReplicate(const cv::Mat& src, cv::Mat& dst, int radius);

 private:
  std::vector<double> columns_;     // per column: the sum over the window's rows
  std::vector<int> int_columns_;    // the same for meanReplicate, over the view's columns +- radius
};

}  // namespace diminish
