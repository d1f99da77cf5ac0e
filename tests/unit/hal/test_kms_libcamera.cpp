// The KMS output's spec parsing and its errors without a display, and the libcamera backend's
// errors without a camera. The drivers themselves are exercised under QEMU (tests/hil: vkms, vimc).
#include <gtest/gtest.h>

#include <filesystem>

#include "generated/build_config.h"
#include "hal/camera/libcamera/open_libcamera_source.h"
#include "hal/output/kms/open_kms_sink.h"

namespace diminish::hal {
namespace {

TEST(KmsSpec, FieldsAreOptionalAndPositional) {
  struct Case {
    std::string spec, card, connector;
    int width, height;
  };
  for (const Case& c : std::vector<Case>{{"kms", "", "", 0, 0},
                                         {"kms:card1", "card1", "", 0, 0},
                                         {"kms:/dev/dri/card0", "/dev/dri/card0", "", 0, 0},
                                         {"kms::HDMI-A-1", "", "HDMI-A-1", 0, 0},
                                         {"kms:card0:Virtual-1:640x480", "card0", "Virtual-1", 640, 480},
                                         {"kms:::1920x1080", "", "", 1920, 1080}}) {
    const Result<KmsSinkOptions> parsed = parseKmsSpec(c.spec);
    ASSERT_TRUE(parsed) << c.spec << ": " << parsed.error();
    const KmsSinkOptions& options = *parsed;
    EXPECT_EQ(options.card, c.card) << c.spec;
    EXPECT_EQ(options.connector, c.connector) << c.spec;
    EXPECT_EQ(options.width, c.width) << c.spec;
    EXPECT_EQ(options.height, c.height) << c.spec;
  }
}

TEST(KmsSpec, MalformedSpecsAreRefusedWithTheExpectedForm) {
  for (const std::string spec : {"kmsx", "drm:card0", "kms:card0:HDMI-A-1:640", "kms:card0:HDMI-A-1:640x", "kms:card0:HDMI-A-1:x480",
                                 "kms:card0:HDMI-A-1:0x480", "kms:card0:HDMI-A-1:640x480:60", "kms:/tmp/card0"}) {
    const Result<KmsSinkOptions> parsed = parseKmsSpec(spec);
    EXPECT_FALSE(parsed) << spec;
    EXPECT_NE(parsed.error().find("kms[:CARD[:CONNECTOR[:WxH]]]"), std::string::npos) << spec << ": " << parsed.error();
  }
}

TEST(KmsSink, MissingCardIsAClearError) {
  KmsSinkOptions options;
  options.card = "card97";
  const auto sink = openKmsSink(options);
  EXPECT_FALSE(sink);
  const std::string& error = sink.error();
#if DIMINISH_HAVE_KMS
  EXPECT_NE(error.find("cannot open /dev/dri/card97"), std::string::npos) << error;
#else
  EXPECT_NE(error.find("KMS output not built"), std::string::npos) << error;
#endif
}

TEST(KmsSink, NoCardAtAllIsAClearError) {
  std::error_code ec;
  bool any_card = false;
  for (const auto& e : std::filesystem::directory_iterator("/dev/dri", ec))
    any_card = any_card || e.path().filename().string().rfind("card", 0) == 0;
  if (any_card) GTEST_SKIP() << "this machine has a DRM card";
  const auto sink = openKmsSink({});
  EXPECT_FALSE(sink);
  const std::string& error = sink.error();
#if DIMINISH_HAVE_KMS
  EXPECT_NE(error.find("no DRM card under /dev/dri"), std::string::npos) << error;
#endif
}

TEST(Libcamera, UnknownCameraIsRefusedNamingTheCamerasThereAre) {
  LiveCameraOptions options;
  auto source = openLibcameraSource("no-such-camera", options);
  ASSERT_FALSE(source.ok());
#if DIMINISH_HAVE_LIBCAMERA
  EXPECT_NE(source.error().find("no camera 'no-such-camera' (cameras: "), std::string::npos) << source.error();
  auto cameras = listLibcameraCameras();
  ASSERT_TRUE(cameras.ok()) << cameras.error();
  if (cameras->empty()) {
    auto first = openLibcameraSource("", options);
    ASSERT_FALSE(first.ok());
    EXPECT_NE(first.error().find("no camera found"), std::string::npos) << first.error();
  }
#else
  EXPECT_NE(source.error().find("not built"), std::string::npos) << source.error();
#endif
}

}  // namespace
}  // namespace diminish::hal
