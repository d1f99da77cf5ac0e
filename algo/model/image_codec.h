// Keyframe image encodings: encode, read the size an encoded image declares without decoding it,
// and decode. The model store records the format name with every keyframe, so a model keeps
// reading when the store's choice changes (docs/model-format.md says why PNG was chosen).
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <opencv2/core.hpp>

#include "algo/core/result.h"

namespace diminish {

enum class ImageFormat { Png, Jpeg, Webp };

// The name stored with a keyframe: "png", "jpeg", "webp".
std::string_view imageFormatName(ImageFormat format);
std::optional<ImageFormat> imageFormatFromName(std::string_view name);

// One way of encoding: PNG `level` is the zlib compression level (0..9); JPEG and WebP `level`
// is the quality (1..100), and WebP level 101 is lossless (OpenCV's convention).
struct ImageEncoding {
  ImageFormat format = ImageFormat::Png;
  int level = 1;

  bool lossless() const;
  std::string label() const;  // "png-1", "jpeg-95", "webp-lossless": for tables and messages
};

// What the model store writes for every new keyframe.
ImageEncoding storeImageEncoding();

// Encodes an 8-bit grey or BGR image. Throws std::invalid_argument for another type.
std::vector<uint8_t> encodeImage(const cv::Mat& image, const ImageEncoding& encoding);

struct EncodedImageHeader {
  ImageFormat format = ImageFormat::Png;
  int width = 0;
  int height = 0;
  int channels = 0;  // as stored: 1 grey, 3 colour, 2/4 with alpha; 0 when the header does not say (WebP)
};

// Reads the format and size from an encoded image's own header, touching nothing else, so a
// size can be checked against a limit before a decoder allocates for it. A failure says why when
// the bytes are not a PNG, JPEG or WebP header this code understands.
Result<EncodedImageHeader> readEncodedImageHeader(const uint8_t* data, size_t size);

// Decodes into `out` as CV_8UC1 (channels 1) or CV_8UC3 BGR (channels 3), reusing `out`'s
// buffer when it has the right size. False when the bytes do not decode, and for bytes that
// OpenCV would hand to a decoder other than PNG, JPEG or WebP (see decodeImage).
bool decodeImage(const uint8_t* data, size_t size, int channels, cv::Mat& out);

}  // namespace diminish
