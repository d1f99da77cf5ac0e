#include "algo/core/pyramid_filters.h"

#include <algorithm>
#include <cstddef>
#include <cstring>
#include <stdexcept>
#include <string>

#include <opencv2/core/hal/intrin.hpp>
#include <opencv2/core/utility.hpp>

namespace diminish {
namespace {

// BORDER_REFLECT_101's source index for i in [-n + 1, 2n - 2].
int reflect101(int i, int n) { return i < 0 ? -i : i >= n ? 2 * n - 2 - i : i; }

// Large images in bands of rows on OpenCV's threads (as cv::pyrDown and OpenCV's Scharr run),
// each band with its own scratch rows; small ones in one.
int bandCount(int rows) { return rows < 64 ? 1 : std::max(1, cv::getNumThreads()); }

template <typename Body>
void forEachBand(int rows, int bands, const Body& body) {
  if (bands == 1) return body(0, 0, rows);
  const Body* b = &body;  // one pointer captured: std::function keeps the lambda in place, no heap
  cv::parallel_for_(
      cv::Range(0, bands),
      [b, rows, bands](const cv::Range& range) {
        for (int band = range.start; band < range.end; ++band) (*b)(band, band * rows / bands, (band + 1) * rows / bands);
      },
      double(bands));
}

// Row y of the image `view` is a view of, y may be in the surround (cv::Mat::ptr wants y inside).
uint8_t* rowOf(cv::Mat& view, int y) { return view.data + std::ptrdiff_t(y) * std::ptrdiff_t(view.step); }

void checkSurround(const cv::Mat& view, int border) {
  cv::Size whole;
  cv::Point offset;
  view.locateROI(whole, offset);
  if (border < 0 || border >= view.cols || border >= view.rows || offset.x < border || offset.y < border ||
      offset.x + view.cols + border > whole.width || offset.y + view.rows + border > whole.height)
    throw std::invalid_argument("fillBorder: the view has no " + std::to_string(border) + "-pixel surround to fill");
}

}  // namespace

void pyramidDown(const cv::Mat& src, cv::Mat& dst, std::vector<int>& columns) {
  const int width = src.cols, height = src.rows;
  const cv::Size out((width + 1) / 2, (height + 1) / 2);
  if (src.type() != CV_8UC1 || width < 3 || height < 3 || dst.type() != CV_8UC1 || dst.size() != out)
    throw std::invalid_argument("pyramidDown: 8-bit grey of at least 3x3 into half its size");
  const int bands = bandCount(out.height);
  const size_t per_band = size_t(width) + 4;
  columns.resize(per_band * size_t(bands));
  forEachBand(out.height, bands, [&](int band, int begin, int end) {
    int* c = columns.data() + per_band * size_t(band) + 2;  // c[-2], c[-1], c[width], c[width + 1]: reflected
    for (int y = begin; y < end; ++y) {
      const uint8_t* r[5];
      for (int k = 0; k < 5; ++k) r[k] = src.ptr<uint8_t>(reflect101(2 * y - 2 + k, height));
      int i = 0;
#if CV_SIMD128
      {  // The column sums fit 16 bits (at most 16 x 255); widened to 32 for the pass along the row.
        using namespace cv;
        for (; i + 8 <= width; i += 8) {
          const v_uint16x8 a = v_load_expand(r[0] + i), b = v_load_expand(r[1] + i), m = v_load_expand(r[2] + i),
                           e = v_load_expand(r[3] + i), f = v_load_expand(r[4] + i);
          const v_uint16x8 sum = a + f + ((b + e) << 2) + (m << 2) + (m << 1);
          v_uint32x4 low, high;
          v_expand(sum, low, high);
          v_store(c + i, v_reinterpret_as_s32(low));
          v_store(c + i + 4, v_reinterpret_as_s32(high));
        }
      }
#endif
      for (; i < width; ++i) c[i] = r[0][i] + r[4][i] + 4 * (r[1][i] + r[3][i]) + 6 * r[2][i];
      c[-2] = c[2], c[-1] = c[1], c[width] = c[width - 2], c[width + 1] = c[width - 3];
      uint8_t* d = dst.ptr<uint8_t>(y);
      int x = 0;
#if CV_SIMD128
      // Eight outputs a step: the even and odd columns around each output, deinterleaved. The sums
      // are exact in 32 bits and in 0..255 after the shift, so the saturating packs change nothing.
      using namespace cv;
      const v_int32x4 half = v_setall_s32(128);
      const auto four = [&](const int* p) {  // outputs from p = c + 2 x, four of them
        v_int32x4 e0, o0, e1, o1, e2, o2;
        v_load_deinterleave(p - 2, e0, o0);  // c[2x - 2 + 2i], c[2x - 1 + 2i]
        v_load_deinterleave(p, e1, o1);      // c[2x + 2i], c[2x + 1 + 2i]
        v_load_deinterleave(p + 2, e2, o2);  // c[2x + 2 + 2i]
        return (e0 + e2 + ((o0 + o1) << 2) + e1 * v_setall_s32(6) + half) >> 8;
      };
      // The last load of a step reads c[2x + 17]: within c[width + 1] while 2x + 17 <= width + 1.
      for (; 2 * x + 16 <= width; x += 8) {
        const v_int16x8 sums = v_pack(four(c + 2 * x), four(c + 2 * x + 8));
        v_pack_u_store(d + x, sums);
      }
#endif
      for (; x < out.width; ++x) {
        const int* p = c + 2 * x;
        d[x] = uint8_t((p[-2] + p[2] + 4 * (p[-1] + p[1]) + 6 * p[0] + 128) >> 8);
      }
    }
  });
}

void scharrDerivatives(const cv::Mat& src, cv::Mat& dst, std::vector<int16_t>& rows) {
  const int width = src.cols, height = src.rows;
  if (src.type() != CV_8UC1 || width < 2 || height < 2 || dst.type() != CV_16SC2 || dst.size() != src.size())
    throw std::invalid_argument("scharrDerivatives: 8-bit grey of at least 2x2 into CV_16SC2 of its size");
  const int bands = bandCount(height);
  const size_t per_band = 2 * (size_t(width) + 2);
  rows.resize(per_band * size_t(bands));
  forEachBand(height, bands, [&](int band, int begin, int end) {
    int16_t* across = rows.data() + per_band * size_t(band) + 1;  // [3 10 3] down the column, for dx
    int16_t* along = across + width + 2;                           // [-1 0 1] down the column, for dy
    for (int y = begin; y < end; ++y) {
      const uint8_t* up = src.ptr<uint8_t>(reflect101(y - 1, height));
      const uint8_t* mid = src.ptr<uint8_t>(y);
      const uint8_t* down = src.ptr<uint8_t>(reflect101(y + 1, height));
      for (int x = 0; x < width; ++x) {
        across[x] = int16_t(3 * (up[x] + down[x]) + 10 * mid[x]);
        along[x] = int16_t(down[x] - up[x]);
      }
      across[-1] = across[1], across[width] = across[width - 2];
      along[-1] = along[1], along[width] = along[width - 2];
      int16_t* d = dst.ptr<int16_t>(y);
      for (int x = 0; x < width; ++x) {
        d[2 * x] = int16_t(across[x + 1] - across[x - 1]);
        d[2 * x + 1] = int16_t(3 * (along[x - 1] + along[x + 1]) + 10 * along[x]);
      }
    }
  });
}

void fillBorderReflect101(cv::Mat& view, int border) {
  if (view.type() != CV_8UC1) throw std::invalid_argument("fillBorderReflect101: 8-bit grey");
  checkSurround(view, border);
  const int width = view.cols, height = view.rows;
  for (int y = 0; y < height; ++y) {
    uint8_t* row = view.ptr<uint8_t>(y);
    for (int i = 1; i <= border; ++i) row[-i] = row[i], row[width - 1 + i] = row[width - 1 - i];
  }
  const size_t span = size_t(width + 2 * border);
  for (int i = 1; i <= border; ++i) {
    std::memcpy(rowOf(view, -i) - border, rowOf(view, i) - border, span);
    std::memcpy(rowOf(view, height - 1 + i) - border, rowOf(view, height - 1 - i) - border, span);
  }
}

void fillBorderZero(cv::Mat& view, int border) {
  checkSurround(view, border);
  const size_t pixel = view.elemSize(), side = pixel * size_t(border), span = pixel * size_t(view.cols + 2 * border);
  for (int y = -border; y < view.rows + border; ++y) {
    uint8_t* row = rowOf(view, y);
    if (y < 0 || y >= view.rows) {
      std::memset(row - side, 0, span);
    } else {
      std::memset(row - side, 0, side);
      std::memset(row + pixel * size_t(view.cols), 0, side);
    }
  }
}

}  // namespace diminish
