#include "algo/core/lucas_kanade.h"

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <cstddef>
#include <stdexcept>

#include <opencv2/core/hal/intrin.hpp>

namespace diminish {
namespace {

constexpr int kWeightBits = 14;       // bilinear weights sum to 1 << 14
constexpr int kIntensityBits = 5;     // interpolated intensities keep 5 fractional bits
constexpr float kGradientScale = 1.0f / float(1 << 20);  // Scharr (x32) times intensity (x32) squared

CV_ALWAYS_INLINE int descale(int value, int bits) { return (value + (1 << (bits - 1))) >> bits; }

struct Weights {
  int w00, w01, w10, w11;
};

// The bilinear weights of the fraction of `at`, in 14 bits; `corner` gets its integer part.
CV_ALWAYS_INLINE Weights weightsAt(cv::Point2f at, cv::Point& corner) {
  corner = {int(std::floor(at.x)), int(std::floor(at.y))};
  const float a = at.x - float(corner.x), b = at.y - float(corner.y);
  Weights w;
  w.w00 = cvRound((1.f - a) * (1.f - b) * (1 << kWeightBits));
  w.w01 = cvRound(a * (1.f - b) * (1 << kWeightBits));
  w.w10 = cvRound((1.f - a) * b * (1 << kWeightBits));
  w.w11 = (1 << kWeightBits) - w.w00 - w.w01 - w.w10;
  return w;
}

// Row y of a level, y possibly in its border (cv::Mat::ptr wants y inside the view).
template <typename T>
const T* rowOf(const cv::Mat& level, int y) {
  return reinterpret_cast<const T*>(level.data + std::ptrdiff_t(y) * std::ptrdiff_t(level.step));
}

// One interpolated intensity (5 fractional bits) from the pixel at s and its three neighbours.
CV_ALWAYS_INLINE int interpolate(const uint8_t* s, size_t step, const Weights& w) {
  return descale(s[0] * w.w00 + s[1] * w.w01 + s[step] * w.w10 + s[step + 1] * w.w11, kWeightBits - kIntensityBits);
}

// A window at `corner` (its top-left pixel) reads one pixel past its side: inside the border.
bool windowInside(cv::Point corner, int window, const cv::Mat& image) {
  return corner.x >= -window && corner.y >= -window && corner.x < image.cols - 1 && corner.y < image.rows - 1;
}

#if CV_SIMD128
// Weight pairs (w_left, w_right) in every 32-bit lane, for v_dotprod on zipped neighbours.
CV_ALWAYS_INLINE cv::v_int16x8 weightPairs(int left, int right) {
  return cv::v_reinterpret_as_s16(cv::v_setall_s32(int((uint32_t(right) << 16) | (uint32_t(left) & 0xFFFFu))));
}

// Eight interpolated intensities (5 fractional bits) of row `top` and the row below.
CV_ALWAYS_INLINE cv::v_int16x8 interpolate8(const uint8_t* top, size_t step, const cv::v_int16x8& upper, const cv::v_int16x8& lower) {
  using namespace cv;
  const v_int16x8 a = v_reinterpret_as_s16(v_load_expand(top)), b = v_reinterpret_as_s16(v_load_expand(top + 1));
  const v_int16x8 c = v_reinterpret_as_s16(v_load_expand(top + step)), d = v_reinterpret_as_s16(v_load_expand(top + step + 1));
  v_int16x8 ab0, ab1, cd0, cd1;
  v_zip(a, b, ab0, ab1);
  v_zip(c, d, cd0, cd1);
  const v_int32x4 round = v_setall_s32(1 << (kWeightBits - kIntensityBits - 1));
  const v_int32x4 low = v_shr<kWeightBits - kIntensityBits>(v_dotprod(ab0, upper) + v_dotprod(cd0, lower) + round);
  const v_int32x4 high = v_shr<kWeightBits - kIntensityBits>(v_dotprod(ab1, upper) + v_dotprod(cd1, lower) + round);
  return v_pack(low, high);
}

// Four pixels' interpolated (dx, dy) of derivative row `top` (pairs) and the row below.
CV_ALWAYS_INLINE cv::v_int16x8 interpolateDerivatives4(const int16_t* top, size_t step, const cv::v_int16x8& upper,
                                      const cv::v_int16x8& lower) {
  using namespace cv;
  const v_int16x8 a = v_load(top), b = v_load(top + 2), c = v_load(top + step), d = v_load(top + step + 2);
  v_int16x8 ab0, ab1, cd0, cd1;
  v_zip(a, b, ab0, ab1);  // dx of a and b, dy of a and b, next pixel ...
  v_zip(c, d, cd0, cd1);
  const v_int32x4 round = v_setall_s32(1 << (kWeightBits - 1));
  const v_int32x4 low = v_shr<kWeightBits>(v_dotprod(ab0, upper) + v_dotprod(cd0, lower) + round);
  const v_int32x4 high = v_shr<kWeightBits>(v_dotprod(ab1, upper) + v_dotprod(cd1, lower) + round);
  return v_pack(low, high);
}

// A row's last side % 8 pixels, done as one more vector of eight that ends at the row's end and
// overlaps the ones before it, masked to the lanes not summed yet. One pixel left (a 17 px window)
// stays scalar: a vector costs more than that.
struct RowTail {
  int start;                // the first pixel of the last vector; == side: no tail vector
  cv::v_int16x8 pixels;     // the mask per pixel lane
  cv::v_int16x8 pairs[2];   // per (dx, dy) lane pair: pixels start .. start + 3, start + 4 .. + 7
};

CV_ALWAYS_INLINE RowTail rowTail(int side) {
  const int rest = side % 8;
  alignas(16) int16_t pixels[8], pairs[16];
  for (int i = 0; i < 8; ++i) pixels[i] = int16_t(i >= 8 - rest ? -1 : 0);
  for (int i = 0; i < 16; ++i) pairs[i] = pixels[i / 2];
  return {rest >= 2 && side >= 8 ? side - 8 : side, cv::v_load(pixels), {cv::v_load(pairs), cv::v_load(pairs + 8)}};
}

// Eight pixels of the previous image from `src` and their derivatives from `dsrc`, stored to
// `out` and `dout`; their gradients, masked, summed into `squares` and `crosses`.
CV_ALWAYS_INLINE void sampleEight(const uint8_t* src, size_t step, const int16_t* dsrc, size_t dstep,
                                  const cv::v_int16x8& upper, const cv::v_int16x8& lower, int16_t* out, int16_t* dout,
                                  const cv::v_int16x8* masks, cv::v_float32x4& squares, cv::v_float32x4& crosses) {
  cv::v_store(out, interpolate8(src, step, upper, lower));
  for (int half = 0; half < 2; ++half) {
    cv::v_int16x8 d = interpolateDerivatives4(dsrc + 8 * half, dstep, upper, lower);
    cv::v_store(dout + 8 * half, d);
    if (masks) d = d & masks[half];
    cv::v_int32x4 lo, hi;
    cv::v_expand(d, lo, hi);
    for (const cv::v_int32x4& pair : {lo, hi}) {
      const cv::v_float32x4 f = cv::v_cvt_f32(pair);                 // dx0 dy0 dx1 dy1
      squares = cv::v_muladd(f, f, squares);                          // dx^2 in lanes 0, 2; dy^2 in 1, 3
      crosses = cv::v_muladd(f, cv::v_rotate_right<1>(f), crosses);  // dx dy in lanes 0, 2
    }
  }
}

// Eight pixels' (J - I) times (dx, dy), masked, into `sums` (b1 in lanes 0, 2; b2 in 1, 3).
CV_ALWAYS_INLINE void mismatchEight(const uint8_t* src, size_t step, const int16_t* in, const int16_t* din,
                                    const cv::v_int16x8& upper, const cv::v_int16x8& lower, const cv::v_int16x8& mask,
                                    cv::v_float32x4& sums) {
  const cv::v_int16x8 difference = (interpolate8(src, step, upper, lower) - cv::v_load(in)) & mask;
  // Pixel k paired with pixel k + 4, so that one v_dotprod sums two pixels' products exactly in 32
  // bits: (d0 dx0 + d4 dx4, d0 dy0 + d4 dy4, d1 dx1 + d5 dx5, ...), as calcOpticalFlowPyrLK does.
  cv::v_int16x8 twice0, twice1, paired0, paired1, gradients0, gradients1;
  cv::v_zip(difference, difference, twice0, twice1);                    // d0 d0 d1 d1 ... | d4 d4 ...
  cv::v_zip(twice0, twice1, paired0, paired1);                          // d0 d4 d0 d4 d1 d5 d1 d5 | ...
  cv::v_zip(cv::v_load(din), cv::v_load(din + 8), gradients0, gradients1);  // dx0 dx4 dy0 dy4 ...
  sums += cv::v_cvt_f32(cv::v_dotprod(paired0, gradients0)) + cv::v_cvt_f32(cv::v_dotprod(paired1, gradients1));
}

// Eight pixels' |J - I|, masked, as 32-bit sums.
CV_ALWAYS_INLINE cv::v_uint32x4 absoluteEight(const uint8_t* src, size_t step, const int16_t* in,
                                              const cv::v_int16x8& upper, const cv::v_int16x8& lower,
                                              const cv::v_int16x8& mask) {
  cv::v_uint32x4 low, high;
  cv::v_expand(cv::v_abs((interpolate8(src, step, upper, lower) - cv::v_load(in)) & mask), low, high);
  return low + high;
}
#endif

// The previous image and its derivatives over the window at `corner`, into `window` and
// `derivatives`; returns the gradient matrix (A11, A12, A22), unscaled.
cv::Vec3f sampleWindow(const cv::Mat& image, const cv::Mat& gradients, cv::Point corner, const Weights& w, int side,
                       int16_t* window, int16_t* derivatives) {
  const size_t step = image.step, dstep = gradients.step / sizeof(int16_t);
  float a11 = 0, a12 = 0, a22 = 0;
#if CV_SIMD128
  const cv::v_int16x8 upper = weightPairs(w.w00, w.w01), lower = weightPairs(w.w10, w.w11);
  cv::v_float32x4 squares = cv::v_setzero_f32(), crosses = cv::v_setzero_f32();
  const RowTail tail = rowTail(side);
#endif
  for (int y = 0; y < side; ++y) {
    const uint8_t* src = rowOf<uint8_t>(image, corner.y + y) + corner.x;
    const int16_t* dsrc = rowOf<int16_t>(gradients, corner.y + y) + 2 * corner.x;
    int16_t* out = window + y * side;
    int16_t* dout = derivatives + 2 * y * side;
    int x = 0;
#if CV_SIMD128
    for (; x + 8 <= side; x += 8)
      sampleEight(src + x, step, dsrc + 2 * x, dstep, upper, lower, out + x, dout + 2 * x, nullptr, squares, crosses);
    if (tail.start < side) {
      const int t = tail.start;
      sampleEight(src + t, step, dsrc + 2 * t, dstep, upper, lower, out + t, dout + 2 * t, tail.pairs, squares, crosses);
      continue;
    }
#endif
    for (; x < side; ++x) {
      const uint8_t* s = src + x;
      const int16_t* d = dsrc + 2 * x;
      out[x] = int16_t(interpolate(s, step, w));
      const int dx = descale(d[0] * w.w00 + d[2] * w.w01 + d[dstep] * w.w10 + d[dstep + 2] * w.w11, kWeightBits);
      const int dy = descale(d[1] * w.w00 + d[3] * w.w01 + d[dstep + 1] * w.w10 + d[dstep + 3] * w.w11, kWeightBits);
      dout[2 * x] = int16_t(dx), dout[2 * x + 1] = int16_t(dy);
      a11 += float(dx * dx), a12 += float(dx * dy), a22 += float(dy * dy);
    }
  }
#if CV_SIMD128
  float s[4], c[4];
  cv::v_store(s, squares);
  cv::v_store(c, crosses);
  a11 += s[0] + s[2], a22 += s[1] + s[3], a12 += c[0] + c[2];
#endif
  return {a11, a12, a22};
}

// Sum over the window of (J - I) times (dx, dy), unscaled: J interpolated at `corner`.
cv::Vec2f mismatch(const cv::Mat& image, cv::Point corner, const Weights& w, int side, const int16_t* window,
                   const int16_t* derivatives) {
  const size_t step = image.step;
  float b1 = 0, b2 = 0;
#if CV_SIMD128
  const cv::v_int16x8 upper = weightPairs(w.w00, w.w01), lower = weightPairs(w.w10, w.w11);
  const cv::v_int16x8 all = cv::v_setall_s16(-1);
  cv::v_float32x4 sums = cv::v_setzero_f32();
  const RowTail tail = rowTail(side);
#endif
  for (int y = 0; y < side; ++y) {
    const uint8_t* src = rowOf<uint8_t>(image, corner.y + y) + corner.x;
    const int16_t* in = window + y * side;
    const int16_t* din = derivatives + 2 * y * side;
    int x = 0;
#if CV_SIMD128
    for (; x + 8 <= side; x += 8) mismatchEight(src + x, step, in + x, din + 2 * x, upper, lower, all, sums);
    if (tail.start < side) {
      const int t = tail.start;
      mismatchEight(src + t, step, in + t, din + 2 * t, upper, lower, tail.pixels, sums);
      continue;
    }
#endif
    for (; x < side; ++x) {
      const int difference = interpolate(src + x, step, w) - in[x];
      b1 += float(difference * din[2 * x]), b2 += float(difference * din[2 * x + 1]);
    }
  }
#if CV_SIMD128
  float s[4];
  cv::v_store(s, sums);
  b1 += s[0] + s[2], b2 += s[1] + s[3];
#endif
  return {b1, b2};
}

// Sum over the window of |J - I|, J interpolated at `corner`.
float absoluteMismatch(const cv::Mat& image, cv::Point corner, const Weights& w, int side, const int16_t* window) {
  const size_t step = image.step;
  int64_t sum = 0;
#if CV_SIMD128
  const cv::v_int16x8 upper = weightPairs(w.w00, w.w01), lower = weightPairs(w.w10, w.w11);
  const cv::v_int16x8 all = cv::v_setall_s16(-1);
  cv::v_uint32x4 sums = cv::v_setzero_u32();  // |difference| < 2^14, a few hundred of them: no overflow
  const RowTail tail = rowTail(side);
#endif
  for (int y = 0; y < side; ++y) {
    const uint8_t* src = rowOf<uint8_t>(image, corner.y + y) + corner.x;
    const int16_t* in = window + y * side;
    int x = 0;
#if CV_SIMD128
    for (; x + 8 <= side; x += 8) sums += absoluteEight(src + x, step, in + x, upper, lower, all);
    if (tail.start < side) {
      sums += absoluteEight(src + tail.start, step, in + tail.start, upper, lower, tail.pixels);
      continue;
    }
#endif
    for (; x < side; ++x) sum += std::abs(interpolate(src + x, step, w) - in[x]);
  }
#if CV_SIMD128
  sum += cv::v_reduce_sum(sums);
#endif
  return float(sum);
}

void checkPyramid(const std::vector<cv::Mat>& pyramid, int window) {
  if (pyramid.size() < 2 || pyramid.size() % 2) throw std::invalid_argument("LucasKanade: a pyramid with derivatives");
  for (size_t i = 0; i < pyramid.size(); ++i) {
    const cv::Mat& level = pyramid[i];
    if (level.type() != (i % 2 ? CV_16SC2 : CV_8UC1)) throw std::invalid_argument("LucasKanade: 8-bit levels, CV_16SC2 derivatives");
    cv::Size whole;
    cv::Point offset;
    level.locateROI(whole, offset);
    if (offset.x < window || offset.y < window || offset.x + level.cols + window > whole.width ||
        offset.y + level.rows + window > whole.height)
      throw std::invalid_argument("LucasKanade: every level needs a border of the window around it");
  }
}

}  // namespace

void LucasKanade::track(const std::vector<cv::Mat>& previous, const std::vector<cv::Mat>& next, int levels,
                        const cv::Point2f* from, cv::Point2f* to, uint8_t* status, float* error, size_t count) {
  const int side = options_.window;
  if (side < 3 || side % 2 == 0) throw std::invalid_argument("LucasKanade: an odd window of 3 or more");
  checkPyramid(previous, side);
  checkPyramid(next, side);
  const int top = std::min({levels, int(previous.size() / 2) - 1, int(next.size() / 2) - 1});
  window_.resize(size_t(side) * side);
  derivatives_.resize(2 * size_t(side) * side);
  const cv::Point2f half((side - 1) * 0.5f, (side - 1) * 0.5f);
  const float area = float(side * side);
  const double epsilon2 = options_.epsilon * options_.epsilon;
  std::fill(status, status + count, uint8_t(1));
  for (int level = top; level >= 0; --level) {
    const cv::Mat& image = previous[2 * size_t(level)];
    const cv::Mat& gradients = previous[2 * size_t(level) + 1];
    const cv::Mat& target = next[2 * size_t(level)];
    const float scale = 1.0f / float(1 << level);
    for (size_t i = 0; i < count; ++i) {
      const cv::Point2f start = from[i] * scale;
      cv::Point2f at = level == top ? to[i] * scale : to[i] * 2.0f;  // the guess, or the level above's result
      to[i] = at;
      cv::Point corner;
      const Weights w = weightsAt(start - half, corner);
      if (!windowInside(corner, side, image)) {
        if (level == 0) status[i] = 0, error[i] = 0;
        continue;
      }
      const cv::Vec3f a = sampleWindow(image, gradients, corner, w, side, window_.data(), derivatives_.data()) * kGradientScale;
      const float determinant = a[0] * a[2] - a[1] * a[1];
      const float min_eigen = (a[2] + a[0] - std::sqrt((a[0] - a[2]) * (a[0] - a[2]) + 4.f * a[1] * a[1])) / (2 * area);
      if (min_eigen < float(options_.min_eigen) || determinant < FLT_EPSILON) {
        if (level == 0) status[i] = 0;
        continue;
      }
      const float inverse = 1.0f / determinant;
      at -= half;
      cv::Point2f previous_step(0, 0);
      for (int iteration = 0; iteration < options_.max_iterations; ++iteration) {
        cv::Point next_corner;
        const Weights v = weightsAt(at, next_corner);
        if (!windowInside(next_corner, side, target)) {
          if (level == 0) status[i] = 0;
          break;
        }
        const cv::Vec2f b = mismatch(target, next_corner, v, side, window_.data(), derivatives_.data()) * kGradientScale;
        const cv::Point2f step((a[1] * b[1] - a[2] * b[0]) * inverse, (a[1] * b[0] - a[0] * b[1]) * inverse);
        at += step;
        to[i] = at + half;
        if (double(step.x) * step.x + double(step.y) * step.y <= epsilon2) break;
        // Oscillating between two positions: take the middle.
        if (iteration > 0 && std::fabs(step.x + previous_step.x) < 0.01f && std::fabs(step.y + previous_step.y) < 0.01f) {
          to[i] -= step * 0.5f;
          break;
        }
        previous_step = step;
      }
      if (level == 0 && status[i]) {
        cv::Point end_corner;
        const Weights v = weightsAt(to[i] - half, end_corner);
        if (!windowInside(end_corner, side, target)) {
          status[i] = 0;
          continue;
        }
        error[i] = absoluteMismatch(target, end_corner, v, side, window_.data()) / (32.0f * area);
      }
    }
  }
}

}  // namespace diminish
