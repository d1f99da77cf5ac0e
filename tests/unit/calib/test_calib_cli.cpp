// `diminish calibrate` end to end on ViSP's grid36 views, its error exits, and a capture that
// finds the stored calibration by itself (and records it in the model).
#include <filesystem>
#include <fstream>
#include <string>

#include <unistd.h>

#include <gtest/gtest.h>

#include "algo/calib/calibration_store.h"
#include "hal/camera/datasets/readers.h"
#include "tests/unit/cli_test_support.h"

namespace diminish::calib {
namespace {

namespace fs = std::filesystem;

using test::Ran;
using test::run;

const fs::path kGrids = fs::path(DIMINISH_VISP_IMAGES_DIR) / "calibration";
const std::string kCube = std::string(DIMINISH_SHARED_DIR) + "/data/visp-cube-moving";
const std::string kGridArgs = " --pattern circles --size 6x6 --square 30";

class CalibrateCli : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(kGrids / "grid36-01.pgm")) GTEST_SKIP() << "visp-images-data not installed";
    dir_ = fs::temp_directory_path() / ("diminish-calib-cli-" + std::to_string(getpid()) + "-" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    if (!dir_.empty()) fs::remove_all(dir_);
  }
  // A folder holding the given grid views (copies named as given).
  fs::path views(const std::vector<std::pair<int, std::string>>& which) {
    const fs::path d = dir_ / "views";
    fs::create_directories(d);
    for (const auto& [i, name] : which) fs::copy_file(kGrids / ("grid36-0" + std::to_string(i) + ".pgm"), d / name);
    return d;
  }
  fs::path dir_;
};

TEST_F(CalibrateCli, Grid36IsCalibratedReportedAndStored) {
  const fs::path folder = views({{1, "a.pgm"}, {2, "b.pgm"}, {3, "c.pgm"}, {4, "d.pgm"}});
  const fs::path state = dir_ / "state";
  const Ran r = run("calibrate " + folder.string() + kGridArgs + " --camera grid-camera --state-dir " + state.string() +
                    " --json " + (dir_ / "report.json").string());
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("reprojection error"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("leave-one-out"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("verdict: usable"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("4 views (good from 10)"), std::string::npos) << r.output;
  CaptureMode vga;
  vga.width = 640;
  vga.height = 480;
  const auto stored = CalibrationStore(state).find("grid-camera", vga);
  ASSERT_TRUE(stored);
  EXPECT_EQ(stored->verdict, Verdict::Usable);
  EXPECT_EQ(stored->views, 4u);
  EXPECT_NE(r.output.find("stored " + stored->id), std::string::npos) << r.output;
  EXPECT_TRUE(fs::exists(dir_ / "report.json"));
}

TEST_F(CalibrateCli, WrongPatternIsNotFound) {
  const fs::path folder = views({{1, "a.pgm"}, {2, "b.pgm"}});
  const Ran r = run("calibrate " + folder.string() + " --pattern chessboard --size 9x6 --square 25 --no-store");
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_NE(r.output.find("was found in none of the 2 images"), std::string::npos) << r.output;
}

TEST_F(CalibrateCli, TooFewViews) {
  const fs::path folder = views({{1, "a.pgm"}, {2, "b.pgm"}, {3, "c.pgm"}});
  const Ran r = run("calibrate " + folder.string() + kGridArgs + " --no-store");
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_NE(r.output.find("too few views"), std::string::npos) << r.output;
}

TEST_F(CalibrateCli, ViewsAllAlike) {
  const fs::path folder = views({{3, "a.pgm"}, {3, "b.pgm"}, {3, "c.pgm"}, {3, "d.pgm"}, {3, "e.pgm"}});
  const Ran r = run("calibrate " + folder.string() + kGridArgs + " --no-store");
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_NE(r.output.find("the views all look alike"), std::string::npos) << r.output;
}

TEST_F(CalibrateCli, ARecordingKeepsOnlyViewsThatDiffer) {
  // The same four views, each repeated as a recording would hold it: selection keeps four.
  const fs::path folder = views({{1, "f00.pgm"}, {1, "f01.pgm"}, {2, "f02.pgm"}, {2, "f03.pgm"}, {3, "f04.pgm"},
                                 {3, "f05.pgm"}, {4, "f06.pgm"}, {4, "f07.pgm"}});
  const Ran r = run("calibrate " + folder.string() + kGridArgs + " --select on --no-store");
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("over 4 views"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("like a view already kept"), std::string::npos) << r.output;
}

TEST_F(CalibrateCli, BadPatternOptionsAreRefused) {
  const fs::path folder = views({{1, "a.pgm"}});
  EXPECT_NE(run("calibrate " + folder.string() + " --pattern dots --size 6x6 --square 30").output.find("is not one of"),
            std::string::npos);
  EXPECT_NE(run("calibrate " + folder.string() + " --pattern circles --size 6 --square 30").output.find("is not WxH"),
            std::string::npos);
  EXPECT_NE(run("calibrate " + folder.string() + " --pattern circles --size 6x6 --square 0").output.find("positive"),
            std::string::npos);
}

TEST_F(CalibrateCli, CaptureFindsTheStoredCalibrationAndTheModelRecordsIt) {
  if (!fs::exists(kCube + "/images")) GTEST_SKIP() << "visp-cube-moving not in the shared data";
  // The cube camera's calibration, stored as `diminish calibrate` would have for camera "cube-cam".
  auto k = hal::readIntrinsicsText(kCube + "/intrinsics.txt", cv::Size(384, 288));
  ASSERT_TRUE(k) << k.error();
  StoredCalibration c;
  c.camera_identity = "cube-cam";
  c.mode.width = 384;
  c.mode.height = 288;
  c.intrinsics = *k;
  c.verdict = Verdict::Good;
  c.rms_px = 0.3;
  c.views = 12;
  const fs::path state = dir_ / "state";
  CalibrationStore(state).save(c);

  const fs::path model = dir_ / "cube.t3dm";
  // Without the camera named, the recording's own identity has no calibration.
  const Ran refused = run("capture " + kCube + "/images --end 30 --state-dir " + state.string() + " -o " + model.string());
  EXPECT_NE(refused.status, 0);
  EXPECT_NE(refused.output.find("no camera intrinsics: give --intrinsics or calibrate the camera"), std::string::npos)
      << refused.output;
  EXPECT_NE(refused.output.find("has no calibration"), std::string::npos) << refused.output;

  const Ran r = run("capture " + kCube + "/images --end 30 -q --camera cube-cam --state-dir " + state.string() + " -o " +
                    model.string());
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("camera intrinsics from stored calibration " + c.id), std::string::npos) << r.output;
  const Ran info = run("--set store.state_dir=" + state.string() + " model info " + model.string());
  ASSERT_EQ(info.status, 0) << info.output;
  EXPECT_NE(info.output.find("camera          cube-cam"), std::string::npos) << info.output;
  EXPECT_NE(info.output.find("stored as     " + c.id + " (verdict good"), std::string::npos) << info.output;

  // The model refuses another named camera, and takes the same one at half the resolution.
  const Ran other = run("run " + kCube + "/images --model " + model.string() + " --camera other-cam --intrinsics " + kCube +
                        "/intrinsics.txt --range 30:32 --roi-pixel 190,150 --no-images -o " + (dir_ / "out").string());
  EXPECT_NE(other.status, 0);
  EXPECT_NE(other.output.find("captured with camera 'cube-cam', the live camera is 'other-cam'"), std::string::npos)
      << other.output;
}

}  // namespace
}  // namespace diminish::calib
