// `diminish bench run` as docs/diminish.md runs it, made small: every size and model row (the still camera's too) is
// printed, and every diminish row diminishes (a warm-up that never tracks, or a large model that
// cannot be drawn, fails the command or leaves a row with nothing diminished). No time is checked.
#include <cstdlib>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "tests/unit/cli_test_support.h"

namespace {

namespace fs = std::filesystem;

using diminish::test::Ran;
using diminish::test::run;

const std::string kCube = std::string(DIMINISH_VISP_IMAGES_DIR) + "/cube";

// The cells of the table row that starts with `prefix`, or none.
std::vector<std::string> row(const std::string& output, const std::string& prefix) {
  std::istringstream in(output);
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(prefix, 0) != 0) continue;
    std::vector<std::string> cells;
    std::istringstream cellsIn(line.substr(1));
    std::string cell;
    while (std::getline(cellsIn, cell, '|')) {
      const size_t first = cell.find_first_not_of(' '), last = cell.find_last_not_of(' ');
      cells.push_back(first == std::string::npos ? "" : cell.substr(first, last - first + 1));
    }
    return cells;
  }
  return {};
}

}  // namespace

TEST(BenchRunCli, PrintsARowPerSizeAndModelAndEachDiminishes) {
  if (!fs::exists(kCube + "/image.0000.pgm")) GTEST_SKIP() << "visp-images-data is not installed";
  const Ran r = run("bench run --frames 30 --fps 30 --sizes 384x288 --keyframes 40 --keyframe-sizes 384x288 --still-sizes 384x288");
  if (r.status != 0 && r.output.find("no GPU context") != std::string::npos) GTEST_SKIP() << r.output;
  ASSERT_EQ(r.status, 0) << r.output;
  for (const char* model : {"13", "40", "1 (still)"}) {
    const std::vector<std::string> passthrough = row(r.output, std::string("| 384x288 | ") + model + " | passthrough |");
    const std::vector<std::string> diminish = row(r.output, std::string("| 384x288 | ") + model + " | diminish |");
    ASSERT_EQ(passthrough.size(), 10u) << model << " keyframes:\n" << r.output;
    ASSERT_EQ(diminish.size(), 10u) << model << " keyframes:\n" << r.output;
    EXPECT_EQ(passthrough[7], "0") << "nothing is diminished with the pipeline off";
    EXPECT_GT(std::stoi(diminish[7]), 0) << model << " keyframes: nothing diminished\n" << r.output;
    // Layer uploads a rendered frame: a number, at most every keyframe of the model; none without the pipeline.
    EXPECT_EQ(passthrough[9], "-");
    char* end = nullptr;
    const double uploads = std::strtod(diminish[9].c_str(), &end);
    EXPECT_TRUE(!diminish[9].empty() && *end == '\0') << "uploads cell '" << diminish[9] << "'";
    EXPECT_GE(uploads, 0.0);
    EXPECT_LE(uploads, std::stod(model)) << r.output;  // "1 (still)": 1
  }
  EXPECT_NE(r.output.find("| stage | paper | 384x288 | 384x288, 40 kf | 384x288, still |"), std::string::npos) << r.output;
}

TEST(BenchRunCli, ABadSizeIsRefused) {
  const Ran r = run("bench run --sizes 640by480");
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("is not WIDTHxHEIGHT"), std::string::npos) << r.output;
}
