// Calibration on real images: ViSP's four 640x480 views of a 6 x 6 grid of black dots, 30 mm
// apart (ViSP's calibrate2dGrid example: "dots centers are spaced by 0.03 meter").
#include <filesystem>
#include <string>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "algo/calib/calibration_session.h"

namespace diminish::calib {
namespace {

namespace fs = std::filesystem;

fs::path gridImage(int i) {
  return fs::path(DIMINISH_VISP_IMAGES_DIR) / "calibration" / ("grid36-0" + std::to_string(i) + ".pgm");
}

SessionOptions gridOptions() {
  SessionOptions o;
  o.pattern.kind = PatternKind::Circles;
  o.pattern.columns = 6;
  o.pattern.rows = 6;
  o.pattern.spacing_mm = 30;
  o.select_views = false;
  return o;
}

class Grid36 : public ::testing::Test {
 protected:
  void SetUp() override {
    for (int i = 1; i <= 4; ++i)
      if (!fs::exists(gridImage(i))) GTEST_SKIP() << gridImage(i) << " missing (Debian visp-images-data)";
  }
};

TEST_F(Grid36, EveryViewFindsAllDots) {
  const PatternSpec spec = gridOptions().pattern;
  for (int i = 1; i <= 4; ++i) {
    const cv::Mat image = cv::imread(gridImage(i).string(), cv::IMREAD_GRAYSCALE);
    ASSERT_EQ(image.size(), cv::Size(640, 480));
    const PatternDetection d = detectPattern(image, spec);
    EXPECT_TRUE(d.found) << gridImage(i);
    EXPECT_EQ(d.image_points.size(), 36u);
  }
}

TEST_F(Grid36, FourViewsCalibrateWithTheirUncertaintyReported) {
  CalibrationSession session(gridOptions());
  for (int i = 1; i <= 4; ++i)
    EXPECT_TRUE(session.feed(cv::imread(gridImage(i).string(), cv::IMREAD_GRAYSCALE), gridImage(i).filename().string()).accepted);
  const CalibrationOutcome outcome = session.finish();
  ASSERT_TRUE(outcome.ok()) << outcome.message;
  const CalibrationReport& r = *outcome.report;
  std::cout << r.text();
  EXPECT_EQ(r.views_used, 4u);
  // Dot centres are found to a fraction of a pixel.
  EXPECT_LT(r.rms_px, 0.5);
  // A plausible camera: principal point near the middle, square pixels.
  EXPECT_NEAR(r.intrinsics.cx, 320, 60);
  EXPECT_NEAR(r.intrinsics.cy, 240, 60);
  EXPECT_NEAR(r.intrinsics.fx / r.intrinsics.fy, 1.0, 0.02);
  // Four views: the uncertainty is reported, is not zero, and keeps the verdict from "good".
  EXPECT_GT(r.sigma_fx, 0);
  EXPECT_GT(r.sigma_cx, 0);
  EXPECT_NE(r.verdict, Verdict::Good);
  EXPECT_NE(r.reason.find("views"), std::string::npos) << r.reason;
  EXPECT_NE(r.text().find("+-"), std::string::npos);
}

TEST_F(Grid36, ThreeViewsAreTooFew) {
  CalibrationSession session(gridOptions());
  for (int i = 1; i <= 3; ++i) session.feed(cv::imread(gridImage(i).string(), cv::IMREAD_GRAYSCALE), "v" + std::to_string(i));
  const CalibrationOutcome outcome = session.finish();
  EXPECT_EQ(outcome.error, CalibrationError::TooFewViews);
  EXPECT_NE(outcome.message.find("too few views"), std::string::npos) << outcome.message;
}

TEST_F(Grid36, OneViewRepeatedLooksAlike) {
  CalibrationSession session(gridOptions());
  const cv::Mat image = cv::imread(gridImage(2).string(), cv::IMREAD_GRAYSCALE);
  for (int i = 0; i < 5; ++i) session.feed(image, "copy" + std::to_string(i));
  const CalibrationOutcome outcome = session.finish();
  EXPECT_EQ(outcome.error, CalibrationError::ViewsAlike) << outcome.message;
  EXPECT_NE(outcome.message.find("look alike"), std::string::npos) << outcome.message;
}

TEST_F(Grid36, WrongPatternIsNotFound) {
  SessionOptions o = gridOptions();
  o.pattern.kind = PatternKind::Chessboard;
  o.pattern.columns = 9;
  CalibrationSession session(o);
  for (int i = 1; i <= 4; ++i) EXPECT_FALSE(session.feed(cv::imread(gridImage(i).string(), cv::IMREAD_GRAYSCALE), "v").found);
  const CalibrationOutcome outcome = session.finish();
  EXPECT_EQ(outcome.error, CalibrationError::PatternNotFound);
  EXPECT_NE(outcome.message.find("found in none"), std::string::npos) << outcome.message;
}

}  // namespace
}  // namespace diminish::calib
