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

TEST(ImageCodec, FormatNamesRoundTrip) {
  for (ImageFormat f : {ImageFormat::Png, ImageFormat::Jpeg, ImageFormat::Webp})
    EXPECT_EQ(imageFormatFromName(imageFormatName(f)), f);
  EXPECT_FALSE(imageFormatFromName("bmp"));
  EXPECT_EQ((ImageEncoding{ImageFormat::Webp, 101}).label(), "webp-lossless");
  EXPECT_EQ((ImageEncoding{ImageFormat::Jpeg, 95}).label(), "jpeg-95");
}

}  // namespace
}  // namespace diminish
