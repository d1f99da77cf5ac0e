// `diminish run` end to end, as README command (1) runs it: capture on the first frames of the
// real ViSP cube, paste a box into the rest, diminish it; and the errors bad arguments get.
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tests/unit/cli_test_support.h"

namespace {

namespace fs = std::filesystem;

using diminish::test::Ran;
using diminish::test::run;

fs::path scratch(const std::string& name) { return diminish::test::scratchFile("diminish-run-cli", name); }

const std::string kCube = std::string(DIMINISH_VISP_IMAGES_DIR) + "/cube";
const std::string kIntrinsics = std::string(DIMINISH_SOURCE_DIR) + "/config/demo/visp-cube-intrinsics.txt";
const std::string kDemo = kCube + " --intrinsics " + kIntrinsics + " --capture 0:56 --range 56:80";

size_t lines(const fs::path& file) {
  std::ifstream in(file);
  size_t n = 0;
  std::string line;
  while (std::getline(in, line)) ++n;
  return n;
}

}  // namespace

TEST(RunCli, TheDemoRemovesThePastedBoxAndWritesItsOutputs) {
  if (!fs::exists(kCube + "/image.0000.pgm")) GTEST_SKIP() << "visp-images-data is not installed";
  const fs::path out = scratch("demo");
  const Ran r = run("run " + kDemo + " --paste-box 270,200,70,90 --video --quiet --save-model " + (out / "cube.t3dm").string() +
                    " -o " + out.string());
  if (r.status != 0 && r.output.find("no GPU context") != std::string::npos) GTEST_SKIP() << r.output;
  ASSERT_EQ(r.status, 0) << r.output;
  for (const char* file : {"side_by_side.png", "side_by_side.avi", "frames.csv", "summary.json", "cube.t3dm",
                           "output/000056.png", "mask/000079.png", "side_by_side/000079.png"})
    EXPECT_TRUE(fs::exists(out / file)) << file;
  EXPECT_EQ(lines(out / "frames.csv"), 1u + 24u);
  std::ifstream in(out / "summary.json");
  const nlohmann::json summary = nlohmann::json::parse(in);
  EXPECT_EQ(summary["frames"], 24);
  EXPECT_GE(summary["diminished"].get<int>(), 23);
  EXPECT_GT(summary["psnr_roi_db"].get<double>(), 20.0);
  EXPECT_GT(summary["psnr_roi_db"].get<double>(), summary["psnr_roi_input_db"].get<double>() + 10.0);
  // The saved model carries the ROI and the up axis the run used.
  const Ran info = run("model info " + (out / "cube.t3dm").string());
  EXPECT_EQ(info.status, 0) << info.output;
  EXPECT_NE(info.output.find("scene up"), std::string::npos) << info.output;
}

TEST(RunCli, BadArgumentsGetAClearErrorAndNoOutput) {
  if (!fs::exists(kCube + "/image.0000.pgm")) GTEST_SKIP() << "visp-images-data is not installed";
  struct Case {
    std::string args, message;
  };
  const Case cases[] = {
      {"run " + kDemo + " -o " + scratch("a").string(), "no ROI"},
      {"run " + kDemo + " --paste-box 1,2,3 -o " + scratch("b").string(), "expected 4 comma-separated numbers"},
      {"run " + kDemo + " --roi-pixel x,y -o " + scratch("c").string(), "'x' is not a number"},
      {"run " + kCube + " --intrinsics " + kIntrinsics + " --capture 9:3 --cylinder 0,0,0,1,1 -o " + scratch("d").string(),
       "--capture: the range '9:3' is empty"},
      {"run /nonexistent/sequence --intrinsics " + kIntrinsics + " --cylinder 0,0,0,1,1 -o " + scratch("e").string(), "/nonexistent"},
      {"run " + kCube + " --capture 0:56 --cylinder 0,0,0,1,1 -o " + scratch("f").string(), "no camera intrinsics"},
  };
  for (const Case& c : cases) {
    const Ran r = run(c.args);
    EXPECT_NE(r.status, 0) << c.args;
    EXPECT_NE(r.output.find("diminish"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find(c.message), std::string::npos) << c.args << "\n" << r.output;
  }
}
