#include "algo/core/square_morphology.h"

#include <algorithm>
#include <stdexcept>

namespace diminish {

namespace {

template <bool Max>
inline uint8_t pick(uint8_t a, uint8_t b) {
  return Max ? std::max(a, b) : std::min(a, b);
}

// out = pick(a, b) element by element: the loops the vectorizer turns into pmaxub / pminub
// (this file is built with -O3 for them, CMakeLists.txt).
template <bool Max>
void pickRows(const uint8_t* __restrict a, const uint8_t* __restrict b, uint8_t* __restrict out, int n) {
  for (int x = 0; x < n; ++x) out[x] = pick<Max>(a[x], b[x]);
}

// out row y = pick over in rows y - r .. y + r (rows outside left out), all columns at once. In
// blocks of w = 2r + 1 rows of the padded column (r identity rows above and below: 0 for max,
// 255 for min), `down` runs the pick from the block's first row and `up` to its last; a window
// covers the tail of one block and the head of the next, so it is pick(up[y], down[y + 2r]).
template <bool Max>
void verticalPass(const cv::Mat& in, cv::Mat& out, int r, cv::Mat& down, cv::Mat& up, cv::Mat& identity_row) {
  const int n = in.rows, width = in.cols, w = 2 * r + 1;
  const int padded = ((n + 2 * r + w - 1) / w) * w;
  if (down.rows < padded || down.cols < width) {
    down.create(std::max(padded, down.rows), std::max(width, down.cols), CV_8UC1);
    up.create(down.size(), CV_8UC1);
  }
  if (identity_row.cols < width) identity_row.create(1, std::max(width, identity_row.cols), CV_8UC1);
  identity_row.setTo(Max ? 0 : 255);
  const uint8_t* identity = identity_row.ptr<uint8_t>(0);
  const auto row_in = [&](int padded_row) {
    const int y = padded_row - r;
    return y >= 0 && y < n ? in.ptr<uint8_t>(y) : identity;
  };
  for (int start = 0; start < padded; start += w) {
    std::copy(row_in(start), row_in(start) + width, down.ptr<uint8_t>(start));
    for (int i = start + 1; i < start + w; ++i) pickRows<Max>(down.ptr<uint8_t>(i - 1), row_in(i), down.ptr<uint8_t>(i), width);
    const int last = start + w - 1;
    std::copy(row_in(last), row_in(last) + width, up.ptr<uint8_t>(last));
    for (int i = last - 1; i >= start; --i) pickRows<Max>(up.ptr<uint8_t>(i + 1), row_in(i), up.ptr<uint8_t>(i), width);
  }
  for (int y = 0; y < n; ++y) pickRows<Max>(up.ptr<uint8_t>(y), down.ptr<uint8_t>(y + 2 * r), out.ptr<uint8_t>(y), width);
}

// A view of `buffer`'s top-left corner of `size`, the buffer grown when it is smaller.
cv::Mat corner(cv::Mat& buffer, cv::Size size) {
  if (buffer.rows < size.height || buffer.cols < size.width)
    buffer.create(std::max(size.height, buffer.rows), std::max(size.width, buffer.cols), CV_8UC1);
  return buffer(cv::Rect(0, 0, size.width, size.height));
}

}  // namespace

void SquareMorphology::apply(const cv::Mat& src, cv::Mat& dst, int radius, bool max) {
  if (src.type() != CV_8UC1) throw std::invalid_argument("SquareMorphology: the image must be CV_8UC1");
  if (radius < 0) throw std::invalid_argument("SquareMorphology: the radius must be >= 0");
  if (dst.size() != src.size() || dst.type() != CV_8UC1) dst.create(src.size(), CV_8UC1);
  if (radius == 0 || src.empty()) {
    src.copyTo(dst);
    return;
  }
  // Separable: down the columns, then (transposed, so that it runs on whole rows too) across.
  cv::Mat vertical = corner(vertical_, src.size());
  cv::Mat transposed = corner(transposed_, {src.rows, src.cols});
  cv::Mat across = corner(across_, {src.rows, src.cols});
  const auto pass = [&](const cv::Mat& in, cv::Mat& out) {
    if (max)
      verticalPass<true>(in, out, radius, down_, up_, identity_);
    else
      verticalPass<false>(in, out, radius, down_, up_, identity_);
  };
  pass(src, vertical);
  cv::transpose(vertical, transposed);
  pass(transposed, across);
  cv::transpose(across, dst);
}

}  // namespace diminish
