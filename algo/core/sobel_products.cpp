#include "algo/core/sobel_products.h"

#include <stdexcept>

namespace diminish {

void SobelProducts::compute(const cv::Mat& grey, float scale, cv::Mat& dxx, cv::Mat& dxy, cv::Mat& dyy) {
  if (grey.type() != CV_8UC1 || grey.rows < 2 || grey.cols < 2)
    throw std::invalid_argument("SobelProducts: an 8-bit grey image of at least 2x2 pixels");
  const int width = grey.cols, height = grey.rows;
  dxx.create(grey.size(), CV_32F);
  dxy.create(grey.size(), CV_32F);
  dyy.create(grey.size(), CV_32F);
  smooth_.resize(size_t(width) + 2);
  difference_.resize(size_t(width) + 2);
  int16_t* s = smooth_.data() + 1;  // s[-1] and s[width] hold the reflected columns
  int16_t* d = difference_.data() + 1;
  for (int y = 0; y < height; ++y) {
    // BORDER_REFLECT_101: row -1 is row 1, row `height` is row height - 2.
    const uint8_t* up = grey.ptr<uint8_t>(y == 0 ? 1 : y - 1);
    const uint8_t* mid = grey.ptr<uint8_t>(y);
    const uint8_t* down = grey.ptr<uint8_t>(y == height - 1 ? height - 2 : y + 1);
    for (int x = 0; x < width; ++x) {
      s[x] = int16_t(up[x] + 2 * mid[x] + down[x]);
      d[x] = int16_t(down[x] - up[x]);
    }
    s[-1] = s[1], s[width] = s[width - 2];
    d[-1] = d[1], d[width] = d[width - 2];
    float *xx = dxx.ptr<float>(y), *xy = dxy.ptr<float>(y), *yy = dyy.ptr<float>(y);
    for (int x = 0; x < width; ++x) {
      const float gx = float(s[x + 1] - s[x - 1]) * scale;
      const float gy = float(d[x - 1] + 2 * d[x] + d[x + 1]) * scale;
      xx[x] = gx * gx;
      xy[x] = gx * gy;
      yy[x] = gy * gy;
    }
  }
}

}  // namespace diminish
