// The keyframe image decode path (algo/model/image_codec.cpp) as the model store runs it: the
// header read first, the size checked against a limit, then the decoder (OpenCV's libpng /
// libjpeg / libwebp), grey and colour.
#include <opencv2/core.hpp>

#include "algo/model/image_codec.h"

// The store refuses keyframes larger than [store] max_image_* (8192 by default); the fuzzer uses
// a smaller bound so that each input stays fast. The check itself is the same.
constexpr int kMaxSide = 2048;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const diminish::Result<diminish::EncodedImageHeader> header = diminish::readEncodedImageHeader(data, size);
  if (!header) return 0;
  if (header->width <= 0 || header->height <= 0 || header->width > kMaxSide || header->height > kMaxSide) return 0;
  static cv::Mat image;  // reused, as the store's decode reuses its buffers
  for (int channels : {1, 3}) {
    if (header->channels != 0 && header->channels != channels) continue;
    if (diminish::decodeImage(data, size, channels, image)) {
      // What decoded is an 8-bit image of the kind asked for.
      if (image.depth() != CV_8U || image.channels() != channels) __builtin_trap();
    }
  }
  return 0;
}
