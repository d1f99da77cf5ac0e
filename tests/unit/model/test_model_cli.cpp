// `diminish model info|verify|export|recover` on models the tests write, and on bad files.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "algo/model/model_schema.h"
#include "tests/unit/model/model_test_support.h"

namespace diminish {
namespace {

namespace fs = std::filesystem;

const std::string kDiminish = std::string(DIMINISH_BIN_DIR) + "/diminish";

test::CommandResult diminish(const std::string& arguments) { return test::runCommand(kDiminish + " " + arguments); }

class ModelCli : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(kDiminish)) GTEST_SKIP() << kDiminish << " is not built";
    path_ = dir_.file("model.dimodel");
    written_ = test::writeSampleModel(path_, 3);
  }
  test::TempDir dir_;
  std::string path_;
  TexturedModel written_;
};

TEST_F(ModelCli, InfoPrintsMetadataAndCounts) {
  const test::CommandResult result = diminish("model info " + test::quoted(path_));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_NE(result.output.find("format          " + std::to_string(model_schema::kCurrentFormatVersion) + " (current)"),
            std::string::npos)
      << result.output;
  EXPECT_NE(result.output.find("usb-0c45:6366-SN1234"), std::string::npos) << result.output;
  EXPECT_NE(result.output.find("median-depth, 0.75 m per unit"), std::string::npos) << result.output;
  EXPECT_NE(result.output.find("keyframes       3"), std::string::npos) << result.output;
  EXPECT_NE(result.output.find("64x48 colour x2, 64x48 grey x1"), std::string::npos) << result.output;
  EXPECT_NE(result.output.find("png x3"), std::string::npos) << result.output;
  EXPECT_NE(result.output.find("vertices        30"), std::string::npos) << result.output;
  EXPECT_NE(result.output.find("focal length  "), std::string::npos) << result.output;
}

TEST_F(ModelCli, InfoShowsTheZoomOfACaptureThatZoomed) {
  const double fx = written_.keyframes[0].intrinsics.fx;
  test::execSql(path_, "UPDATE keyframes SET fx = fx * 1.3, fy = fy * 1.3 WHERE id = 2");
  const test::CommandResult result = diminish("model info " + test::quoted(path_));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_NE(result.output.find("(zoomed 1.30x during the capture)"), std::string::npos) << result.output;
  const nlohmann::json info = nlohmann::json::parse(diminish("model info --json " + test::quoted(path_)).output);
  EXPECT_DOUBLE_EQ(info["focal_lengths_px"][0].get<double>(), fx);
  EXPECT_DOUBLE_EQ(info["focal_lengths_px"][1].get<double>(), fx * 1.3);
}

TEST_F(ModelCli, InfoJsonIsOneParseableObject) {
  const test::CommandResult result = diminish("model info --json " + test::quoted(path_));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  const nlohmann::json info = nlohmann::json::parse(result.output);
  EXPECT_EQ(info["keyframes"], 3);
  EXPECT_EQ(info["vertices"], written_.vertices.size());
  EXPECT_EQ(info["triangles"], written_.triangles.size());
  EXPECT_EQ(info["colour_ratios"], written_.vertices.size());
  EXPECT_EQ(info["rois"], 1);
  EXPECT_EQ(info["format_version"], model_schema::kCurrentFormatVersion);
  EXPECT_EQ(info["calibration"]["fx"], written_.metadata.calibration->fx);
  EXPECT_EQ(info["file_bytes"], fs::file_size(path_));
}

TEST_F(ModelCli, VerifyDecodesEveryImage) {
  test::CommandResult result = diminish("model verify --integrity " + test::quoted(path_));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_NE(result.output.find("OK: format " + std::to_string(model_schema::kCurrentFormatVersion) + ", 3 keyframes decoded, 30 vertices, 40 triangles, integrity_check ok"),
            std::string::npos)
      << result.output;

  test::execSql(path_, "UPDATE keyframes SET image = randomblob(500) WHERE id = 2");
  EXPECT_EQ(diminish("model info " + test::quoted(path_)).exit_code, 0) << "info does not decode images";
  result = diminish("model verify " + test::quoted(path_));
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_NE(result.output.find("diminish: " + path_ + ": keyframe 2: image blob (png, 500 bytes) is not an image"),
            std::string::npos)
      << result.output;
}

