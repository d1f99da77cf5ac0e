// Dilation and erosion of an 8-bit image by a square (2 radius + 1)^2 window: what cv::dilate and
// cv::erode compute with a MORPH_RECT kernel and their default border (pixels outside the image
// take no part), on buffers kept between calls. OpenCV builds a filter engine, and allocates, on
// every call; on the frame path the ROI masks and the corner mask are dilated or eroded each frame
// (docs/performance.md). The van Herk / Gil-Werman scheme: three comparisons a pixel per pass,
// whatever the radius, on whole rows (the horizontal pass runs on the transposed image).
#pragma once

#include <cstdint>

#include <opencv2/core.hpp>

namespace diminish {

class SquareMorphology {
 public:
  // dst (CV_8UC1, src's size; created when it has another size or type, so pass a view of a kept
  // buffer to avoid that) = the max (dilate) or min (erode) of src (CV_8UC1) over the window
  // around each pixel. radius 0 copies. src and dst must not overlap. Pixels outside src take no
  // part even when src is a view of a larger image (OpenCV's filters read a view's parent: where
  // this replaces them, the parent is 0 around the view, or the view is the whole image).
  void dilate(const cv::Mat& src, cv::Mat& dst, int radius) { apply(src, dst, radius, true); }
  void erode(const cv::Mat& src, cv::Mat& dst, int radius) { apply(src, dst, radius, false); }

 private:
  void apply(const cv::Mat& src, cv::Mat& dst, int radius, bool max);

  cv::Mat vertical_, transposed_, across_;  // the passes' results (grown, never shrunk)
  cv::Mat down_, up_, identity_;            // block-wise running rows, a row of the pick's identity
};

}  // namespace diminish
