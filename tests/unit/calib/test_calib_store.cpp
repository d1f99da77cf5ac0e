// The calibration store: JSON round trip, atomic replacement, lookup by camera and mode (and
// rescaling across resolutions of one aspect), refusal of bad files, and the model camera check.
#include <filesystem>
#include <fstream>

#include <unistd.h>

#include <gtest/gtest.h>

#include "algo/calib/calibration_store.h"

namespace diminish::calib {
namespace {

namespace fs = std::filesystem;

class Store : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("diminish-calib-store-" + std::to_string(getpid()) + "-" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  static StoredCalibration sample(const std::string& identity, int width, int height) {
    StoredCalibration c;
    c.camera_identity = identity;
    c.mode.width = width;
    c.mode.height = height;
    c.intrinsics = CameraIntrinsics::pinhole(width, height, 1.2 * width, 1.2 * width, width / 2.0 - 3, height / 2.0 + 2);
    c.intrinsics.distortion = {-0.2, 0.05, 0.001, -0.002, 0.01, 0, 0, 0};
    c.software_version = "test";
    c.pattern = "chessboard 9x6, 25 mm squares";
    c.rms_px = 0.21;
    c.verdict = Verdict::Good;
    c.reason = "every criterion met";
    c.views = 14;
    c.points = 756;
    c.coverage = 0.71;
    c.tilt_spread_deg = 55;
    c.sigma_fx = 0.8;
    c.sigma_fy = 0.7;
    c.sigma_cx = 0.5;
    c.sigma_cy = 0.6;
    c.dropped_views = {"img07.png"};
    return c;
  }

  fs::path dir_;
};

TEST_F(Store, RoundTripsEveryField) {
  const CalibrationStore store(dir_);
  StoredCalibration c = sample("v4l2:/dev/v4l/by-id/usb-046d_0825-video-index0", 640, 480);
  const fs::path file = store.save(c);
  EXPECT_EQ(file, store.pathFor(c.camera_identity, c.mode));
  EXPECT_EQ(file.filename(), "640x480.json");
  EXPECT_FALSE(fs::exists(file.string() + ".partial"));
  EXPECT_FALSE(c.id.empty());
  EXPECT_NE(c.id.find("/640x480@"), std::string::npos) << c.id;
  const auto back = store.find(c.camera_identity, c.mode);
  ASSERT_TRUE(back);
  EXPECT_EQ(back->id, c.id);
  EXPECT_EQ(back->intrinsics, c.intrinsics);
  EXPECT_EQ(back->verdict, Verdict::Good);
  EXPECT_EQ(back->dropped_views, c.dropped_views);
  EXPECT_DOUBLE_EQ(back->sigma_cy, 0.6);
  EXPECT_EQ(back->pattern, c.pattern);
  EXPECT_EQ(back->created_utc, c.created_utc);
}

TEST_F(Store, SavingAgainReplacesTheModesFile) {
  const CalibrationStore store(dir_);
  StoredCalibration a = sample("cam", 640, 480), b = sample("cam", 640, 480);
  store.save(a);
  b.intrinsics.fx = 700;
  b.created_utc = "2030-01-01T00:00:00Z";
  store.save(b);
  EXPECT_EQ(store.find("cam", a.mode)->intrinsics.fx, 700);
  EXPECT_EQ(store.modesOf("cam").size(), 1u);
}

TEST_F(Store, FindsByCameraAndModeOnly) {
  const CalibrationStore store(dir_);
  StoredCalibration c = sample("cam A", 640, 480);
  store.save(c);
  EXPECT_FALSE(store.find("cam B", c.mode));
  CaptureMode other = c.mode;
  other.width = 800;
  EXPECT_FALSE(store.find("cam A", other));
  CaptureMode cropped = c.mode;
  cropped.crop = cv::Rect(0, 0, 1280, 960);
  EXPECT_FALSE(store.find("cam A", cropped));
  EXPECT_EQ(cropped.key(), "640x480-crop0,0,1280,960");
  // Identities that differ only in characters a file name cannot hold stay apart.
  EXPECT_NE(cameraKey("usb:1/2"), cameraKey("usb_1_2"));
  EXPECT_EQ(cameraKey("v4l2:/dev/v4l/by-id/usb-Cam_1234-video-index0").find('/'), std::string::npos);
}

TEST_F(Store, AnotherResolutionOfTheSameAspectIsRescaled) {
  const CalibrationStore store(dir_);
  StoredCalibration big = sample("cam", 1280, 960), wide = sample("cam", 1280, 720);
  store.save(big);
  store.save(wide);
  CaptureMode vga;
  vga.width = 640;
  vga.height = 480;
  const auto found = findStoredIntrinsics(store, "cam", vga);
  ASSERT_TRUE(found) << found.error();
  EXPECT_TRUE(found->rescaled);
  EXPECT_EQ(found->intrinsics, big.intrinsics.resized(640, 480));
  EXPECT_EQ(found->calibration_id, big.id);
  EXPECT_NE(found->origin.find("rescaled from 1280x960 to 640x480"), std::string::npos) << found->origin;
  // An exact mode wins over rescaling.
  StoredCalibration exact = sample("cam", 640, 480);
  store.save(exact);
  const auto again = findStoredIntrinsics(store, "cam", vga);
  ASSERT_TRUE(again);
  EXPECT_FALSE(again->rescaled);
  EXPECT_EQ(again->calibration_id, exact.id);
}

TEST_F(Store, AnotherAspectOrNoCalibrationSaysWhatToDo) {
  const CalibrationStore store(dir_);
  CaptureMode square;
  square.width = 480;
  square.height = 480;
  const auto none = findStoredIntrinsics(store, "cam", square);
  EXPECT_FALSE(none);
  EXPECT_NE(none.error().find("has no calibration"), std::string::npos) << none.error();
  EXPECT_NE(none.error().find("diminish calibrate"), std::string::npos) << none.error();
  StoredCalibration c = sample("cam", 640, 480);
  store.save(c);
  const auto other = findStoredIntrinsics(store, "cam", square);
  EXPECT_FALSE(other);
  EXPECT_NE(other.error().find("calibrated in mode 640x480 but not in 480x480"), std::string::npos) << other.error();
}

TEST_F(Store, BadFilesAreRefusedNamingTheFile) {
  const CalibrationStore store(dir_);
  StoredCalibration c = sample("cam", 640, 480);
  const fs::path file = store.save(c);
  auto expectRefused = [&](const std::string& text, const std::string& problem) {
    std::ofstream(file) << text;
    try {
      store.find("cam", c.mode);
      ADD_FAILURE() << "accepted: " << text;
    } catch (const CalibrationStoreError& e) {
      EXPECT_NE(std::string(e.what()).find(file.string()), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(problem), std::string::npos) << e.what();
    }
  };
  const std::string good = calibrationToJson(c);
  expectRefused("{ not json", "not JSON");
  expectRefused("{}", "not a diminish calibration");
  std::string newer = good;
  newer.replace(newer.find("\"version\": 1"), 12, "\"version\": 9");
  expectRefused(newer, "newer diminish");
  std::string bad_focal = good;
  bad_focal.replace(bad_focal.find("\"fx\": "), 6, "\"fx\": -");
  expectRefused(bad_focal, "focal length");
  std::string other_size = good;
  other_size.replace(other_size.find("\"width\": 640"), 12, "\"width\": 320");
  expectRefused(other_size, "but the mode is");
  // Integers that are not: a float far outside int's range was cast (undefined; found by
  // fuzz_calibration_json), a fraction and a wider integer were cut down silently.
  for (const char* width : {"6.42e62", "640.5", "4294967936", "-1e300"}) {
    std::string mistyped = good;
    mistyped.replace(mistyped.find("\"width\": 640"), 12, std::string("\"width\": ") + width);
    expectRefused(mistyped, "'width' must be an integer");
  }
  std::string negative_views = good;
  const size_t views = negative_views.find("\"views\": ");
  ASSERT_NE(views, std::string::npos);
  negative_views.replace(views, 10, "\"views\": -");
  expectRefused(negative_views, "'views' must be an integer");
}

TEST_F(Store, UnwritableStateDirectoryIsAClearError) {
  fs::create_directories(dir_);
  std::ofstream(dir_ / "a-file") << "x";
  const CalibrationStore store(dir_ / "a-file" / "state");
  StoredCalibration c = sample("cam", 640, 480);
  try {
    store.save(c);
    ADD_FAILURE() << "saved under a file";
  } catch (const CalibrationStoreError& e) {
    EXPECT_NE(std::string(e.what()).find("--state-dir"), std::string::npos) << e.what();
  }
}

TEST(ModelCamera, SameCameraAndModeIsAccepted) {
  ModelMetadata m;
  m.camera_identity = "cam";
  m.calibration = CameraIntrinsics::pinhole(640, 480, 600, 600, 320, 240);
  const ModelCameraCheck c = checkModelCamera(m, "cam", *m.calibration);
  EXPECT_TRUE(c.ok);
  EXPECT_FALSE(c.rescaled);
  EXPECT_EQ(c.message, "");
}

TEST(ModelCamera, AnotherCameraIsRefused) {
  ModelMetadata m;
  m.camera_identity = "cam A";
  m.calibration = CameraIntrinsics::pinhole(640, 480, 600, 600, 320, 240);
  const ModelCameraCheck c = checkModelCamera(m, "cam B", *m.calibration);
  EXPECT_FALSE(c.ok);
  EXPECT_NE(c.message.find("captured with camera 'cam A', the live camera is 'cam B'"), std::string::npos) << c.message;
}

TEST(ModelCamera, OnlyTheResolutionDifferingIsRescaled) {
  ModelMetadata m;
  m.camera_identity = "cam";
  m.calibration = CameraIntrinsics::pinhole(1280, 960, 1200, 1200, 640, 480);
  const ModelCameraCheck c = checkModelCamera(m, "cam", m.calibration->resized(640, 480));
  EXPECT_TRUE(c.ok);
  EXPECT_TRUE(c.rescaled);
  EXPECT_NE(c.message.find("captured at 1280x960, the live camera runs at 640x480"), std::string::npos) << c.message;
}

TEST(ModelCamera, AnotherAspectIsRefused) {
  ModelMetadata m;
  m.camera_identity = "cam";
  m.calibration = CameraIntrinsics::pinhole(1280, 720, 1200, 1200, 640, 360);
  const ModelCameraCheck c = checkModelCamera(m, "cam", CameraIntrinsics::pinhole(640, 480, 600, 600, 320, 240));
  EXPECT_FALSE(c.ok);
  EXPECT_NE(c.message.find("another aspect ratio"), std::string::npos) << c.message;
}

TEST(ModelCamera, AModelWithoutIdentityIsAcceptedWithANote) {
  ModelMetadata m;
  const ModelCameraCheck c = checkModelCamera(m, "cam", CameraIntrinsics::pinhole(640, 480, 600, 600, 320, 240));
  EXPECT_TRUE(c.ok);
  EXPECT_NE(c.message.find("no camera identity"), std::string::npos);
}

}  // namespace
}  // namespace diminish::calib
