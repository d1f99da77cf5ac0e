// Files of an older format open and are migrated, with all their data; the schema history is
// consistent with what the code writes.
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "algo/model/model_schema.h"
#include "algo/model/model_store.h"
#include "tests/unit/model/model_test_support.h"

namespace diminish {
namespace {

using model_schema::kCurrentFormatVersion;

std::string readText(const std::string& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// The checked-in format-1 file (tests/fixtures/model/v1_model.sql), made into a database.
std::string makeFixtureModel(const test::TempDir& dir) {
  const std::string sql = readText(std::string(DIMINISH_MODEL_FIXTURES) + "/v1_model.sql");
  if (sql.empty()) throw std::runtime_error("fixture v1_model.sql not found");
  const std::string path = dir.file("v1.dimodel");
  test::execSql(path, sql);
  return path;
}

void expectFixtureContents(const ModelStore& store) {
  const TexturedModel model = store.load();
  EXPECT_EQ(model.metadata.created_utc, "2023-11-02T08:00:00Z");
  EXPECT_EQ(model.metadata.software_version, "0.0.9");
  EXPECT_EQ(model.metadata.camera_identity, "fixture-camera");
  EXPECT_EQ(model.metadata.scale_convention, "metre");
  EXPECT_EQ(model.metadata.camera_motion, "parallax");  // format 5's column is NULL: a moving camera
  EXPECT_EQ(model.metadata.metres_per_unit, 1.0);
  ASSERT_TRUE(model.metadata.calibration);
  EXPECT_EQ(model.metadata.calibration->fx, 20.0);
  EXPECT_EQ(model.metadata.calibration->distortion[0], -0.1);

  ASSERT_EQ(model.keyframes.size(), 2u);
  const Keyframe& colour = model.keyframes[0];
  EXPECT_EQ(colour.id, 1);
  EXPECT_EQ(colour.timestamp_ns, 1'000'000'000);
  EXPECT_EQ(colour.intrinsics.cy, 5.5);
  EXPECT_EQ(colour.intrinsics.distortion[1], 0.01);
  EXPECT_EQ(colour.pose.rotation, Eigen::Matrix3d::Identity());
  ASSERT_EQ(colour.image.type(), CV_8UC3);
  for (int y = 0; y < 12; ++y)
    for (int x = 0; x < 16; ++x)
      ASSERT_EQ(colour.image.at<cv::Vec3b>(y, x), cv::Vec3b(100, uint8_t(20 * y), uint8_t(10 * x))) << x << "," << y;
  const Keyframe& grey = model.keyframes[1];
  EXPECT_EQ(grey.id, 2);
  EXPECT_NEAR(grey.pose.rotation(0, 2), std::sin(0.25), 1e-15);
  EXPECT_EQ(grey.pose.translation, Eigen::Vector3d(0.5, 0, 3));
  ASSERT_EQ(grey.image.type(), CV_8UC1);
  for (int y = 0; y < 12; ++y)
    for (int x = 0; x < 16; ++x) ASSERT_EQ(grey.image.at<uint8_t>(y, x), 7 * x + 3 * y);

  ASSERT_EQ(model.vertices.size(), 4u);
  EXPECT_EQ(model.vertices[3], Eigen::Vector3f(1, 1, 0.5));
  ASSERT_EQ(model.triangles.size(), 2u);
  EXPECT_EQ(model.triangles[1], (Triangle{0, 3, 2}));
  ASSERT_EQ(model.colour_ratios.size(), 4u);
  EXPECT_EQ(model.colour_ratios[3], ColourRatio(1.75f, 1.0f, 0.625f));
  EXPECT_EQ(model.fans.size(), 4u);
  // What format 2 added starts empty.
  EXPECT_FALSE(model.scene_up);
  EXPECT_TRUE(model.rois.empty());
}

TEST(ModelMigration, HistoryEndsAtTheCurrentVersionInOrder) {
  const auto& steps = model_schema::migrations();
  ASSERT_FALSE(steps.empty());
  for (size_t i = 0; i < steps.size(); ++i) EXPECT_EQ(steps[i].to_version, int(i) + 2);
  EXPECT_EQ(steps.back().to_version, kCurrentFormatVersion);
}

TEST(ModelMigration, ANewFileHasExactlyTheCurrentSchema) {
  test::TempDir dir;
  const std::string path = dir.file("new.dimodel");
  ModelStore::create(path, {});
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
  const model_schema::Schema schema = model_schema::readSchema(db);
  sqlite3_close(db);
  EXPECT_EQ(schema, model_schema::expectedSchema(kCurrentFormatVersion));
  EXPECT_TRUE(schema.count("rois"));
  EXPECT_FALSE(model_schema::expectedSchema(1).count("rois"));
}

TEST(ModelMigration, CheckedInFormat1FileOpensMigratedWithAllItsData) {
  test::TempDir dir;
  const std::string path = makeFixtureModel(dir);
  {
    const ModelStore store = ModelStore::open(path);
    EXPECT_EQ(store.openedFormatVersion(), 1);
    EXPECT_EQ(store.formatVersionOnDisk(), kCurrentFormatVersion);
    expectFixtureContents(store);
  }
  // Migrated in place: the next open finds the current format, and the new attributes work.
  ModelStore store = ModelStore::open(path);
  EXPECT_EQ(store.openedFormatVersion(), kCurrentFormatVersion);
  store.writeSceneUp(Eigen::Vector3d(0, 0, 1));
  Roi roi;
  roi.radius = 0.2;
  roi.height = 0.3;
  store.writeRois({roi});
  EXPECT_EQ(ModelStore::open(path).readRois().size(), 1u);
  EXPECT_EQ(store.appendKeyframe(test::syntheticKeyframe(5)), 3);
}

TEST(ModelMigration, Format1FileMadeFromTheHistoricalSchemaOpens) {
  // Independent of the fixture: the historical schema text kept in the code, filled through SQL.
  test::TempDir dir;
  const std::string path = dir.file("historical.dimodel");
  const std::vector<uint8_t> png = encodeImage(test::patternImage(64, 48, 3, 5), {ImageFormat::Png, 1});
  const std::string hex = test::sqlHex(png);
  test::execSql(path, std::string("PRAGMA application_id = ") + std::to_string(model_schema::kApplicationId) +
                          "; PRAGMA user_version = 1;" + model_schema::kVersion1Sql +
                          "INSERT INTO model (id, created_utc, software_version, camera_identity, scale_convention, "
                          "metres_per_unit) VALUES (1, 'then', 'v1', 'cam', 'dataset', 0);"
                          "INSERT INTO keyframes VALUES (7, 42, 64, 48, 50, 50, 32, 24, 0, 0, 0, 0, 0, 0, 0, 0, "
                          "1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 1, 'png', 3, x'" +
                          hex + "');");
  const ModelStore store = ModelStore::open(path);
  EXPECT_EQ(store.openedFormatVersion(), 1);
  const Keyframe keyframe = store.readKeyframe(7);
  EXPECT_EQ(keyframe.timestamp_ns, 42);
  EXPECT_EQ(cv::norm(keyframe.image, test::patternImage(64, 48, 3, 5), cv::NORM_INF), 0.0);
  EXPECT_FALSE(store.readMetadata().calibration);
}

TEST(ModelMigration, ReadOnlyOpenMigratesInMemoryAndLeavesTheFileAlone) {
  test::TempDir dir;
  const std::string path = makeFixtureModel(dir);
  const std::vector<char> before = test::readBytes(path);
  OpenOptions read_only;
  read_only.read_only = true;
  {
    const ModelStore store = ModelStore::open(path, read_only);
    EXPECT_EQ(store.openedFormatVersion(), 1);
    EXPECT_EQ(store.formatVersionOnDisk(), 1);
    expectFixtureContents(store);
    EXPECT_EQ(store.readMetadata().format_version, 1);
  }
  EXPECT_EQ(test::readBytes(path), before);
}

TEST(ModelMigration, AnOldFileThatFailsValidationIsNotMigrated) {
  test::TempDir dir;
  const std::string path = makeFixtureModel(dir);
  test::execSql(path, "UPDATE triangles SET v2 = 9 WHERE id = 0");
  const std::vector<char> before = test::readBytes(path);
  try {
    ModelStore::open(path);
    FAIL() << "an invalid format-1 file was accepted";
  } catch (const ModelError& e) {
    EXPECT_NE(std::string(e.what()).find("triangle 0 references vertex 9"), std::string::npos) << e.what();
  }
  EXPECT_EQ(test::readBytes(path), before) << "the migration of a bad file was not rolled back";
}

}  // namespace
}  // namespace diminish
