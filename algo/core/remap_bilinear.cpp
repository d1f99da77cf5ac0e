#include "algo/core/remap_bilinear.h"

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <stdexcept>

#include <opencv2/core/hal/intrin.hpp>
#include <opencv2/core/utility.hpp>

namespace diminish {
namespace {

struct Job {
  const cv::Mat *src, *map1, *map2;
  cv::Mat* dst;
};

// The weight pairs of each of the 1024 fractions, (w00, w01) and (w10, w11) in 16 bits each.
struct WeightTable {
  uint32_t top[1024], bottom[1024];
  WeightTable() {
    for (int f = 0; f < 1024; ++f) {
      const int fx = f & 31, fy = f >> 5;
      const int w01 = fx * (32 - fy), w10 = (32 - fx) * fy, w11 = fx * fy, w00 = 1024 - w01 - w10 - w11;
      top[f] = uint32_t(w00) | (uint32_t(w01) << 16);
      bottom[f] = uint32_t(w10) | (uint32_t(w11) << 16);
    }
  }
};
const WeightTable kWeights;

#if CV_SIMD128
// One pixel of 3 or 4 channels from its four taps (top-left at p, bottom-left at q), with
// OpenCV's universal intrinsics (SSE2, NEON): the 8 bytes from each tap row, each channel's two
// taps side by side, multiplied and summed in pairs. Reads 8 bytes from p and from q.
template <int kChannels>
inline void bilinearPixel(const uint8_t* p, const uint8_t* q, int fraction, uint8_t* out) {
  const cv::v_int16x8 top = cv::v_reinterpret_as_s16(cv::v_load_expand(p));
  const cv::v_int16x8 bottom = cv::v_reinterpret_as_s16(cv::v_load_expand(q));
  cv::v_int16x8 top_pairs, bottom_pairs, unused;
  cv::v_zip(top, cv::v_rotate_right<kChannels>(top), top_pairs, unused);  // p0 p3, p1 p4, p2 p5, ..
  cv::v_zip(bottom, cv::v_rotate_right<kChannels>(bottom), bottom_pairs, unused);
  const cv::v_int16x8 top_weights = cv::v_reinterpret_as_s16(cv::v_setall_u32(kWeights.top[fraction]));
  const cv::v_int16x8 bottom_weights = cv::v_reinterpret_as_s16(cv::v_setall_u32(kWeights.bottom[fraction]));
  const cv::v_int32x4 sum = cv::v_shr<10>(cv::v_dotprod(top_pairs, top_weights) + cv::v_dotprod(bottom_pairs, bottom_weights) +
                                          cv::v_setall_s32(512));
  const cv::v_int16x8 words = cv::v_pack(sum, sum);
  const uint32_t bytes = cv::v_reinterpret_as_u32(cv::v_pack_u(words, words)).get0();
  std::memcpy(out, &bytes, kChannels);
}
#endif

// Rows [begin, end) of the output. With 5-bit fractions the weights (32 - fx)(32 - fy) ... sum
// to 1024 exactly: cv::remap's 15-bit ones are these times 32, so (sum + 512) >> 10 is its result.
template <int kChannels>
void remapRows(const Job& job, int begin, int end) {
  const cv::Mat& src = *job.src;
  const int width = src.cols, height = src.rows;
  const size_t step = src.step;
  for (int y = begin; y < end; ++y) {
    const int16_t* position = job.map1->ptr<int16_t>(y);
    const uint16_t* fraction = job.map2->ptr<uint16_t>(y);
    uint8_t* out = job.dst->ptr<uint8_t>(y);
    for (int x = 0; x < job.dst->cols; ++x, out += kChannels) {
      const int sx = position[2 * x], sy = position[2 * x + 1];
#if CV_SIMD128
      // 8 bytes from each tap row stay inside it: 3 pixels' worth at 3 channels, 2 at 4.
      if constexpr (kChannels >= 3) {
        if (unsigned(sx) < unsigned(width - (kChannels == 3 ? 2 : 1)) && unsigned(sy) < unsigned(height - 1)) {
          const uint8_t* p = src.data + size_t(sy) * step + size_t(sx) * kChannels;
          bilinearPixel<kChannels>(p, p + step, fraction[x] & 1023, out);
          continue;
        }
      }
#endif
      const uint32_t top = kWeights.top[fraction[x] & 1023], bottom = kWeights.bottom[fraction[x] & 1023];
      const int w00 = int(top & 0xFFFF), w01 = int(top >> 16), w10 = int(bottom & 0xFFFF), w11 = int(bottom >> 16);
      if (unsigned(sx) < unsigned(width - 1) && unsigned(sy) < unsigned(height - 1)) {
        const uint8_t* p = src.data + size_t(sy) * step + size_t(sx) * kChannels;
        const uint8_t* q = p + step;
        for (int c = 0; c < kChannels; ++c)
          out[c] = uint8_t((p[c] * w00 + p[c + kChannels] * w01 + q[c] * w10 + q[c + kChannels] * w11 + 512) >> 10);
        continue;
      }
      if (sx < -1 || sy < -1 || sx >= width || sy >= height) {  // wholly outside: the border's 0
        for (int c = 0; c < kChannels; ++c) out[c] = 0;
        continue;
      }
      // At the edge: the taps outside the image are 0.
      const auto tap = [&](int tx, int ty, int c) {
        return tx >= 0 && ty >= 0 && tx < width && ty < height ? int(src.data[size_t(ty) * step + size_t(tx) * kChannels + c]) : 0;
      };
      for (int c = 0; c < kChannels; ++c)
        out[c] = uint8_t((tap(sx, sy, c) * w00 + tap(sx + 1, sy, c) * w01 + tap(sx, sy + 1, c) * w10 +
                          tap(sx + 1, sy + 1, c) * w11 + 512) >> 10);
    }
  }
}

}  // namespace

void remapBilinear(const cv::Mat& src, cv::Mat& dst, const cv::Mat& map1, const cv::Mat& map2) {
  const int channels = src.channels();
  if (src.depth() != CV_8U || channels < 1 || channels > 4 || map1.type() != CV_16SC2 || map2.type() != CV_16UC1 ||
      map1.size() != map2.size() || src.empty())
    throw std::invalid_argument("remapBilinear: an 8-bit image of 1 to 4 channels and CV_16SC2 + CV_16UC1 maps of one size");
  if (src.data == dst.data) throw std::invalid_argument("remapBilinear: src and dst overlap");
  dst.create(map1.size(), src.type());
  const Job job{&src, &map1, &map2, &dst};
  const Job* j = &job;  // one pointer captured: std::function keeps the lambda in place, no heap
  const int rows = dst.rows, bands = std::max(1, cv::getNumThreads()) * 4;
  cv::parallel_for_(
      cv::Range(0, rows),
      [j, channels](const cv::Range& range) {
        switch (channels) {
          case 1: remapRows<1>(*j, range.start, range.end); break;
          case 2: remapRows<2>(*j, range.start, range.end); break;
          case 3: remapRows<3>(*j, range.start, range.end); break;
          default: remapRows<4>(*j, range.start, range.end); break;
        }
      },
      double(bands));
}

}  // namespace diminish
