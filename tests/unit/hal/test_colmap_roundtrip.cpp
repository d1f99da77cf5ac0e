// Text models written by COLMAP itself: `colmap model_converter` turns a model into COLMAP's
// binary format and back into text, and the reader must read COLMAP's text as it read ours.
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <sstream>

#include "hal/camera/datasets/readers.h"
#include "tests/unit/hal/hal_test_support.h"

using namespace diminish;
using namespace diminish::hal;
using diminish::test::datasetFixture;
using diminish::test::sharedData;
using diminish::test::TempDir;

namespace {

const std::filesystem::path kColmap = "/usr/bin/colmap";

// Runs `colmap model_converter`; COLMAP is a Qt program, so no display is asked for.
::testing::AssertionResult convert(const std::filesystem::path& in, const std::filesystem::path& out, const char* type,
                                   const std::filesystem::path& log) {
  std::filesystem::create_directories(out);
  const std::string command = "QT_QPA_PLATFORM=offscreen " + kColmap.string() + " model_converter --input_path '" +
                              in.string() + "' --output_path '" + out.string() + "' --output_type " + type + " > '" +
                              log.string() + "' 2>&1";
  if (std::system(command.c_str()) == 0) return ::testing::AssertionSuccess();
  std::ifstream text(log);
  std::stringstream output;
  output << text.rdbuf();
  return ::testing::AssertionFailure() << command << " failed:\n" << output.str();
}

void expectSameDataset(const Dataset& ours, const Dataset& colmaps) {
  ASSERT_EQ(ours.views.size(), colmaps.views.size());
  ASSERT_EQ(ours.intrinsics.has_value(), colmaps.intrinsics.has_value());
  for (size_t i = 0; i < ours.views.size(); ++i) {
    const DatasetView &a = ours.views[i], &b = colmaps.views[i];
    EXPECT_EQ(a.name, b.name);
    EXPECT_EQ(a.image_path, b.image_path);
    // COLMAP prints 17 significant digits and renormalises quaternions.
    EXPECT_LT((a.ground_truth->matrix() - b.ground_truth->matrix()).cwiseAbs().maxCoeff(), 1e-12) << a.name;
    const CameraIntrinsics* ka = ours.intrinsicsOf(i);
    const CameraIntrinsics* kb = colmaps.intrinsicsOf(i);
    ASSERT_TRUE(ka && kb);
    EXPECT_EQ(ka->width, kb->width);
    EXPECT_EQ(ka->height, kb->height);
    EXPECT_NEAR(ka->fx, kb->fx, 1e-12);
    EXPECT_NEAR(ka->fy, kb->fy, 1e-12);
    EXPECT_NEAR(ka->cx, kb->cx, 1e-12);
    EXPECT_NEAR(ka->cy, kb->cy, 1e-12);
    for (size_t k = 0; k < 8; ++k) EXPECT_NEAR(ka->distortion[k], kb->distortion[k], 1e-15) << a.name << " d" << k;
  }
}

void roundTrip(const std::filesystem::path& model, const std::filesystem::path& image_root) {
  auto ours = readColmapText(model, ColmapOptions{image_root});
  ASSERT_TRUE(ours.ok()) << ours.error();
  TempDir tmp;
  ASSERT_TRUE(convert(model, tmp / "bin", "BIN", tmp / "log.txt"));
  for (const char* file : {"cameras.bin", "images.bin", "points3D.bin"})
    ASSERT_GT(std::filesystem::file_size(tmp / "bin" / file), 0u) << file;
  // The binary model is refused with a pointer to the converter...
  auto binary = readColmapText(tmp / "bin", ColmapOptions{image_root});
  ASSERT_FALSE(binary.ok());
  EXPECT_NE(binary.error().find("model_converter"), std::string::npos) << binary.error();
  // ...and COLMAP's own text rendering of it reads back the same.
  ASSERT_TRUE(convert(tmp / "bin", tmp / "txt", "TXT", tmp / "log.txt"));
  auto colmaps = readColmapText(tmp / "txt", ColmapOptions{image_root});
  ASSERT_TRUE(colmaps.ok()) << colmaps.error();
  expectSameDataset(*ours, *colmaps);
}

}  // namespace

TEST(ColmapRoundTrip, HandWrittenModelWithEveryCameraModel) {
  if (!std::filesystem::exists(kColmap)) GTEST_SKIP() << "colmap is not installed (Debian package colmap)";
  roundTrip(datasetFixture("colmap_models"), datasetFixture("colmap_models/images"));
}

TEST(ColmapRoundTrip, VispCubeMovingModel) {
  if (!std::filesystem::exists(kColmap)) GTEST_SKIP() << "colmap is not installed (Debian package colmap)";
  const auto model = sharedData("visp-cube-moving/colmap");
  DIMINISH_SKIP_WITHOUT(model);
  roundTrip(model, sharedData("visp-cube-moving/images"));
}
