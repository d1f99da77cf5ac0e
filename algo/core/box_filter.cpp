#include "algo/core/box_filter.h"

#include <algorithm>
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

void BoxFilter::meanReplicate(const cv::Mat& src, cv::Mat& dst, int radius) {
  if (src.type() != CV_8UC1) throw std::invalid_argument("BoxFilter: the source must be CV_8UC1");
  if (radius < 0) throw std::invalid_argument("BoxFilter: the radius must be >= 0");
  const int width = src.cols, height = src.rows, side = 2 * radius + 1;
  dst.create(src.size(), CV_8UC1);
  if (width == 0 || height == 0) return;
  // src's whole image: (x, y) there is whole[y * step + x]; indices clamped into it (replicate).
  cv::Size whole_size;
  cv::Point offset;
  src.locateROI(whole_size, offset);
  const size_t step = src.step[0];
  const uchar* whole = src.ptr<uchar>(0) - size_t(offset.y) * step - size_t(offset.x);
  const auto clampRow = [&](int y) { return whole + size_t(std::clamp(y, 0, whole_size.height - 1)) * step; };
  // int_columns_[i]: the window's column sum at whole-image column x_first + i; the columns before
  // [inner_begin, inner_end) read the image's first column, those after it its last (replicated).
  const int span = width + 2 * radius, x_first = offset.x - radius;
  const int inner_begin = std::max(0, -x_first), inner_end = std::min(span, whole_size.width - x_first);
  int* columns = (int_columns_.assign(size_t(span), 0), int_columns_.data());
  const int last = whole_size.width - 1;
  const auto addRow = [&](const uchar* row) {
    for (int i = 0; i < inner_begin; ++i) columns[i] += row[0];
    for (int i = inner_begin; i < inner_end; ++i) columns[i] += row[x_first + i];
    for (int i = inner_end; i < span; ++i) columns[i] += row[last];
  };
  const auto moveRow = [&](const uchar* in, const uchar* out) {  // one row in, one out
    for (int i = 0; i < inner_begin; ++i) columns[i] += int(in[0]) - int(out[0]);
    for (int i = inner_begin; i < inner_end; ++i) columns[i] += int(in[x_first + i]) - int(out[x_first + i]);
    for (int i = inner_end; i < span; ++i) columns[i] += int(in[last]) - int(out[last]);
  };
  for (int j = -radius; j <= radius; ++j) addRow(clampRow(offset.y + j));
  // The area is odd, so sum / area is never half-way, and sum * (1 / area) is far enough from it
  // for the double's rounding not to matter: + 0.5 and truncation round as cv::blur does.
  const double inverse_area = 1.0 / double(side * side);
  for (int y = 0; y < height; ++y) {
    if (y > 0) {  // the window moves down a row (no change where both rows are the replicated edge)
      const uchar* in = clampRow(offset.y + y + radius);
      const uchar* out = clampRow(offset.y + y - 1 - radius);
      if (in != out) moveRow(in, out);
    }
    int sum = 0;
    for (int i = 0; i < side; ++i) sum += columns[i];
    uchar* d = dst.ptr<uchar>(y);
    d[0] = uchar(int(sum * inverse_area + 0.5));
    for (int x = 1; x < width; ++x) {
      sum += columns[x - 1 + side] - columns[x - 1];
      d[x] = uchar(int(sum * inverse_area + 0.5));
    }
  }
}

}  // namespace diminish