TEST_F(ModelCli, BadFilesGiveOneClearLineAndNonZeroExit) {
  struct Case {
    std::string name;
    std::vector<char> bytes;
    std::string fragment;
  };
  std::vector<char> truncated = test::readBytes(path_);
  truncated.resize(truncated.size() / 3);
  const std::vector<Case> cases = {
      {"empty", {}, "is empty (0 bytes)"},
      {"garbage", std::vector<char>(10'000, 'x'), "is not an SQLite database"},
      {"truncated", truncated, "is truncated"},
  };
  for (const Case& c : cases) {
    const std::string file = dir_.file(c.name + ".dimodel");
    test::writeBytes(file, c.bytes);
    for (const char* command : {"info", "verify", "export --ply /dev/null"}) {
      const test::CommandResult result = diminish(std::string("model ") + command + " " + test::quoted(file));
      EXPECT_EQ(result.exit_code, 1) << c.name << " " << command << ": " << result.output;
      EXPECT_EQ(result.output.rfind("diminish: " + file + ": ", 0), 0u) << "one line naming the file: " << result.output;
      EXPECT_NE(result.output.find(c.fragment), std::string::npos) << c.name << " " << command << ": " << result.output;
      EXPECT_EQ(std::count(result.output.begin(), result.output.end(), '\n'), 1) << result.output;
    }
  }
  const test::CommandResult missing = diminish("model info " + dir_.file("nothing.dimodel"));
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.output.find("no such file"), std::string::npos) << missing.output;
  const test::CommandResult newer =
      (test::execSql(path_, "PRAGMA user_version = 99"), diminish("model verify " + test::quoted(path_)));
  EXPECT_EQ(newer.exit_code, 1);
  EXPECT_NE(newer.output.find("written by a newer diminish (format 99"), std::string::npos) << newer.output;
}

TEST_F(ModelCli, ExportWritesPlyAndColmap) {
  const std::string ply = dir_.file("out.ply"), colmap = dir_.file("colmap");
  const test::CommandResult result =
      diminish("model export " + test::quoted(path_) + " --ply " + test::quoted(ply) + " --colmap " + test::quoted(colmap));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_NE(result.output.find("30 vertices, 40 faces"), std::string::npos) << result.output;
  EXPECT_GT(fs::file_size(ply), 30u * 15);
  for (const char* file : {"cameras.txt", "images.txt", "points3D.txt"}) EXPECT_TRUE(fs::exists(colmap + "/" + file));
  EXPECT_EQ(std::distance(fs::directory_iterator(colmap + "/images"), fs::directory_iterator()), 3);

  const test::CommandResult nothing = diminish("model export " + test::quoted(path_));
  EXPECT_NE(nothing.exit_code, 0);
  EXPECT_NE(nothing.output.find("needs --ply"), std::string::npos) << nothing.output;
}

TEST_F(ModelCli, ReadingCommandsLeaveAnOldFormatAloneAndRecoverUpgradesIt) {
  const std::string old = dir_.file("v1.dimodel");
  std::ifstream fixture(std::string(DIMINISH_MODEL_FIXTURES) + "/v1_model.sql");
  ASSERT_TRUE(fixture);
  test::execSql(old, std::string(std::istreambuf_iterator<char>(fixture), std::istreambuf_iterator<char>()));
  const std::vector<char> before = test::readBytes(old);
  test::CommandResult result = diminish("model info " + test::quoted(old));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_NE(result.output.find("format          1 (read through an in-memory migration to " + std::to_string(model_schema::kCurrentFormatVersion) + ""), std::string::npos)
      << result.output;
  EXPECT_EQ(diminish("model verify " + test::quoted(old)).exit_code, 0);
  EXPECT_EQ(test::readBytes(old), before);

  result = diminish("model recover " + test::quoted(old));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_NE(result.output.find("format " + std::to_string(model_schema::kCurrentFormatVersion) + " (was 1), 2 keyframes"), std::string::npos) << result.output;
  result = diminish("model info " + test::quoted(old));
  EXPECT_NE(result.output.find("format          " + std::to_string(model_schema::kCurrentFormatVersion) + " (current)"), std::string::npos) << result.output;
}

}  // namespace
}  // namespace diminish
