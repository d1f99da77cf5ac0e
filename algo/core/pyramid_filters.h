// The filters of an LK pyramid, on buffers the caller keeps: what cv::pyrDown, OpenCV's Scharr
// derivatives for LK and cv::copyMakeBorder compute, for LkPyramid::build. Through OpenCV,
// building one pyramid made about ten heap allocations (their parallel stripes, a border table),
// on every frame (docs/performance.md).
#pragma once

#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

namespace diminish {

// dst (CV_8UC1, ((src.cols + 1) / 2, (src.rows + 1) / 2), written in place; may be a view) =
// src blurred by the 5x5 binomial kernel ([1 4 6 4 1] / 16 each way) and taken at every other
// pixel, borders BORDER_REFLECT_101 at src's edges, rounded to the nearest: cv::pyrDown, bit for
// bit. src: CV_8UC1, at least 3x3. `columns` is scratch.
void pyramidDown(const cv::Mat& src, cv::Mat& dst, std::vector<int>& columns);

// dst (CV_16SC2, src's size, written in place; may be a view) = (dx, dy) of src by the 3x3
// Scharr kernels ([3 10 3] across, [-1 0 1] along), borders BORDER_REFLECT_101 at src's edges:
// the derivatives cv::buildOpticalFlowPyramid stores for LK, bit for bit. src: CV_8UC1, at least
// 2x2. `rows` is scratch.
void scharrDerivatives(const cv::Mat& src, cv::Mat& dst, std::vector<int16_t>& rows);

// `view` is a view of a larger image with at least `border` pixels on each side: those pixels
// are set as cv::copyMakeBorder sets them, BORDER_REFLECT_101 of the view's own pixels (8-bit
// images) or 0 (BORDER_CONSTANT, any type). border < the view's width and height.
void fillBorderReflect101(cv::Mat& view, int border);
void fillBorderZero(cv::Mat& view, int border);

}  // namespace diminish
