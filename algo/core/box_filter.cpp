#include "algo/core/box_filter.h"

#include <stdexcept>

#include <opencv2/imgproc.hpp>

namespace diminish {

namespace {

// BORDER_REFLECT_101 for an index at most n - 1 outside [0, n).
inline int reflect101(int i, int n) { return i < 0 ? -i : i >= n ? 2 * n - 2 - i : i; }

}  // namespace

void BoxFilter::apply(const cv::Mat& src, cv::Mat& dst, int radius, bool normalize) {
  if (src.type() != CV_32FC1) throw std::invalid_argument("BoxFilter: the source must be CV_32FC1");
  if (radius < 0) throw std::invalid_argument("BoxFilter: the radius must be >= 0");
  const int width = src.cols, height = src.rows, side = 2 * radius + 1;
  if (width <= radius || height <= radius) {  // one reflection does not reach: OpenCV's general path
    cv::boxFilter(src, dst, CV_32F, cv::Size(side, side), cv::Point(-1, -1), normalize, cv::BORDER_REFLECT_101);
    return;
  }
  dst.create(src.size(), CV_32F);
  const double scale = normalize ? 1.0 / (double(side) * side) : 1.0;
  columns_.assign(size_t(width), 0.0);
  for (int j = -radius; j <= radius; ++j) {
    const float* row = src.ptr<float>(reflect101(j, height));
    for (int x = 0; x < width; ++x) columns_[size_t(x)] += row[x];
  }
  for (int y = 0; y < height; ++y) {
    if (y > 0) {  // the window moves down a row
      const float* in = src.ptr<float>(reflect101(y + radius, height));
      const float* out = src.ptr<float>(reflect101(y - 1 - radius, height));
      for (int x = 0; x < width; ++x) columns_[size_t(x)] += double(in[x]) - double(out[x]);
    }
    double sum = 0;
    for (int i = -radius; i <= radius; ++i) sum += columns_[size_t(reflect101(i, width))];
    float* d = dst.ptr<float>(y);
    d[0] = float(sum * scale);
    for (int x = 1; x < width; ++x) {
      sum += columns_[size_t(reflect101(x + radius, width))] - columns_[size_t(reflect101(x - 1 - radius, width))];
      d[x] = float(sum * scale);
    }
  }
}

}  // namespace diminish
