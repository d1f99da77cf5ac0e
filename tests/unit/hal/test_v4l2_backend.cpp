// The V4L2 backend without a device: spec parsing and the "no camera" state of a missing device
// (the real drivers are exercised by the HIL suite, tests/hil/guest/v4l2.sh).
#include <gtest/gtest.h>

#include <chrono>

#include "generated/build_config.h"
#include "hal/camera/open_camera_source.h"
#if DIMINISH_HAVE_V4L2
#include "hal/camera/v4l2/v4l2_source.h"
#endif

using namespace diminish;
using namespace diminish::hal;

#if DIMINISH_HAVE_V4L2

TEST(V4l2Selector, ParsesEveryIdentityForm) {
  auto s = parseV4l2Selector("/dev/v4l/by-id/usb-Logitech_HD_Webcam-video-index0");
  ASSERT_TRUE(s);
  EXPECT_EQ(s->kind, V4l2Selector::Kind::Path);
  EXPECT_EQ(s->value, "/dev/v4l/by-id/usb-Logitech_HD_Webcam-video-index0");
  s = parseV4l2Selector("video3");
  ASSERT_TRUE(s);
  EXPECT_EQ(s->kind, V4l2Selector::Kind::Path);
  EXPECT_EQ(s->value, "/dev/video3");
  s = parseV4l2Selector("card=vivid");
  ASSERT_TRUE(s);
  EXPECT_EQ(s->kind, V4l2Selector::Kind::Card);
  EXPECT_EQ(s->value, "vivid");
  s = parseV4l2Selector("bus=usb-0000:00:14.0-1");
  ASSERT_TRUE(s);
  EXPECT_EQ(s->kind, V4l2Selector::Kind::Bus);
  EXPECT_EQ(s->value, "usb-0000:00:14.0-1");
  s = parseV4l2Selector("HD Pro Webcam C920");
  ASSERT_TRUE(s);
  EXPECT_EQ(s->kind, V4l2Selector::Kind::Card);
  s = parseV4l2Selector("");
  ASSERT_TRUE(s);
  EXPECT_EQ(s->kind, V4l2Selector::Kind::Any);
  EXPECT_FALSE(parseV4l2Selector("card="));
  EXPECT_FALSE(parseV4l2Selector("bus="));
  const auto bad = parseV4l2Selector("serial=1234");
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().find("card=NAME"), std::string::npos) << bad.error();
}

TEST(V4l2Source, AMissingDeviceIsNoCameraAndRetriesWithinTheTimeout) {
  V4l2Recovery recovery;
  recovery.reopen_interval_ms = 50;
  auto source = openV4l2Source("/dev/diminish-no-such-video", LiveCameraOptions{}, recovery);
  ASSERT_TRUE(source) << source.error();
  EXPECT_NE((*source)->lastError().find("/dev/diminish-no-such-video"), std::string::npos) << (*source)->lastError();
  EXPECT_EQ((*source)->info().backend, "v4l2");
  ImageFrame frame;
  // Each read answers NoCamera (it tried again, and returned rather than blocking: a read that
  // never returned would end the test at CTest's timeout). No wall-clock bound: a loaded machine
  // may take longer.
  EXPECT_EQ((*source)->read(frame, std::chrono::milliseconds(120)), ReadStatus::NoCamera);
  EXPECT_EQ((*source)->read(frame, std::chrono::milliseconds(120)), ReadStatus::NoCamera);
  EXPECT_NE((*source)->lastError().find("/dev/diminish-no-such-video"), std::string::npos) << (*source)->lastError();
  EXPECT_TRUE(frame.image.empty());
  // Without a camera, every control is missing and locking reports all four.
  EXPECT_FALSE((*source)->control(CameraControl::Exposure).supported);
  EXPECT_EQ((*source)->lockControls().size(), 4u);
  EXPECT_FALSE((*source)->setControl(CameraControl::Gain, 2));
}

TEST(V4l2Source, RefusesBadOptions) {
  LiveCameraOptions o;
  o.pixel_format = "H264";
  auto r = openV4l2Source("/dev/video0", o);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().find("H264"), std::string::npos);
  o = LiveCameraOptions{};
  o.fps = 0;
  EXPECT_FALSE(openV4l2Source("/dev/video0", o));
}

TEST(V4l2Source, NoVideoDevicesMeansAnEmptyList) {
  // On machines without V4L2 (CI) the list is empty; with cameras every entry names its node.
  for (const auto& d : listV4l2Devices()) EXPECT_EQ(d.path.rfind("/dev/video", 0), 0u) << d.path;
}

#endif

TEST(OpenCameraSource, DispatchesBySpec) {
  const ReplaySourceOptions replay;
  auto bad = openCameraSource("v4l2:serial=12", LiveCameraOptions{}, replay);
  ASSERT_FALSE(bad);
#if DIMINISH_HAVE_V4L2
  EXPECT_NE(bad.error().find("card=NAME"), std::string::npos) << bad.error();
#else
  EXPECT_NE(bad.error().find("not built"), std::string::npos) << bad.error();
#endif
  auto missing = openCameraSource("/nonexistent/recording", LiveCameraOptions{}, replay);
  ASSERT_FALSE(missing);
  EXPECT_NE(missing.error().find("does not exist"), std::string::npos) << missing.error();
}
