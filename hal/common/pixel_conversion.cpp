#include "hal/common/pixel_conversion.h"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <limits>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "algo/model/image_codec.h"

namespace diminish::hal {

namespace {

struct FormatInfo {
  PixelFormat format;
  uint32_t code;
  const char* name;
};

constexpr FormatInfo kFormats[] = {
    {PixelFormat::YUYV, fourcc('Y', 'U', 'Y', 'V'), "YUYV"},  {PixelFormat::UYVY, fourcc('U', 'Y', 'V', 'Y'), "UYVY"},
    {PixelFormat::NV12, fourcc('N', 'V', '1', '2'), "NV12"},  {PixelFormat::GREY, fourcc('G', 'R', 'E', 'Y'), "GREY"},
    {PixelFormat::RGB24, fourcc('R', 'G', 'B', '3'), "RGB24"}, {PixelFormat::BGR24, fourcc('B', 'G', 'R', '3'), "BGR24"},
    {PixelFormat::MJPEG, fourcc('M', 'J', 'P', 'G'), "MJPEG"},
};

// BT.601 limited range, the inverse of what OpenCV's YUV2BGR conversions read.
inline uint8_t lumaOf(int b, int g, int r) { return uint8_t(((66 * r + 129 * g + 25 * b + 128) >> 8) + 16); }
inline uint8_t cbOf(int b, int g, int r) { return uint8_t(((-38 * r - 74 * g + 112 * b + 128) >> 8) + 128); }
inline uint8_t crOf(int b, int g, int r) { return uint8_t(((112 * r - 94 * g - 18 * b + 128) >> 8) + 128); }

// Reads pixel x of a BGR or grey row as b, g, r.
inline void bgrAt(const uint8_t* row, int channels, int x, int& b, int& g, int& r) {
  if (channels == 1) {
    b = g = r = row[x];
  } else {
    b = row[3 * x];
    g = row[3 * x + 1];
    r = row[3 * x + 2];
  }
}

// YUYV (y_first) or UYVY: two pixels share one Cb and one Cr, averaged over the pair.
void packYuv422(const cv::Mat& image, bool y_first, uint8_t* out) {
  const int channels = image.channels();
  for (int y = 0; y < image.rows; ++y) {
    const uint8_t* row = image.ptr<uint8_t>(y);
    uint8_t* o = out + size_t(y) * image.cols * 2;
    for (int x = 0; x < image.cols; x += 2) {
      int b0, g0, r0, b1, g1, r1;
      bgrAt(row, channels, x, b0, g0, r0);
      if (x + 1 < image.cols)
        bgrAt(row, channels, x + 1, b1, g1, r1);
      else
        b1 = b0, g1 = g0, r1 = r0;
      const int b = (b0 + b1 + 1) / 2, g = (g0 + g1 + 1) / 2, r = (r0 + r1 + 1) / 2;
      const uint8_t y0 = lumaOf(b0, g0, r0), y1 = lumaOf(b1, g1, r1), cb = cbOf(b, g, r), cr = crOf(b, g, r);
      if (y_first) {
        o[0] = y0, o[1] = cb, o[2] = y1, o[3] = cr;
      } else {
        o[0] = cb, o[1] = y0, o[2] = cr, o[3] = y1;
      }
      o += 4;
    }
  }
}

// NV12: full-resolution luma plane, then interleaved Cb Cr at half resolution (2x2 averages).
void packNv12(const cv::Mat& image, uint8_t* out) {
  const int channels = image.channels(), w = image.cols, h = image.rows;
  for (int y = 0; y < h; ++y) {
    const uint8_t* row = image.ptr<uint8_t>(y);
    uint8_t* o = out + size_t(y) * w;
    for (int x = 0; x < w; ++x) {
      int b, g, r;
      bgrAt(row, channels, x, b, g, r);
      o[x] = lumaOf(b, g, r);
    }
  }
  uint8_t* chroma = out + size_t(w) * h;
  for (int y = 0; y < h; y += 2) {
    const uint8_t* row0 = image.ptr<uint8_t>(y);
    const uint8_t* row1 = image.ptr<uint8_t>(std::min(y + 1, h - 1));
    uint8_t* o = chroma + size_t(y / 2) * w;
    for (int x = 0; x < w; x += 2) {
      int sb = 0, sg = 0, sr = 0;
      for (const uint8_t* row : {row0, row1})
        for (int dx = 0; dx < 2; ++dx) {
          int b, g, r;
          bgrAt(row, channels, std::min(x + dx, w - 1), b, g, r);
          sb += b, sg += g, sr += r;
        }
      const int b = (sb + 2) / 4, g = (sg + 2) / 4, r = (sr + 2) / 4;
      o[x] = cbOf(b, g, r);
      o[x + 1] = crOf(b, g, r);
    }
  }
}

}  // namespace

uint32_t fourccOf(PixelFormat format) {
  for (const auto& f : kFormats)
    if (f.format == format) return f.code;
  return 0;
}

std::optional<PixelFormat> pixelFormatFromFourcc(uint32_t code) {
  for (const auto& f : kFormats)
    if (f.code == code) return f.format;
  if (code == fourcc('J', 'P', 'E', 'G')) return PixelFormat::MJPEG;  // some drivers say JPEG for the same thing
  return std::nullopt;
}

std::optional<PixelFormat> pixelFormatFromName(std::string_view name) {
  std::string upper(name);
  std::transform(upper.begin(), upper.end(), upper.begin(), [](unsigned char c) { return std::toupper(c); });
  if (upper == "RGB3") return PixelFormat::RGB24;
  if (upper == "BGR3") return PixelFormat::BGR24;
  if (upper == "MJPG" || upper == "JPEG") return PixelFormat::MJPEG;
  for (const auto& f : kFormats)
    if (upper == f.name) return f.format;
  return std::nullopt;
}

const char* toString(PixelFormat format) {
  for (const auto& f : kFormats)
    if (f.format == format) return f.name;
  return "unknown";
}

std::string fourccToString(uint32_t code) {
  std::string s;
  for (int k = 0; k < 4; ++k) {
    const char c = char((code >> (8 * k)) & 0xff);
    if (!std::isprint(static_cast<unsigned char>(c))) {
      char hex[16];
      std::snprintf(hex, sizeof hex, "0x%08x", code);
      return hex;
    }
    s += c;
  }
  return s;
}

const std::vector<PixelFormat>& capturePreference() {
  static const std::vector<PixelFormat> order = {PixelFormat::YUYV,  PixelFormat::UYVY, PixelFormat::NV12,
                                                 PixelFormat::BGR24, PixelFormat::RGB24, PixelFormat::MJPEG,
                                                 PixelFormat::GREY};
  return order;
}

int minimalStride(PixelFormat format, int width) {
  if (width < 0) return -1;
  int64_t bytes = 0;  // in 64 bits: a width from a driver or a file may be anything
  switch (format) {
    case PixelFormat::YUYV:
    case PixelFormat::UYVY: bytes = int64_t(width) * 2; break;
    case PixelFormat::NV12:
    case PixelFormat::GREY: bytes = width; break;
    case PixelFormat::RGB24:
    case PixelFormat::BGR24: bytes = int64_t(width) * 3; break;
    case PixelFormat::MJPEG: return 0;
  }
  return bytes > std::numeric_limits<int>::max() ? -1 : int(bytes);
}

size_t imageBytes(PixelFormat format, int width, int height, int stride) {
  if (format == PixelFormat::MJPEG || stride <= 0 || height <= 0) return 0;
  const size_t luma = size_t(stride) * size_t(height);
  return format == PixelFormat::NV12 ? luma + size_t(stride) * ((size_t(height) + 1) / 2) : luma;
}

Result<void> convertToMat(PixelFormat format, const uint8_t* data, size_t size, int width, int height, int stride,
                          cv::Mat& out) {
  if (width <= 0 || height <= 0) return Failure{"image size " + std::to_string(width) + "x" + std::to_string(height)};
  if (format == PixelFormat::MJPEG) {
    // A JPEG starts with SOI and a marker (FF D8 FF): what OpenCV's JPEG decoder looks for. Without
    // the third byte, imdecode would hand the buffer to whichever other decoder claims it (a DICOM
    // signature at byte 128 reached gdcm, which abort()s on a short stream: found by fuzzing).
    if (size < 4 || data[0] != 0xff || data[1] != 0xd8 || data[2] != 0xff) {
      return Failure{"MJPEG buffer of " + std::to_string(size) + " bytes holds no JPEG image"};
    }
    // The frame's own header says how much the decoder will allocate: a frame that declares a
    // size other than the one negotiated is refused before it can ask for gigabytes.
    const Result<EncodedImageHeader> header = readEncodedImageHeader(data, size);
    if (!header) return Failure{"MJPEG frame: " + header.error()};
    if (header->width != width || header->height != height) {
      return Failure{"MJPEG frame declares " + std::to_string(header->width) + "x" + std::to_string(header->height) +
                     ", not the negotiated " + std::to_string(width) + "x" + std::to_string(height)};
    }
    try {
      // imdecode wants a Mat; the wrapper owns nothing.
      const cv::Mat encoded(1, int(size), CV_8UC1, const_cast<uint8_t*>(data));
      cv::imdecode(encoded, cv::IMREAD_COLOR, &out);
    } catch (const cv::Exception& e) {
      return Failure{std::string("MJPEG decode failed: ") + e.what()};
    }
    if (out.empty() || out.cols != width || out.rows != height) {
      return Failure{"MJPEG frame did not decode to " + std::to_string(width) + "x" + std::to_string(height)};
    }
    return {};
  }
  const int minimal_stride = minimalStride(format, width);
  if (minimal_stride < 0) {
    return Failure{std::string(toString(format)) + " width " + std::to_string(width) + " is too large for a line"};
  }
  if (stride < minimal_stride) {
    return Failure{std::string(toString(format)) + " stride " + std::to_string(stride) + " is shorter than a line"};
  }
  if ((format == PixelFormat::YUYV || format == PixelFormat::UYVY || format == PixelFormat::NV12) && (width % 2)) {
    return Failure{std::string(toString(format)) + " needs an even width, got " + std::to_string(width)};
  }
  if (format == PixelFormat::NV12 && (height % 2)) {
    return Failure{"NV12 needs an even height, got " + std::to_string(height)};
  }
  // The last line need not be padded to the stride.
  const size_t needed = imageBytes(format, width, height, stride) - size_t(stride - minimal_stride);
  if (size < needed) {
    return Failure{std::string(toString(format)) + " buffer of " + std::to_string(size) + " bytes, " +
                   std::to_string(needed) + " needed for " + std::to_string(width) + "x" + std::to_string(height)};
  }
  uint8_t* p = const_cast<uint8_t*>(data);  // read only: the wrappers below are sources
  switch (format) {
    case PixelFormat::YUYV: cv::cvtColor(cv::Mat(height, width, CV_8UC2, p, stride), out, cv::COLOR_YUV2BGR_YUYV); break;
    case PixelFormat::UYVY: cv::cvtColor(cv::Mat(height, width, CV_8UC2, p, stride), out, cv::COLOR_YUV2BGR_UYVY); break;
    case PixelFormat::NV12:
      cv::cvtColor(cv::Mat(int(int64_t(height) * 3 / 2), width, CV_8UC1, p, stride), out, cv::COLOR_YUV2BGR_NV12);
      break;
    case PixelFormat::GREY: cv::Mat(height, width, CV_8UC1, p, stride).copyTo(out); break;
    case PixelFormat::RGB24: cv::cvtColor(cv::Mat(height, width, CV_8UC3, p, stride), out, cv::COLOR_RGB2BGR); break;
    case PixelFormat::BGR24: cv::Mat(height, width, CV_8UC3, p, stride).copyTo(out); break;
    case PixelFormat::MJPEG: break;
  }
  return {};
}

Result<void> convertFromMat(const cv::Mat& image, PixelFormat format, std::vector<uint8_t>& out) {
  if (image.empty() || image.depth() != CV_8U || (image.channels() != 1 && image.channels() != 3)) {
    return Failure{"output frames must be 8-bit grey or BGR"};
  }
  if (format == PixelFormat::MJPEG) return Failure{"MJPEG is not an output format"};
  const int w = image.cols, h = image.rows;
  if ((format == PixelFormat::YUYV || format == PixelFormat::UYVY || format == PixelFormat::NV12) &&
      (w % 2 || (format == PixelFormat::NV12 && h % 2))) {
    return Failure{std::string(toString(format)) + " needs even dimensions, got " + std::to_string(w) + "x" +
                   std::to_string(h)};
  }
  out.resize(imageBytes(format, w, h, minimalStride(format, w)));
  uint8_t* o = out.data();
  switch (format) {
    case PixelFormat::YUYV: packYuv422(image, true, o); break;
    case PixelFormat::UYVY: packYuv422(image, false, o); break;
    case PixelFormat::NV12: packNv12(image, o); break;
    case PixelFormat::GREY: {
      cv::Mat dst(h, w, CV_8UC1, o);
      if (image.channels() == 1)
        image.copyTo(dst);
      else
        cv::cvtColor(image, dst, cv::COLOR_BGR2GRAY);
      break;
    }
    case PixelFormat::RGB24:
    case PixelFormat::BGR24: {
      cv::Mat dst(h, w, CV_8UC3, o);
      const bool rgb = format == PixelFormat::RGB24;
      if (image.channels() == 1)
        cv::cvtColor(image, dst, cv::COLOR_GRAY2BGR);  // grey: the channel order does not matter
      else if (rgb)
        cv::cvtColor(image, dst, cv::COLOR_BGR2RGB);
      else
        image.copyTo(dst);
      break;
    }
    case PixelFormat::MJPEG: break;
  }
  return {};
}

}  // namespace diminish::hal
