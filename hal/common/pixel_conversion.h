// Raw camera pixel formats and the one conversion each needs into what algo/ consumes (BGR, or
// 8-bit grey for GREY), and back for outputs. No V4L2 type here: formats are named by the same
// four-character codes V4L2 uses, so the functions can be tested on synthetic buffers.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <opencv2/core.hpp>

#include "algo/core/result.h"

namespace diminish::hal {

enum class PixelFormat { YUYV, UYVY, NV12, GREY, RGB24, BGR24, MJPEG };

constexpr uint32_t fourcc(char a, char b, char c, char d) {
  return uint32_t(uint8_t(a)) | uint32_t(uint8_t(b)) << 8 | uint32_t(uint8_t(c)) << 16 | uint32_t(uint8_t(d)) << 24;
}
uint32_t fourccOf(PixelFormat format);
std::optional<PixelFormat> pixelFormatFromFourcc(uint32_t code);
// "YUYV", "UYVY", "NV12", "GREY", "RGB3"/"RGB24", "BGR3"/"BGR24", "MJPG"/"MJPEG" (any case).
std::optional<PixelFormat> pixelFormatFromName(std::string_view name);
const char* toString(PixelFormat format);
std::string fourccToString(uint32_t code);  // "YUYV", or hex for unprintable codes
// Formats in the order a capture prefers them when the caller names none: cheap conversions first.
const std::vector<PixelFormat>& capturePreference();

// Minimal bytes per line and per image (0 for MJPEG, whose size varies). minimalStride is -1 for
// a negative width or a line longer than an int holds; imageBytes is 0 for a stride or height <= 0.
int minimalStride(PixelFormat format, int width);
size_t imageBytes(PixelFormat format, int width, int height, int stride);

// Converts one image of `format` (width x height, `stride` bytes per line of the first plane;
// NV12's chroma plane follows the luma plane at stride * height) into `out`: CV_8UC3 BGR, or
// CV_8UC1 for GREY. `out`'s buffer is reused when it has the right size and type. YUV is read as
// BT.601 limited range, as OpenCV and the common USB cameras do. A failure on a short or
// undecodable buffer. Runs per frame: nothing is allocated on success beyond `out`.
Result<void> convertToMat(PixelFormat format, const uint8_t* data, size_t size, int width, int height, int stride,
                          cv::Mat& out);

// The inverse, for outputs: a CV_8UC3 BGR or CV_8UC1 image into packed `format` bytes (minimal
// stride) in `out`, whose capacity is reused. MJPEG is not an output format here.
Result<void> convertFromMat(const cv::Mat& image, PixelFormat format, std::vector<uint8_t>& out);

}  // namespace diminish::hal
