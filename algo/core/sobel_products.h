// The structure tensor's products of an 8-bit image's 3x3 Sobel derivatives, in one pass on kept
// row buffers: what cv::Sobel (CV_32F, ksize 3, `scale`, BORDER_REFLECT_101) for dx and dy and
// then cv::multiply compute for Harris corners, without OpenCV's filter engines, which allocate
// on every call (about 40 heap allocations per tracking reference, docs/performance.md).
#pragma once

#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

namespace diminish {

class SobelProducts {
 public:
  // grey: CV_8UC1, at least 2x2. dxx, dxy, dyy (CV_32F, grey's size; created when they have
  // another size or type) = dx^2, dx dy, dy^2 with dx, dy the Sobel derivatives times `scale`.
  void compute(const cv::Mat& grey, float scale, cv::Mat& dxx, cv::Mat& dxy, cv::Mat& dyy);

 private:
  // One row's vertical sums, with a reflected column either side: [1 2 1] down the column (for
  // dx) and [-1 0 1] (for dy).
  std::vector<int16_t> smooth_, difference_;
};

}  // namespace diminish
