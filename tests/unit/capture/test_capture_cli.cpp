// `diminish capture` end to end: refuses without intrinsics, writes a model that verifies and
// exports, never writes one for a still camera.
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

TEST(CaptureCli, StillCameraWritesNoModel) {
  const std::string mbt = std::string(DIMINISH_VISP_IMAGES_DIR) + "/mbt";
  if (!fs::exists(mbt + "/cube.xml")) GTEST_SKIP() << "visp-images-data mbt/cube not installed";
  const fs::path model = scratch("desk.t3dm");
  const Ran r = run("capture " + mbt + "/cube --visp-xml " + mbt + "/cube.xml -q -o " + model.string());
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("too little parallax"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(model));
}
