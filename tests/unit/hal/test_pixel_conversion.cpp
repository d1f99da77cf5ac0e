// The V4L2 pixel conversions on synthetic and real buffers (no device): each format's bytes, the
// round trip through every output format, strides, and bad buffers.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "hal/common/pixel_conversion.h"
#include "tests/unit/hal/hal_test_support.h"

using namespace diminish::hal;
using diminish::Result;
using diminish::test::vispImages;

namespace {

double psnr(const cv::Mat& a, const cv::Mat& b) {
  const double mse = cv::norm(a, b, cv::NORM_L2SQR) / double(a.total() * a.channels());
  return mse <= 1e-12 ? 99.0 : 10 * std::log10(255.0 * 255.0 / mse);
}

cv::Mat klimt() {
  cv::Mat image = cv::imread(vispImages("Klimt/Klimt.ppm").string(), cv::IMREAD_COLOR);
  if (image.empty()) return image;
  return image(cv::Rect(0, 0, image.cols & ~1, image.rows & ~1)).clone();  // even sizes for YUV
}

}  // namespace

TEST(PixelFormats, NamesAndCodes) {
  EXPECT_EQ(fourccOf(PixelFormat::YUYV), fourcc('Y', 'U', 'Y', 'V'));
  EXPECT_EQ(fourccToString(fourccOf(PixelFormat::BGR24)), "BGR3");
  EXPECT_EQ(fourccToString(0x01020304), "0x01020304");
  EXPECT_EQ(pixelFormatFromName("mjpg"), PixelFormat::MJPEG);
  EXPECT_EQ(pixelFormatFromName("MJPEG"), PixelFormat::MJPEG);
  EXPECT_EQ(pixelFormatFromName("rgb3"), PixelFormat::RGB24);
  EXPECT_EQ(pixelFormatFromName("nv12"), PixelFormat::NV12);
  EXPECT_FALSE(pixelFormatFromName("YVYU"));
  EXPECT_EQ(pixelFormatFromFourcc(fourcc('J', 'P', 'E', 'G')), PixelFormat::MJPEG);
  EXPECT_FALSE(pixelFormatFromFourcc(fourcc('Y', 'V', 'Y', 'U')));
  for (PixelFormat f : capturePreference()) EXPECT_EQ(pixelFormatFromFourcc(fourccOf(f)), f) << toString(f);
}

// BT.601 limited range: the textbook values for 100% red, and for black and white.
TEST(PixelConversion, Yuv422BytesOfKnownColours) {
  cv::Mat image(2, 4, CV_8UC3);
  image.colRange(0, 2).setTo(cv::Scalar(0, 0, 255));    // red (BGR)
  image.colRange(2, 4).setTo(cv::Scalar(255, 255, 255));  // white
  std::vector<uint8_t> bytes;
  Result<void> r = convertFromMat(image, PixelFormat::YUYV, bytes);
  ASSERT_TRUE(r) << r.error();
  ASSERT_EQ(bytes.size(), 2u * 4 * 2);
  EXPECT_EQ(std::vector<uint8_t>(bytes.begin(), bytes.begin() + 8), (std::vector<uint8_t>{82, 90, 82, 240, 235, 128, 235, 128}));
  r = convertFromMat(image, PixelFormat::UYVY, bytes);
  ASSERT_TRUE(r) << r.error();
  EXPECT_EQ(std::vector<uint8_t>(bytes.begin(), bytes.begin() + 4), (std::vector<uint8_t>{90, 82, 240, 82}));
  // And back: OpenCV's YUYV reader gives red and white again (within a level or two).
  ASSERT_TRUE(convertFromMat(image, PixelFormat::YUYV, bytes));
  cv::Mat back;
  r = convertToMat(PixelFormat::YUYV, bytes.data(), bytes.size(), 4, 2, 8, back);
  ASSERT_TRUE(r) << r.error();
  EXPECT_LE(cv::norm(back, image, cv::NORM_INF), 3.0);
}

