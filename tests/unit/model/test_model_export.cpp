// PLY and COLMAP exports: well-formed, complete, and read back by COLMAP itself.
#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <map>
#include <sstream>

#include "algo/model/model_export.h"
#include "algo/model/model_store.h"
#include "tests/unit/model/model_test_support.h"

namespace diminish {
namespace {

namespace fs = std::filesystem;

TexturedModel sampleModel(const test::TempDir& dir) {
  const std::string path = dir.file("model.dimodel");
  test::writeSampleModel(path, 5);
  return ModelStore::open(path).load();
}

TEST(ModelExport, PlyHoldsEveryVertexAndFaceWithColours) {
  test::TempDir dir;
  const TexturedModel model = sampleModel(dir);
  const std::string ply = dir.file("mesh.ply");
  exportPly(model, ply);

  std::ifstream in(ply, std::ios::binary);
  std::string line, header;
  while (std::getline(in, line) && line != "end_header") header += line + "\n";
  EXPECT_NE(header.find("format binary_little_endian 1.0"), std::string::npos);
  EXPECT_NE(header.find("element vertex " + std::to_string(model.vertices.size())), std::string::npos) << header;
  EXPECT_NE(header.find("property uchar red"), std::string::npos);
  EXPECT_NE(header.find("element face " + std::to_string(model.triangles.size())), std::string::npos);
  for (size_t v = 0; v < model.vertices.size(); ++v) {
    float xyz[3];
    uint8_t rgb[3];
    in.read(reinterpret_cast<char*>(xyz), sizeof xyz);
    in.read(reinterpret_cast<char*>(rgb), sizeof rgb);
    EXPECT_EQ(Eigen::Vector3f(xyz[0], xyz[1], xyz[2]), model.vertices[v]);
    // The colour comes from the first keyframe that sees the vertex (keyframe 0 is colour, BGR).
    const std::optional<Eigen::Vector2d> pixel = projectIntoKeyframe(model.keyframes[0], model.vertices[v]);
    if (pixel) {
      const cv::Vec3b bgr = model.keyframes[0].image.at<cv::Vec3b>(int(std::lround(pixel->y())), int(std::lround(pixel->x())));
      EXPECT_EQ(rgb[0], bgr[2]);
      EXPECT_EQ(rgb[2], bgr[0]);
    }
  }
  for (const Triangle& triangle : model.triangles) {
    uint8_t corners = 0;
    uint32_t indices[3];
    in.read(reinterpret_cast<char*>(&corners), 1);
    in.read(reinterpret_cast<char*>(indices), sizeof indices);
    EXPECT_EQ(corners, 3);
    EXPECT_EQ(Triangle({indices[0], indices[1], indices[2]}), triangle);
  }
  EXPECT_TRUE(in.good());
  EXPECT_EQ(in.peek(), EOF) << "bytes after the last face";
}

struct ColmapImage {
  Eigen::Vector4d q;  // w x y z
  Eigen::Vector3d t;
  int camera = 0;
  std::string name;
  size_t observations = 0;
};

// images.txt by image id (reads COLMAP's own output as well as ours).
std::map<int64_t, ColmapImage> readColmapImages(const std::string& path) {
  std::map<int64_t, ColmapImage> images;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream pose(line);
    int64_t id;
    ColmapImage image;
    pose >> id >> image.q[0] >> image.q[1] >> image.q[2] >> image.q[3] >> image.t[0] >> image.t[1] >> image.t[2] >>
        image.camera >> image.name;
    std::getline(in, line);
    std::istringstream points(line);
    double x, y;
    int64_t point;
    while (points >> x >> y >> point) ++image.observations;
    images[id] = image;
  }
  return images;
}

size_t countDataLines(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  size_t n = 0;
  while (std::getline(in, line))
    if (!line.empty() && line[0] != '#') ++n;
  return n;
}

TEST(ModelExport, ColmapTextModelIsCompleteAndShiftsToColmapsPixelCentres) {
  test::TempDir dir;
  TexturedModel model;
  Keyframe keyframe = test::syntheticKeyframe(0, 1);
  keyframe.id = 1;
  keyframe.intrinsics.distortion = {};
  keyframe.pose = WorldToCamera{};
  model.keyframes = {keyframe};
  // On the optical axis: projects to (cx, cy) in OpenCV pixels, (cx + 0.5, cy + 0.5) in COLMAP's.
  model.vertices = {{0, 0, 2}, {0, 0, -2}};
  const ColmapExportSummary summary = exportColmap(model, dir.file("colmap"));
  EXPECT_EQ(summary.cameras, 1u);
  EXPECT_EQ(summary.observations, 1u);  // the point behind the camera is not seen

  std::ifstream cameras(dir.file("colmap/cameras.txt"));
  std::string line;
  while (std::getline(cameras, line) && line[0] == '#') {
  }
  std::istringstream camera(line);
  std::string id, model_name;
  int width, height;
  double fx, fy, cx, cy;
  camera >> id >> model_name >> width >> height >> fx >> fy >> cx >> cy;
  EXPECT_EQ(model_name, "PINHOLE");
  EXPECT_DOUBLE_EQ(cx, keyframe.intrinsics.cx + 0.5);
  EXPECT_DOUBLE_EQ(cy, keyframe.intrinsics.cy + 0.5);

  std::ifstream images(dir.file("colmap/images.txt"));
  while (std::getline(images, line) && line[0] == '#') {
  }
  std::getline(images, line);
  std::istringstream observation(line);
  double x, y;
  int64_t point;
  observation >> x >> y >> point;
  EXPECT_NEAR(x, keyframe.intrinsics.cx + 0.5, 1e-12);
  EXPECT_NEAR(y, keyframe.intrinsics.cy + 0.5, 1e-12);
  EXPECT_EQ(point, 1);
  EXPECT_TRUE(fs::exists(dir.file("colmap/images/") + colmapImageName(keyframe)));
}

TEST(ModelExport, ColmapReadsTheExportAndRoundTripsIt) {
  if (!fs::exists("/usr/bin/colmap")) GTEST_SKIP() << "colmap is not installed";
  test::TempDir dir;
  const TexturedModel model = sampleModel(dir);
  const std::string text = dir.file("colmap"), binary = dir.file("colmap-bin"), back = dir.file("colmap-back");
  const ColmapExportSummary summary = exportColmap(model, text);
  EXPECT_EQ(summary.images, model.keyframes.size());
  EXPECT_EQ(summary.points, model.vertices.size());
  EXPECT_GT(summary.observations, model.vertices.size());  // the keyframes overlap
  fs::create_directories(binary);
  fs::create_directories(back);

  const std::string colmap = "QT_QPA_PLATFORM=offscreen /usr/bin/colmap model_converter";
  test::CommandResult to_binary =
      test::runCommand(colmap + " --input_path " + text + " --output_path " + binary + " --output_type BIN");
  ASSERT_EQ(to_binary.exit_code, 0) << to_binary.output;
  EXPECT_TRUE(fs::exists(binary + "/images.bin"));
  test::CommandResult to_text =
      test::runCommand(colmap + " --input_path " + binary + " --output_path " + back + " --output_type TXT");
  ASSERT_EQ(to_text.exit_code, 0) << to_text.output;

  EXPECT_EQ(countDataLines(back + "/cameras.txt"), countDataLines(text + "/cameras.txt"));
  EXPECT_EQ(countDataLines(back + "/points3D.txt"), model.vertices.size());
  const std::map<int64_t, ColmapImage> ours = readColmapImages(text + "/images.txt");
  const std::map<int64_t, ColmapImage> theirs = readColmapImages(back + "/images.txt");
  ASSERT_EQ(theirs.size(), model.keyframes.size());
  for (const Keyframe& keyframe : model.keyframes) {
    ASSERT_TRUE(theirs.count(keyframe.id)) << keyframe.id;
    const ColmapImage& image = theirs.at(keyframe.id);
    EXPECT_EQ(image.name, colmapImageName(keyframe));
    EXPECT_EQ(image.observations, ours.at(keyframe.id).observations);
    EXPECT_GT(image.observations, 0u);
    // COLMAP's pose is ours: R from its quaternion, t as written.
    const Eigen::Quaterniond q(image.q[0], image.q[1], image.q[2], image.q[3]);
    EXPECT_LT((q.toRotationMatrix() - keyframe.pose.rotation).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LT((image.t - keyframe.pose.translation).cwiseAbs().maxCoeff(), 1e-12);
  }
}

}  // namespace
}  // namespace diminish
