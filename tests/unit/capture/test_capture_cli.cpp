// `diminish capture` end to end: refuses without intrinsics, writes a model that verifies and
// exports; a still camera's model (issue 20), and no model for a camera neither still nor moved enough.
#include <cstdlib>
#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "tests/unit/cli_test_support.h"

namespace {

namespace fs = std::filesystem;

using diminish::test::Ran;
using diminish::test::run;

fs::path scratch(const std::string& name) { return diminish::test::scratchFile("diminish-capture-cli", name); }

const std::string kCube = std::string(DIMINISH_SHARED_DIR) + "/data/visp-cube-moving";

}  // namespace

TEST(CaptureCli, RefusesWithoutIntrinsics) {
  if (!fs::exists(kCube + "/images")) GTEST_SKIP() << "visp-cube-moving not in the shared data";
  const fs::path model = scratch("none.t3dm");
  const Ran r = run("capture " + kCube + "/images -o " + model.string());
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("no camera intrinsics: give --intrinsics or calibrate the camera"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(model));
}

TEST(CaptureCli, CapturesTheCubeIntoAModelThatVerifiesAndExports) {
  if (!fs::exists(kCube + "/images")) GTEST_SKIP() << "visp-cube-moving not in the shared data";
  const fs::path model = scratch("cube.t3dm");
  const Ran r = run("capture " + kCube + "/images --intrinsics " + kCube + "/intrinsics.txt -o " + model.string() +
                    " --reference " + kCube + "/colmap/reference-poses.txt --stats " + scratch("cube.json").string());
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("frame 29 tracking"), std::string::npos) << "progress lines: " << r.output;
  EXPECT_NE(r.output.find("ATE"), std::string::npos);
  EXPECT_TRUE(fs::exists(scratch("cube.json")));
  const Ran verify = run("model verify " + model.string());
  EXPECT_EQ(verify.status, 0) << verify.output;
  const Ran exported = run("model export " + model.string() + " --ply " + scratch("cube.ply").string());
  EXPECT_EQ(exported.status, 0) << exported.output;
  // An existing file is not replaced without --overwrite.
  const Ran again = run("capture " + kCube + "/images --intrinsics " + kCube + "/intrinsics.txt -o " + model.string());
  EXPECT_NE(again.status, 0);
  EXPECT_NE(again.output.find("--overwrite"), std::string::npos) << again.output;
}

TEST(CaptureCli, StillCameraWritesAStillCameraModel) {
  const std::string mbt = std::string(DIMINISH_VISP_IMAGES_DIR) + "/mbt";
  if (!fs::exists(mbt + "/cube.xml")) GTEST_SKIP() << "visp-images-data mbt/cube not installed";
  // A fixed camera watching a hand move a box (issue 20): no parallax, a still-camera model.
  const fs::path model = scratch("desk.t3dm");
  const Ran r = run("capture " + mbt + "/cube --visp-xml " + mbt + "/cube.xml -q --overwrite -o " + model.string());
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("still camera: 1 keyframe"), std::string::npos) << r.output;
  const Ran info = run("model info " + model.string());
  EXPECT_NE(info.output.find("camera motion   still"), std::string::npos) << info.output;
  EXPECT_NE(info.output.find("keyframes       1\n"), std::string::npos) << info.output;
  EXPECT_EQ(run("model verify " + model.string()).status, 0);
}

TEST(CaptureCli, ACameraThatMovesWithoutParallaxWritesNoModel) {
  // Frames 17-21 of the cube: the camera has begun to move (not still) but not far enough to
  // bootstrap. Nothing is written, and the message says what the capture lacked.
  const fs::path model = scratch("moving.t3dm");
  fs::remove(model);
  const Ran r = run("capture " + kCube + "/images --intrinsics " + kCube + "/intrinsics.txt --start 17 --end 22 -q -o " +
                    model.string());
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("nor was it still at its end"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("no model written"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(model));
}
