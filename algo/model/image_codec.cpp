#include "algo/model/image_codec.h"

#include <cstring>
#include <stdexcept>

#include <opencv2/imgcodecs.hpp>

namespace diminish {

std::string_view imageFormatName(ImageFormat format) {
  switch (format) {
    case ImageFormat::Png: return "png";
    case ImageFormat::Jpeg: return "jpeg";
    case ImageFormat::Webp: return "webp";
  }
  return "unknown";
}

std::optional<ImageFormat> imageFormatFromName(std::string_view name) {
  for (ImageFormat f : {ImageFormat::Png, ImageFormat::Jpeg, ImageFormat::Webp})
    if (imageFormatName(f) == name) return f;
  return std::nullopt;
}

bool ImageEncoding::lossless() const {
  return format == ImageFormat::Png || (format == ImageFormat::Webp && level > 100);
}

std::string ImageEncoding::label() const {
  std::string name(imageFormatName(format));
  if (format == ImageFormat::Webp && level > 100) return name + "-lossless";
  return name + "-" + std::to_string(level);
}

ImageEncoding storeImageEncoding() {
  // Lossless (the renderer resamples these pixels and colour ratios divide by them), and level 1
  // encodes in ~15 ms per VGA colour keyframe inside the capture loop, 10-20x faster than PNG-9
  // or lossless WebP, for ~13% more bytes than PNG-9 (`diminish bench codec`; docs/model-format.md).
  return {ImageFormat::Png, 1};
}

std::vector<uint8_t> encodeImage(const cv::Mat& image, const ImageEncoding& encoding) {
  if (image.empty() || image.depth() != CV_8U || (image.channels() != 1 && image.channels() != 3))
    throw std::invalid_argument("encodeImage: expected a non-empty 8-bit grey or BGR image");
  std::vector<int> params;
  const char* extension = ".png";
  switch (encoding.format) {
    case ImageFormat::Png:
      params = {cv::IMWRITE_PNG_COMPRESSION, encoding.level};
      break;
    case ImageFormat::Jpeg:
      extension = ".jpg";
      params = {cv::IMWRITE_JPEG_QUALITY, encoding.level};
      break;
    case ImageFormat::Webp:
      extension = ".webp";
      params = {cv::IMWRITE_WEBP_QUALITY, encoding.level};
      break;
  }
  std::vector<uint8_t> out;
  if (!cv::imencode(extension, image, out, params))
    throw std::runtime_error("encodeImage: OpenCV could not encode " + encoding.label());
  return out;
}

namespace {

uint32_t bigEndian32(const uint8_t* p) { return uint32_t(p[0]) << 24 | uint32_t(p[1]) << 16 | uint32_t(p[2]) << 8 | p[3]; }
uint32_t littleEndian32(const uint8_t* p) { return uint32_t(p[3]) << 24 | uint32_t(p[2]) << 16 | uint32_t(p[1]) << 8 | p[0]; }

Result<EncodedImageHeader> fail(const std::string& message) { return Failure{message}; }

Result<EncodedImageHeader> readPngHeader(const uint8_t* d, size_t size) {
  // Signature, then the IHDR chunk: length, "IHDR", width, height, bit depth, colour type.
  if (size < 26 || std::memcmp(d + 12, "IHDR", 4) != 0) return fail("PNG without an IHDR header");
  const uint32_t width = bigEndian32(d + 16), height = bigEndian32(d + 20);
  if (width == 0 || height == 0 || width > 0x7fffffff || height > 0x7fffffff)
    return fail("PNG header declares an invalid size");
  static constexpr int kChannelsOfColourType[7] = {1, 0, 3, 3, 2, 0, 4};
  const uint8_t colour_type = d[25];
  if (colour_type > 6 || kChannelsOfColourType[colour_type] == 0) return fail("PNG header has an invalid colour type");
  return EncodedImageHeader{ImageFormat::Png, int(width), int(height), kChannelsOfColourType[colour_type]};
}

Result<EncodedImageHeader> readJpegHeader(const uint8_t* d, size_t size) {
  // Walk the marker segments up to the first start-of-frame, which holds the size.
  size_t pos = 2;
  while (pos + 2 <= size) {
    if (d[pos] != 0xFF) return fail("JPEG marker expected");
    const uint8_t marker = d[pos + 1];
    pos += 2;
    if (marker == 0xFF) {  // fill byte: the marker follows
      pos -= 1;
      continue;
    }
    if (marker == 0x01 || (marker >= 0xD0 && marker <= 0xD8)) continue;  // no length field
    if (marker == 0xD9 || marker == 0xDA) return fail("JPEG without a frame header before its data");
    if (pos + 2 > size) break;
    const size_t length = size_t(d[pos]) << 8 | d[pos + 1];
    if (length < 2) return fail("JPEG segment with an invalid length");
    const bool start_of_frame = marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 && marker != 0xCC;
    if (start_of_frame) {
      if (length < 8 || pos + 8 > size) break;
      const int height = d[pos + 3] << 8 | d[pos + 4], width = d[pos + 5] << 8 | d[pos + 6];
      if (width == 0 || height == 0) return fail("JPEG header declares an invalid size");
      return EncodedImageHeader{ImageFormat::Jpeg, width, height, d[pos + 7]};
    }
    pos += length;
  }
  return fail("JPEG ends before its frame header");
}

Result<EncodedImageHeader> readWebpHeader(const uint8_t* d, size_t size) {
  // RIFF container; the first chunk (VP8, VP8L or VP8X) starts at byte 12, its data at 20.
  if (size < 30) return fail("WebP too short for its header");
  const uint8_t* chunk = d + 12;
  const uint8_t* data = d + 20;
  int width = 0, height = 0;
  if (std::memcmp(chunk, "VP8 ", 4) == 0) {
    if (data[3] != 0x9d || data[4] != 0x01 || data[5] != 0x2a) return fail("WebP VP8 frame without its start code");
    width = (data[6] | data[7] << 8) & 0x3fff;
    height = (data[8] | data[9] << 8) & 0x3fff;
  } else if (std::memcmp(chunk, "VP8L", 4) == 0) {
    if (data[0] != 0x2f) return fail("WebP lossless frame without its signature");
    const uint32_t bits = littleEndian32(data + 1);
    width = int(bits & 0x3fff) + 1;
    height = int((bits >> 14) & 0x3fff) + 1;
  } else if (std::memcmp(chunk, "VP8X", 4) == 0) {
    width = int(data[4] | data[5] << 8 | data[6] << 16) + 1;
    height = int(data[7] | data[8] << 8 | data[9] << 16) + 1;
  } else {
    return fail("WebP with an unknown first chunk");
  }
  if (width == 0 || height == 0) return fail("WebP header declares an invalid size");
  return EncodedImageHeader{ImageFormat::Webp, width, height, 0};
}

}  // namespace

Result<EncodedImageHeader> readEncodedImageHeader(const uint8_t* d, size_t size) {
  static constexpr uint8_t kPngSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (size >= 8 && std::memcmp(d, kPngSignature, 8) == 0) return readPngHeader(d, size);
  if (size >= 3 && d[0] == 0xFF && d[1] == 0xD8 && d[2] == 0xFF) return readJpegHeader(d, size);
  if (size >= 12 && std::memcmp(d, "RIFF", 4) == 0 && std::memcmp(d + 8, "WEBP", 4) == 0)
    return readWebpHeader(d, size);
  return fail("not a PNG, JPEG or WebP image");
}

namespace {

// imdecode asks each of OpenCV's decoders in turn whether the bytes are theirs. PNG and JPEG
// claim their first bytes; WebP also parses its header and passes a malformed one on, and with
// "DICM" at byte 128 the bytes reach gdcm, which exhausts memory or abort()s on a malformed
// stream (found by fuzzing). No other decoder can claim bytes that start like these three.
bool mayReachAnotherDecoder(const uint8_t* d, size_t size) {
  const bool png_or_jpeg = size >= 3 && ((d[0] == 0x89 && d[1] == 'P' && d[2] == 'N') || (d[0] == 0xFF && d[1] == 0xD8 && d[2] == 0xFF));
  return !png_or_jpeg && size >= 132 && std::memcmp(d + 128, "DICM", 4) == 0;
}

}  // namespace

bool decodeImage(const uint8_t* data, size_t size, int channels, cv::Mat& out) {
  if (size == 0 || (channels != 1 && channels != 3) || mayReachAnotherDecoder(data, size)) return false;
  const cv::Mat bytes(1, int(size), CV_8U, const_cast<uint8_t*>(data));
  const int flags = (channels == 1 ? cv::IMREAD_GRAYSCALE : cv::IMREAD_COLOR) | cv::IMREAD_IGNORE_ORIENTATION;
  try {
    cv::imdecode(bytes, flags, &out);
  } catch (const cv::Exception&) {
    return false;
  }
  return !out.empty() && out.type() == (channels == 1 ? CV_8UC1 : CV_8UC3);
}

}  // namespace diminish