TEST(PixelConversion, RoundTripsARealImageThroughEveryFormat) {
  const cv::Mat image = klimt();
  if (image.empty()) GTEST_SKIP() << "visp-images-data is not installed";
  cv::Mat grey;
  cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  struct Case {
    PixelFormat format;
    double min_psnr;  // chroma subsampling and limited range cost a little
  };
  for (const Case c : {Case{PixelFormat::BGR24, 99}, Case{PixelFormat::RGB24, 99}, Case{PixelFormat::YUYV, 33},
                       Case{PixelFormat::UYVY, 33}, Case{PixelFormat::NV12, 30}, Case{PixelFormat::GREY, 99}}) {
    std::vector<uint8_t> bytes;
    Result<void> r = convertFromMat(image, c.format, bytes);
    ASSERT_TRUE(r) << toString(c.format) << ": " << r.error();
    const int stride = minimalStride(c.format, image.cols);
    EXPECT_EQ(bytes.size(), imageBytes(c.format, image.cols, image.rows, stride));
    cv::Mat back;
    r = convertToMat(c.format, bytes.data(), bytes.size(), image.cols, image.rows, stride, back);
    ASSERT_TRUE(r) << toString(c.format) << ": " << r.error();
    const cv::Mat& want = c.format == PixelFormat::GREY ? grey : image;
    ASSERT_EQ(back.type(), want.type()) << toString(c.format);
    EXPECT_GE(psnr(back, want), c.min_psnr) << toString(c.format);
  }
}

TEST(PixelConversion, PaddedStridesReadTheSameImage) {
  const cv::Mat image = klimt();
  if (image.empty()) GTEST_SKIP() << "visp-images-data is not installed";
  for (PixelFormat f : {PixelFormat::YUYV, PixelFormat::NV12, PixelFormat::GREY, PixelFormat::BGR24}) {
    std::vector<uint8_t> packed;
    ASSERT_TRUE(convertFromMat(image, f, packed));
    const int tight = minimalStride(f, image.cols), padded = tight + 64;
    const int lines = f == PixelFormat::NV12 ? image.rows * 3 / 2 : image.rows;
    std::vector<uint8_t> spaced(size_t(padded) * lines, 0xAB);
    for (int y = 0; y < lines; ++y)
      std::copy_n(packed.data() + size_t(y) * tight, tight, spaced.data() + size_t(y) * padded);
    cv::Mat a, b;
    ASSERT_TRUE(convertToMat(f, packed.data(), packed.size(), image.cols, image.rows, tight, a));
    const Result<void> r = convertToMat(f, spaced.data(), spaced.size(), image.cols, image.rows, padded, b);
    ASSERT_TRUE(r) << r.error();
    EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0) << toString(f);
  }
}

TEST(PixelConversion, DecodesMjpeg) {
  const cv::Mat image = klimt();
  if (image.empty()) GTEST_SKIP() << "visp-images-data is not installed";
  std::vector<uint8_t> jpeg;
  ASSERT_TRUE(cv::imencode(".jpg", image, jpeg, {cv::IMWRITE_JPEG_QUALITY, 95}));
  cv::Mat back;
  Result<void> r = convertToMat(PixelFormat::MJPEG, jpeg.data(), jpeg.size(), image.cols, image.rows, 0, back);
  ASSERT_TRUE(r) << r.error();
  EXPECT_GE(psnr(back, image), 30.0);
  // A frame torn in transfer, or of another size than negotiated, is refused.
  std::vector<uint8_t> junk(jpeg.size(), 0x55);
  r = convertToMat(PixelFormat::MJPEG, junk.data(), junk.size(), image.cols, image.rows, 0, back);
  EXPECT_FALSE(r);
  EXPECT_NE(r.error().find("no JPEG"), std::string::npos) << r.error();
  r = convertToMat(PixelFormat::MJPEG, jpeg.data(), jpeg.size(), image.cols + 2, image.rows, 0, back);
  EXPECT_FALSE(r);
  EXPECT_NE(r.error().find("not the negotiated"), std::string::npos) << r.error();
}

// A frame whose header declares a huge size (30000x30000: 2.7 GB to decode into, inside OpenCV's
// own limit of 2^30 pixels) is refused from its header, naming that size, before the decoder
// allocates anything.
TEST(PixelConversion, AnMjpegFrameDeclaringAnotherSizeIsRefusedFromItsHeader) {
  std::vector<uint8_t> jpeg;
  ASSERT_TRUE(cv::imencode(".jpg", cv::Mat(8, 16, CV_8UC3, cv::Scalar(40, 90, 200)), jpeg));
  // The start-of-frame segment: FF C0, length, precision, then height and width (big-endian).
  size_t sof = 2;
  while (sof + 4 < jpeg.size() && !(jpeg[sof] == 0xff && jpeg[sof + 1] == 0xc0)) sof += 2 + (jpeg[sof + 2] << 8 | jpeg[sof + 3]);
  ASSERT_LT(sof + 9, jpeg.size());
  for (size_t at : {sof + 5, sof + 7}) {
    jpeg[at] = 30000 >> 8;
    jpeg[at + 1] = 30000 & 0xff;
  }
  cv::Mat out;
  const Result<void> r = convertToMat(PixelFormat::MJPEG, jpeg.data(), jpeg.size(), 16, 8, 0, out);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().find("declares 30000x30000"), std::string::npos) << r.error();
  EXPECT_TRUE(out.empty());
}

