#include <gtest/gtest.h>

#include "algo/model/image_codec.h"
#include "tests/unit/model/model_test_support.h"

namespace diminish {
namespace {

TEST(ImageCodec, StoreEncodingIsLosslessAndRoundTripsExactly) {
  const ImageEncoding encoding = storeImageEncoding();
  EXPECT_TRUE(encoding.lossless());
  for (int channels : {1, 3}) {
    const cv::Mat image = test::patternImage(97, 61, channels, 7);
    const std::vector<uint8_t> blob = encodeImage(image, encoding);
    cv::Mat decoded;
    ASSERT_TRUE(decodeImage(blob.data(), blob.size(), channels, decoded));
    EXPECT_EQ(cv::norm(image, decoded, cv::NORM_INF), 0.0) << channels << " channels";
  }
}

TEST(ImageCodec, HeaderGivesFormatSizeAndChannelsWithoutDecoding) {
  struct Case {
    ImageEncoding encoding;
    int channels;
    int expected_header_channels;
  };
  const std::vector<Case> cases = {{{ImageFormat::Png, 1}, 1, 1},    {{ImageFormat::Png, 9}, 3, 3},
                                   {{ImageFormat::Jpeg, 95}, 1, 1},  {{ImageFormat::Jpeg, 90}, 3, 3},
                                   {{ImageFormat::Webp, 101}, 3, 0}, {{ImageFormat::Webp, 90}, 3, 0}};
  for (const Case& c : cases) {
    const cv::Mat image = test::patternImage(123, 45, c.channels, 3);
    const std::vector<uint8_t> blob = encodeImage(image, c.encoding);
    const Result<EncodedImageHeader> header = readEncodedImageHeader(blob.data(), blob.size());
    ASSERT_TRUE(header) << c.encoding.label() << ": " << header.error();
    EXPECT_EQ(header->format, c.encoding.format) << c.encoding.label();
    EXPECT_EQ(header->width, 123) << c.encoding.label();
    EXPECT_EQ(header->height, 45) << c.encoding.label();
    EXPECT_EQ(header->channels, c.expected_header_channels) << c.encoding.label();
  }
}

TEST(ImageCodec, GarbageAndTruncatedHeadersAreRefusedWithAReason) {
  const std::vector<uint8_t> garbage = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20};
  const auto garbled = readEncodedImageHeader(garbage.data(), garbage.size());
  EXPECT_FALSE(garbled);
  EXPECT_NE(garbled.error().find("not a PNG, JPEG or WebP"), std::string::npos) << garbled.error();

  const std::vector<uint8_t> png = encodeImage(test::patternImage(20, 10, 3, 1), {ImageFormat::Png, 1});
  EXPECT_FALSE(readEncodedImageHeader(png.data(), 12));
  const std::vector<uint8_t> jpeg = encodeImage(test::patternImage(20, 10, 3, 1), {ImageFormat::Jpeg, 90});
  const auto cut = readEncodedImageHeader(jpeg.data(), 40);  // cut before the frame header
  EXPECT_FALSE(cut);
  EXPECT_NE(cut.error().find("JPEG"), std::string::npos) << cut.error();

  cv::Mat out;
  EXPECT_FALSE(decodeImage(garbage.data(), garbage.size(), 3, out));
  EXPECT_FALSE(decodeImage(png.data(), png.size() / 2, 3, out));
}

// A small but valid DICOM image (explicit VR little endian, 2x2 grey) behind a 128-byte preamble
// that starts like a WebP file: OpenCV's WebP decoder parses the header, refuses it and passes
// the bytes on, and gdcm decodes them (or, malformed, exhausts memory or aborts: found by fuzzing).
std::vector<uint8_t> dicomImageStartingAs(const std::string& start) {
  std::string bytes = start;
  bytes.resize(128, '\xf7');
  bytes += "DICM";
  auto element = [&](uint16_t group, uint16_t id, const char* vr, const std::string& value) {
    const bool long_form = std::string(vr) == "OB";
    bytes += {char(group & 0xff), char(group >> 8), char(id & 0xff), char(id >> 8), vr[0], vr[1]};
    if (long_form) bytes += std::string(2, '\0');
    const size_t n = value.size();
    bytes += {char(n & 0xff), char(n >> 8)};
    if (long_form) bytes += std::string(2, '\0');
    bytes += value;
  };
  const std::string one("\x01\x00", 2), two("\x02\x00", 2), eight("\x08\x00", 2), seven("\x07\x00", 2);
  element(0x0002, 0x0010, "UI", std::string("1.2.840.10008.1.2.1\0", 20));
  element(0x0028, 0x0002, "US", one);
  element(0x0028, 0x0004, "CS", "MONOCHROME2 ");
  element(0x0028, 0x0010, "US", two);
  element(0x0028, 0x0011, "US", two);
  element(0x0028, 0x0100, "US", eight);
  element(0x0028, 0x0101, "US", eight);
  element(0x0028, 0x0102, "US", seven);
  element(0x0028, 0x0103, "US", std::string(2, '\0'));
  element(0x7fe0, 0x0010, "OB", "\x0a\x14\x1e\x28");
  return {bytes.begin(), bytes.end()};
}

TEST(ImageCodec, BytesThatOpenCvWouldHandToGdcmAreRefused) {
  const std::vector<uint8_t> disguised = dicomImageStartingAs(std::string("RIFF\x20\0\0\0WEBPVP8L", 16));
  cv::Mat out;
  EXPECT_FALSE(decodeImage(disguised.data(), disguised.size(), 1, out));
  EXPECT_FALSE(decodeImage(disguised.data(), disguised.size(), 3, out));

  // A JPEG claims its first bytes, so the same signature inside one (here a comment segment that
  // puts "DICM" at byte 128) changes nothing: it decodes.
  const cv::Mat pattern = test::patternImage(20, 10, 3, 1);
  std::vector<uint8_t> jpeg = encodeImage(pattern, {ImageFormat::Jpeg, 90});
  std::vector<uint8_t> comment = {0xFF, 0xFE, 0, 132};
  comment.resize(4 + 122, ' ');
  comment.insert(comment.end(), {'D', 'I', 'C', 'M'});
  comment.resize(4 + 130, ' ');
  jpeg.insert(jpeg.begin() + 2, comment.begin(), comment.end());
  ASSERT_EQ(std::string(jpeg.begin() + 128, jpeg.begin() + 132), "DICM");
  ASSERT_TRUE(decodeImage(jpeg.data(), jpeg.size(), 3, out));
  EXPECT_EQ(out.size(), pattern.size());
}

TEST(ImageCodec, FormatNamesRoundTrip) {
  for (ImageFormat f : {ImageFormat::Png, ImageFormat::Jpeg, ImageFormat::Webp})
    EXPECT_EQ(imageFormatFromName(imageFormatName(f)), f);
  EXPECT_FALSE(imageFormatFromName("bmp"));
  EXPECT_EQ((ImageEncoding{ImageFormat::Webp, 101}).label(), "webp-lossless");
  EXPECT_EQ((ImageEncoding{ImageFormat::Jpeg, 95}).label(), "jpeg-95");
}

}  // namespace
}  // namespace diminish
