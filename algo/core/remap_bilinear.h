// Bilinear remapping through OpenCV's fixed-point maps, for undistorting every camera frame:
// cv::remap allocates a buffer per parallel stripe on every call (8 heap allocations a frame on
// the diminish path, docs/performance.md).
#pragma once

#include <opencv2/core.hpp>

namespace diminish {

// dst (map1's size, src's type; created when it has another size or type) = src sampled at the
// maps' positions: map1 (CV_16SC2) the integer source pixel, map2 (CV_16UC1) its fraction in
// 1/32 pixel (what cv::initUndistortRectifyMap and cv::convertMaps make as CV_16SC2), bilinear,
// pixels outside src 0. What cv::remap(INTER_LINEAR, BORDER_CONSTANT) computes, bit for bit, for
// 8-bit images of 1 to 4 channels, in parallel bands of rows. src and dst must not overlap.
void remapBilinear(const cv::Mat& src, cv::Mat& dst, const cv::Mat& map1, const cv::Mat& map2);

}  // namespace diminish