TEST(PixelConversion, RefusesBadBuffers) {
  std::vector<uint8_t> bytes(100);
  cv::Mat out;
  Result<void> r = convertToMat(PixelFormat::YUYV, bytes.data(), bytes.size(), 16, 16, 32, out);
  EXPECT_FALSE(r);
  EXPECT_NE(r.error().find("needed"), std::string::npos) << r.error();
  r = convertToMat(PixelFormat::YUYV, bytes.data(), bytes.size(), 3, 2, 6, out);
  EXPECT_FALSE(r);
  EXPECT_NE(r.error().find("even width"), std::string::npos) << r.error();
  r = convertToMat(PixelFormat::BGR24, bytes.data(), bytes.size(), 10, 2, 20, out);
  EXPECT_FALSE(r);
  EXPECT_NE(r.error().find("stride"), std::string::npos) << r.error();
  EXPECT_FALSE(convertFromMat(cv::Mat(3, 3, CV_8UC3), PixelFormat::NV12, bytes));
  EXPECT_FALSE(convertFromMat(cv::Mat(4, 4, CV_16UC1), PixelFormat::GREY, bytes));
  EXPECT_FALSE(convertFromMat(cv::Mat(4, 4, CV_8UC3), PixelFormat::MJPEG, bytes));
}

// Found by fuzz_pixel_conversion (tests/fuzz/regressions): a width from a driver or a file of
// 805306374 made `width * 3` overflow an int (undefined behaviour, caught by the sanitizer suite).
// Sizes out of range are refused with a reason; the byte counts never wrap.
TEST(PixelConversion, SizesOutOfRangeAreRefusedWithoutOverflow) {
  EXPECT_EQ(minimalStride(PixelFormat::RGB24, 805306374), -1);
  EXPECT_EQ(minimalStride(PixelFormat::YUYV, std::numeric_limits<int>::max()), -1);
  EXPECT_EQ(minimalStride(PixelFormat::GREY, -4), -1);
  EXPECT_EQ(minimalStride(PixelFormat::GREY, std::numeric_limits<int>::max()), std::numeric_limits<int>::max());
  EXPECT_EQ(imageBytes(PixelFormat::GREY, 4, -3, 4), 0u);
  EXPECT_EQ(imageBytes(PixelFormat::NV12, 4, 4, -8), 0u);
  const uint8_t bytes[16] = {};
  cv::Mat out;
  const Result<void> wide = convertToMat(PixelFormat::RGB24, bytes, sizeof bytes, 805306374, 2, 0, out);
  ASSERT_FALSE(wide);
  EXPECT_NE(wide.error().find("too large"), std::string::npos) << wide.error();
  EXPECT_FALSE(convertToMat(PixelFormat::GREY, bytes, sizeof bytes, 4, 4, -4, out));
  EXPECT_FALSE(convertToMat(PixelFormat::NV12, bytes, sizeof bytes, 4, 2, std::numeric_limits<int>::max(), out));
}

// Found by fuzz_pixel_conversion: an "MJPEG" frame with FF D8 but no marker after it, and a DICOM
// signature at byte 128, went from imdecode to gdcm, which abort()ed the process on the short
// stream. Such a frame is refused before any decoder sees it.
TEST(PixelConversion, AnMjpegFrameThatIsNoJpegNeverReachesAnotherDecoder) {
  std::vector<uint8_t> frame(140, 0xb0);
  frame[0] = 0xff;
  frame[1] = 0xd8;
  frame[2] = 0x05;
  std::memcpy(frame.data() + 128, "DICM", 4);
  cv::Mat out;
  const Result<void> converted = convertToMat(PixelFormat::MJPEG, frame.data(), frame.size(), 16, 12, 0, out);
  ASSERT_FALSE(converted);
  EXPECT_NE(converted.error().find("no JPEG"), std::string::npos) << converted.error();
}
