// `diminish replay` end to end: the built tool on real data and on bad input.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <sstream>

#include <opencv2/imgcodecs.hpp>

#include "tests/unit/hal/hal_test_support.h"

using diminish::test::datasetFixture;
using diminish::test::sharedData;
using diminish::test::TempDir;
using ::testing::HasSubstr;
using ::testing::Not;

namespace {

const std::filesystem::path kTool = std::filesystem::path(DIMINISH_BIN_DIR) / "diminish";

struct ToolRun {
  int status = -1;
  std::string out, err;
};

ToolRun runTool(const std::string& arguments, const TempDir& tmp) {
  const std::string command = kTool.string() + " " + arguments + " > '" + (tmp / "out.txt").string() + "' 2> '" +
                              (tmp / "err.txt").string() + "'";
  ToolRun run;
  const int raw = std::system(command.c_str());
  run.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
  auto slurp = [](const std::filesystem::path& p) {
    std::ifstream in(p);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  };
  run.out = slurp(tmp / "out.txt");
  run.err = slurp(tmp / "err.txt");
  return run;
}

}  // namespace

TEST(ReplayCommand, PlaysWritesAndSummarises) {
  if (!std::filesystem::exists(kTool)) GTEST_SKIP() << kTool << " is not built";
  const auto temple = sharedData("templeRing");
  DIMINISH_SKIP_WITHOUT(temple);
  TempDir tmp;
  const ToolRun run = runTool(
      "replay '" + temple.string() + "' --fast --start 2 --max-frames 3 --output '" + (tmp / "frames").string() + "'",
      tmp);
  ASSERT_EQ(run.status, 0) << run.err;
  EXPECT_THAT(run.out, HasSubstr("source:       middlebury"));
  EXPECT_THAT(run.out, HasSubstr("frames:       3 (source indices 2 to 4), 640x480 BGR"));
  EXPECT_THAT(run.out, HasSubstr("fx 1520.4 fy 1525.9 cx 302.32 cy 246.87, no distortion"));
  EXPECT_THAT(run.out, HasSubstr("ground truth: 3 of 3 frames"));
  EXPECT_THAT(run.out, HasSubstr("made from the rate"));
  EXPECT_THAT(run.out, Not(HasSubstr("frame 0:")));  // no per-frame lines without --verbose
  for (const char* name : {"000000.png", "000001.png", "000002.png"}) {
    const cv::Mat written = cv::imread((tmp / "frames" / name).string(), cv::IMREAD_UNCHANGED);
    EXPECT_EQ(written.size(), cv::Size(640, 480)) << name;
  }
  // The first one written is templeR0003.png, untouched.
  const cv::Mat original = cv::imread((temple / "templeR0003.png").string(), cv::IMREAD_COLOR);
  const cv::Mat written = cv::imread((tmp / "frames/000000.png").string(), cv::IMREAD_COLOR);
  EXPECT_EQ(cv::norm(original, written, cv::NORM_INF), 0);
  EXPECT_FALSE(std::filesystem::exists(tmp / "frames/000003.png"));
}

TEST(ReplayCommand, UndistortsWithTheGivenIntrinsics) {
  if (!std::filesystem::exists(kTool)) GTEST_SKIP() << kTool << " is not built";
  const auto images = sharedData("visp-cube-moving/images");
  DIMINISH_SKIP_WITHOUT(images);
  TempDir tmp;
  const ToolRun run = runTool("replay '" + images.string() + "' --intrinsics '" +
                                  sharedData("visp-cube-moving/intrinsics.txt").string() +
                                  "' --fast --end 2 --undistort --verbose --output '" + (tmp / "frames").string() + "'",
                              tmp);
  ASSERT_EQ(run.status, 0) << run.err;
  EXPECT_THAT(run.out, HasSubstr("frame 0: source index 0"));
  EXPECT_THAT(run.out, HasSubstr("frame 1: source index 1"));
  EXPECT_THAT(run.out, HasSubstr("384x288 grey"));
  EXPECT_THAT(run.out, HasSubstr("distortion -0.0976796"));
  EXPECT_THAT(run.out, HasSubstr("undistorted:  yes"));
  // Undistortion moves the pixels: the written frame differs from the source image.
  const cv::Mat original = cv::imread((images / "image.0000.png").string(), cv::IMREAD_UNCHANGED);
  const cv::Mat written = cv::imread((tmp / "frames/000000.png").string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(written.size(), original.size());
  EXPECT_GT(cv::norm(original, written, cv::NORM_L1) / original.total(), 1.0);
}

TEST(ReplayCommand, ClearErrors) {
  if (!std::filesystem::exists(kTool)) GTEST_SKIP() << kTool << " is not built";
  TempDir tmp;
  ToolRun run = runTool("replay /no/such/sequence", tmp);
  EXPECT_NE(run.status, 0);
  EXPECT_THAT(run.err, HasSubstr("diminish: replay: /no/such/sequence: does not exist"));

  run = runTool("replay '" + datasetFixture("tum").string() + "' --loop", tmp);
  EXPECT_NE(run.status, 0);
  EXPECT_THAT(run.err, HasSubstr("--max-frames"));

  run = runTool("replay '" + datasetFixture("tum").string() + "' --undistort --fast", tmp);
  EXPECT_NE(run.status, 0);
  EXPECT_THAT(run.err, HasSubstr("--undistort needs intrinsics"));

  run = runTool("replay '" + datasetFixture("tum").string() + "' --fast --fps 10", tmp);
  EXPECT_NE(run.status, 0);
  EXPECT_THAT(run.err, HasSubstr("excludes"));

  run = runTool("replay '" + datasetFixture("tum").string() + "' --fast --tum-camera fr3", tmp);
  EXPECT_NE(run.status, 0);
  EXPECT_THAT(run.err, HasSubstr("is 16x12 but its calibration is for 640x480"));

  // Looping a 5-frame sequence for 12 frames, at the recorded 50 fps.
  run = runTool("replay '" + datasetFixture("tum").string() + "' --loop --max-frames 12", tmp);
  ASSERT_EQ(run.status, 0) << run.err;
  EXPECT_THAT(run.out, HasSubstr("frames:       12 (source indices 0 to 1)"));
  EXPECT_THAT(run.out, HasSubstr("recorded, mean interval 20.000 ms (50.000 fps)"));
  EXPECT_THAT(run.out, HasSubstr("ground truth: 8 of 12 frames"));
}
