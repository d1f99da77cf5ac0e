// The camera buffer conversions (hal/common/pixel_conversion.cpp): format, width, height, stride
// and byte count all come from the input, as a driver (or a hostile replay) could hand them over.
// The first 13 bytes are the parameters, the rest is the buffer.
#include <cstring>
#include <vector>

#include <opencv2/core.hpp>

#include "hal/common/pixel_conversion.h"

namespace {
int32_t readInt(const uint8_t* p) {
  int32_t v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace diminish::hal;
  if (size < 13) return 0;
  static const PixelFormat kFormats[] = {PixelFormat::YUYV,  PixelFormat::UYVY,  PixelFormat::NV12, PixelFormat::GREY,
                                         PixelFormat::RGB24, PixelFormat::BGR24, PixelFormat::MJPEG};
  const PixelFormat format = kFormats[data[0] % 7];
  // Small sizes most of the time (fast, and where the edge cases are), any int32 now and then.
  const bool wide = data[0] & 0x80;
  int width = readInt(data + 1), height = readInt(data + 5), stride = readInt(data + 9);
  if (!wide) {
    width = int(uint32_t(width) % 97) - 2;
    height = int(uint32_t(height) % 67) - 2;
    stride = int(uint32_t(stride) % 400) - 8;
  }
  // The buffer on the heap at exactly its size, so that ASan sees one byte too far.
  const std::vector<uint8_t> buffer(data + 13, data + size);
  static cv::Mat image;
  const diminish::Result<void> converted =
      convertToMat(format, buffer.empty() ? nullptr : buffer.data(), buffer.size(), width, height, stride, image);
  (void)imageBytes(format, width, height, stride);
  (void)minimalStride(format, width);
  if (converted && format != PixelFormat::MJPEG) {
    if (image.cols != width || image.rows != height) __builtin_trap();
    // And back, as an output would.
    static std::vector<uint8_t> packed;
    (void)convertFromMat(image, format, packed);
  }
  return 0;
}
