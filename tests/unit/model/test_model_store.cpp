#include <gtest/gtest.h>

#include <fstream>

#include "algo/model/model_schema.h"
#include "algo/model/model_store.h"
#include "tests/unit/model/model_test_support.h"

namespace diminish {
namespace {

void expectSameKeyframe(const Keyframe& expected, const Keyframe& actual) {
  EXPECT_EQ(actual.id, expected.id);
  EXPECT_EQ(actual.timestamp_ns, expected.timestamp_ns);
  EXPECT_EQ(actual.intrinsics, expected.intrinsics);  // exact: doubles are stored as doubles
  EXPECT_EQ(actual.pose.rotation, expected.pose.rotation);
  EXPECT_EQ(actual.pose.translation, expected.pose.translation);
  ASSERT_EQ(actual.image.type(), expected.image.type());
  ASSERT_EQ(actual.image.size(), expected.image.size());
  EXPECT_EQ(cv::norm(actual.image, expected.image, cv::NORM_INF), 0.0) << "keyframe " << expected.id;
}

void expectSameModel(const TexturedModel& expected, const TexturedModel& actual) {
  EXPECT_EQ(actual.metadata.format_version, model_schema::kCurrentFormatVersion);
  EXPECT_EQ(actual.metadata.created_utc, expected.metadata.created_utc);
  EXPECT_EQ(actual.metadata.software_version, expected.metadata.software_version);
  EXPECT_EQ(actual.metadata.camera_identity, expected.metadata.camera_identity);
  EXPECT_EQ(actual.metadata.calibration, expected.metadata.calibration);
  EXPECT_EQ(actual.metadata.scale_convention, expected.metadata.scale_convention);
  EXPECT_EQ(actual.metadata.metres_per_unit, expected.metadata.metres_per_unit);
  EXPECT_EQ(actual.metadata.camera_motion, expected.metadata.camera_motion);
  ASSERT_EQ(actual.keyframes.size(), expected.keyframes.size());
  for (size_t i = 0; i < expected.keyframes.size(); ++i) expectSameKeyframe(expected.keyframes[i], actual.keyframes[i]);
  EXPECT_EQ(actual.vertices, expected.vertices);
  EXPECT_EQ(actual.triangles, expected.triangles);
  EXPECT_EQ(actual.colour_ratios, expected.colour_ratios);
  ASSERT_EQ(actual.fans.size(), expected.fans.size());
  for (size_t v = 0; v < expected.fans.size(); ++v) {
    EXPECT_EQ(actual.fans[v].centre, expected.fans[v].centre);
    EXPECT_EQ(actual.fans[v].triangles, expected.fans[v].triangles);
    EXPECT_EQ(actual.fans[v].neighbours, expected.fans[v].neighbours);
  }
  ASSERT_EQ(actual.scene_up.has_value(), expected.scene_up.has_value());
  if (expected.scene_up) {
    EXPECT_EQ(*actual.scene_up, *expected.scene_up);
  }
  EXPECT_EQ(actual.rois, expected.rois);
}

TEST(ModelStore, RoundTripsEveryField) {
  test::TempDir dir;
  const std::string path = dir.file("model.dimodel");
  const TexturedModel written = test::writeSampleModel(path);
  const ModelStore store = ModelStore::open(path);
  EXPECT_EQ(store.openedFormatVersion(), model_schema::kCurrentFormatVersion);
  EXPECT_EQ(store.keyframeCount(), 4);
  expectSameModel(written, store.load());
  // The same through a read-only store.
  OpenOptions read_only;
  read_only.read_only = true;
  expectSameModel(written, ModelStore::open(path, read_only).load());
}

TEST(ModelStore, RoundTripsRealTempleRingImages) {
  const std::string dir = std::string(DIMINISH_SHARED_DIR) + "/data/templeRing";
  std::ifstream par(dir + "/templeR_par.txt");
  if (!par) GTEST_SKIP() << "templeRing not available at " << dir;
  int count = 0;
  par >> count;
  test::TempDir temp;
  const std::string path = temp.file("temple.dimodel");
  ModelMetadata metadata;
  metadata.scale_convention = "dataset";
  ModelStore store = ModelStore::create(path, metadata);
  std::vector<Keyframe> written;
  for (int i = 0; i < 3; ++i) {
    std::string name;
    double k[9], r[9], t[3];
    par >> name;
    for (double& v : k) par >> v;
    for (double& v : r) par >> v;
    for (double& v : t) par >> v;
    Keyframe keyframe;
    keyframe.image = cv::imread(dir + "/" + name, cv::IMREAD_COLOR);
    ASSERT_FALSE(keyframe.image.empty()) << name;
    keyframe.intrinsics = CameraIntrinsics::pinhole(keyframe.image.cols, keyframe.image.rows, k[0], k[4], k[2], k[5]);
    Eigen::Matrix3d rotation;
    rotation << r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8];
    keyframe.pose = WorldToCamera::fromRt(orthonormalize(rotation), {t[0], t[1], t[2]});
    keyframe.timestamp_ns = i * 1'000'000'000LL;
    keyframe.id = store.appendKeyframe(keyframe);
    written.push_back(keyframe);
  }
  const ModelStore reopened = ModelStore::open(path);
  const std::vector<Keyframe> read = reopened.readKeyframes();
  ASSERT_EQ(read.size(), written.size());
  for (size_t i = 0; i < read.size(); ++i) expectSameKeyframe(written[i], read[i]);
  // Each record notes the codec and the blob size without decoding.
  for (const KeyframeRecord& record : reopened.keyframeRecords()) {
    EXPECT_EQ(record.image_codec, "png");
    EXPECT_EQ(record.image_channels, 3);
    EXPECT_GT(record.image_bytes, 10'000);
  }
  EXPECT_TRUE(reopened.integrityCheck().empty());
}

TEST(ModelStore, KeyframesOfAnotherCodecStayReadable) {
  // The codec is recorded per keyframe: if the store's choice changes, older keyframes (or
  // newer ones, in a model both versions wrote) still decode.
  test::TempDir dir;
  const std::string path = dir.file("codecs.dimodel");
  const Keyframe png = test::syntheticKeyframe(0, 3);
  ModelStore::create(path, {}).appendKeyframe(png);
  const cv::Mat colour = test::patternImage(64, 48, 3, 11), grey = test::patternImage(64, 48, 1, 12);
  const std::string copy_with_blob =
      "INSERT INTO keyframes (timestamp_ns, width, height, fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6, r11, r12, "
      "r13, r21, r22, r23, r31, r32, r33, t1, t2, t3, image_codec, image_channels, image) SELECT timestamp_ns, width, "
      "height, fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6, r11, r12, r13, r21, r22, r23, r31, r32, r33, t1, t2, t3, ";
  test::execSql(path, copy_with_blob + "'webp', 3, x'" + test::sqlHex(encodeImage(colour, {ImageFormat::Webp, 101})) +
                          "' FROM keyframes WHERE id = 1");
  test::execSql(path, copy_with_blob + "'jpeg', 1, x'" + test::sqlHex(encodeImage(grey, {ImageFormat::Jpeg, 95})) +
                          "' FROM keyframes WHERE id = 1");
  const ModelStore store = ModelStore::open(path);
  const std::vector<Keyframe> keyframes = store.readKeyframes();
  ASSERT_EQ(keyframes.size(), 3u);
  EXPECT_EQ(cv::norm(keyframes[0].image, png.image, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(keyframes[1].image, colour, cv::NORM_INF), 0.0);  // lossless WebP
  EXPECT_LT(cv::norm(keyframes[2].image, grey, cv::NORM_L1) / double(grey.total()), 3.0);  // JPEG: close
  EXPECT_EQ(store.keyframeRecords()[2].image_codec, "jpeg");
}

TEST(ModelStore, KeyframeIdsIncreaseInInsertionOrderAcrossReopens) {
  test::TempDir dir;
  const std::string path = dir.file("ids.dimodel");
  std::vector<int64_t> ids;
  {
    ModelStore store = ModelStore::create(path, {});
    ids.push_back(store.appendKeyframe(test::syntheticKeyframe(0)));
    ids.push_back(store.appendKeyframe(test::syntheticKeyframe(1)));
  }
  ModelStore store = ModelStore::open(path);
  ids.push_back(store.appendKeyframe(test::syntheticKeyframe(2)));
  EXPECT_TRUE(std::is_sorted(ids.begin(), ids.end()));
  EXPECT_EQ(std::adjacent_find(ids.begin(), ids.end()), ids.end());
  EXPECT_EQ(store.readKeyframe(ids[1]).timestamp_ns, test::syntheticKeyframe(1).timestamp_ns);
  EXPECT_THROW(store.readKeyframe(ids.back() + 100), ModelError);
}

TEST(ModelStore, CreateFillsMetadataAndRefusesToOverwrite) {
  test::TempDir dir;
  const std::string path = dir.file("m.dimodel");
  {
    ModelStore store = ModelStore::create(path, {});
    const ModelMetadata metadata = store.readMetadata();
    EXPECT_EQ(metadata.created_utc.size(), 20u) << metadata.created_utc;  // YYYY-MM-DDTHH:MM:SSZ
    EXPECT_FALSE(metadata.software_version.empty());
    EXPECT_FALSE(metadata.calibration);
    store.appendKeyframe(test::syntheticKeyframe(0));
  }
  try {
    ModelStore::create(path, {});
    FAIL() << "an existing model was overwritten";
  } catch (const ModelError& e) {
    EXPECT_NE(std::string(e.what()).find("already exists"), std::string::npos) << e.what();
  }
  EXPECT_EQ(ModelStore::open(path).keyframeCount(), 1);
  CreateOptions overwrite;
  overwrite.overwrite = true;
  ModelStore::create(path, {}, overwrite);
  EXPECT_EQ(ModelStore::open(path).keyframeCount(), 0);
}

TEST(ModelStore, WritersValidateTheirInput) {
  test::TempDir dir;
  ModelStore store = ModelStore::create(dir.file("w.dimodel"), {});
  Keyframe keyframe = test::syntheticKeyframe(0);
  keyframe.pose.rotation(0, 0) = 1.5;  // not a rotation
  EXPECT_THROW(store.appendKeyframe(keyframe), ModelError);
  keyframe = test::syntheticKeyframe(0);
  keyframe.intrinsics.width = 65;  // does not match the image
  EXPECT_THROW(store.appendKeyframe(keyframe), ModelError);
  keyframe = test::syntheticKeyframe(0);
  keyframe.image.convertTo(keyframe.image, CV_16U);
  EXPECT_THROW(store.appendKeyframe(keyframe), ModelError);
  keyframe = test::syntheticKeyframe(0);
  keyframe.intrinsics.fx = -1;
  EXPECT_THROW(store.appendKeyframe(keyframe), ModelError);
  EXPECT_EQ(store.keyframeCount(), 0);

  std::vector<Eigen::Vector3f> vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  EXPECT_THROW(store.writeGeometry(vertices, {{0, 1, 3}}), ModelError);
  vertices[1].x() = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(store.writeGeometry(vertices, {{0, 1, 2}}), ModelError);
  vertices[1].x() = 1;
  store.writeGeometry(vertices, {{0, 1, 2}});
  EXPECT_THROW(store.writeColourRatios({{1, 1, 1}}), ModelError);  // 1 ratio for 3 vertices
  EXPECT_THROW(store.writeColourRatios({{1, 1, 1}, {1, -1, 1}, {1, 1, 1}}), ModelError);
  store.writeColourRatios({{1, 1, 1}, {2, 1, 1}, {1, 1, 0.5}});
  EXPECT_EQ(store.readColourRatios().size(), 3u);

  ModelMetadata bad;
  bad.scale_convention = "furlongs";
  EXPECT_THROW(store.writeMetadata(bad), ModelError);
  ModelMetadata wobbly;
  wobbly.camera_motion = "wobbly";  // parallax or still
  EXPECT_THROW(store.writeMetadata(wobbly), ModelError);
  ModelMetadata still;
  still.camera_motion = "still";
  store.writeMetadata(still);
  EXPECT_EQ(store.readMetadata().camera_motion, "still");
  EXPECT_THROW(store.writeSceneUp(Eigen::Vector3d::Zero()), ModelError);
  Roi roi;
  roi.radius = 0;
  roi.height = 1;
  EXPECT_THROW(store.writeRois({roi}), ModelError);
}

TEST(ModelStore, NewGeometryDropsTheOldColourRatios) {
  test::TempDir dir;
  ModelStore store = ModelStore::create(dir.file("g.dimodel"), {});
  std::vector<Eigen::Vector3f> vertices;
  std::vector<Triangle> triangles;
  test::gridGeometry(3, 3, vertices, triangles);
  store.writeGeometry(vertices, triangles);
  store.writeColourRatios(std::vector<ColourRatio>(vertices.size(), ColourRatio(1, 2, 3)));
  test::gridGeometry(4, 3, vertices, triangles);
  store.writeGeometry(vertices, triangles);
  EXPECT_EQ(store.readVertices(), vertices);
  EXPECT_EQ(store.readTriangles(), triangles);
  EXPECT_TRUE(store.readColourRatios().empty());
}

TEST(ModelStore, SceneUpAndRoiAxesAreStoredAsUnitVectors) {
  test::TempDir dir;
  ModelStore store = ModelStore::create(dir.file("u.dimodel"), {});
  EXPECT_FALSE(store.readSceneUp());
  store.writeSceneUp(Eigen::Vector3d(0, 0, 4));
  EXPECT_EQ(*store.readSceneUp(), Eigen::Vector3d(0, 0, 1));
  Roi roi;
  roi.axis = {3, 0, 4};
  roi.radius = 1;
  roi.height = 2;
  store.writeRois({roi});
  EXPECT_NEAR((store.readRois().at(0).axis - Eigen::Vector3d(0.6, 0, 0.8)).norm(), 0, 1e-15);
  store.writeSceneUp(std::nullopt);
  EXPECT_FALSE(ModelStore::open(store.path()).readSceneUp());
}

// Format 6: an image region's outline round-trips beside a cylinder, bit for bit; a damaged
// outline is refused by name, and a region with too few points is not written.
TEST(ModelStore, ImageRegionRoisRoundTripAndDamagedOutlinesAreRefused) {
  test::TempDir dir;
  ModelStore store = ModelStore::create(dir.file("r.dimodel"), {});
  Roi cylinder;
  cylinder.base_centre = {0.1, 0.2, 0.3};
  cylinder.radius = 0.5;
  cylinder.height = 1;
  Roi region;
  region.outline = {Eigen::Vector3d(-0.1, 0.2, 1), Eigen::Vector3d(0.3, 0.2, 1.0000001), Eigen::Vector3d(0.1, -0.25, 0.99),
                    Eigen::Vector3d(1.0 / 3, 2.0 / 3, 1)};
  store.writeRois({cylinder, region});
  const std::vector<Roi> back = ModelStore::open(store.path(), {.read_only = true}).readRois();
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[0], cylinder);
  EXPECT_FALSE(back[0].isRegion());
  ASSERT_EQ(back[1].outline.size(), region.outline.size());
  for (size_t i = 0; i < region.outline.size(); ++i)
    EXPECT_EQ(back[1].outline[i], region.outline[i]) << i << ": " << back[1].outline[i].transpose();
  EXPECT_EQ(back[1], region);

  Roi two_points;
  two_points.outline = {Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(1, 0, 1)};
  EXPECT_THROW(store.writeRois({two_points}), ModelError);
  EXPECT_EQ(ModelStore::open(store.path(), {.read_only = true}).readRois().size(), 2u) << "a refused write changed the ROIs";

  test::execSql(store.path(), "UPDATE rois SET outline = x'00112233' WHERE id = 1");
  try {
    ModelStore::open(store.path(), {.read_only = true}).readRois();
    ADD_FAILURE() << "a 4-byte outline was read";
  } catch (const ModelError& e) {
    EXPECT_NE(std::string(e.what()).find("region of interest 1 has an outline blob of 4 bytes"), std::string::npos) << e.what();
  }
}

TEST(ModelStore, ReadOnlyStoreRefusesWrites) {
  test::TempDir dir;
  const std::string path = dir.file("r.dimodel");
  test::writeSampleModel(path, 1);
  const std::vector<char> before = test::readBytes(path);
  OpenOptions options;
  options.read_only = true;
  ModelStore store = ModelStore::open(path, options);
  try {
    store.appendKeyframe(test::syntheticKeyframe(9));
    FAIL() << "a read-only store accepted a keyframe";
  } catch (const ModelError& e) {
    EXPECT_NE(std::string(e.what()).find("read-only"), std::string::npos) << e.what();
  }
  EXPECT_THROW(store.writeGeometry({}, {}), ModelError);
  EXPECT_EQ(test::readBytes(path), before);
}

TEST(ModelStore, IsOneFileWithRollbackJournalAndDurableCommits) {
  test::TempDir dir;
  const std::string path = dir.file("j.dimodel");
  ModelStore store = ModelStore::create(path, {});
  store.appendKeyframe(test::syntheticKeyframe(0));
  // Between transactions nothing but the model file exists: no -wal, no -journal left behind.
  EXPECT_FALSE(std::filesystem::exists(path + "-wal"));
  EXPECT_FALSE(std::filesystem::exists(path + "-journal"));
  const std::vector<char> header = test::readBytes(path);
  ASSERT_GE(header.size(), 100u);
  EXPECT_EQ(header[18], 1) << "file format write version: 1 = rollback journal, 2 = WAL";
}

// Format 4: each keyframe's relocalization features (binary and float descriptors) round-trip,
// are replaced or removed per keyframe, and a file whose features do not add up is refused at open.
TEST(ModelStore, RoundTripsKeyframeFeaturesAndRefusesInconsistentOnes) {
  test::TempDir dir;
  const std::string path = dir.file("features.dimodel");
  const auto makeFeatures = [](const std::string& kind, int n, int type, int cols) {
    RelocalizationFeatures f;
    f.kind = kind;
    for (int i = 0; i < n; ++i) {
      f.pixels.emplace_back(1.5f * float(i), 2.25f * float(i));
      f.points.emplace_back(float(i), -float(i), 0.5f + float(i));
    }
    f.descriptors.create(n, cols, type);
    cv::randu(f.descriptors, 0, 255);
    return f;
  };
  Keyframe a = test::syntheticKeyframe(0), b = test::syntheticKeyframe(1), c = test::syntheticKeyframe(2);
  a.features = makeFeatures("orb", 7, CV_8U, 32);
  c.features = makeFeatures("sift", 5, CV_32F, 128);
  {
    ModelStore store = ModelStore::create(path, test::sampleMetadata());
    store.appendKeyframe(a);
    store.appendKeyframe(b);  // none
    store.appendKeyframe(c);
  }
  TexturedModel model = ModelStore::open(path).load();
  ASSERT_EQ(model.keyframes.size(), 3u);
  const auto expectSame = [](const RelocalizationFeatures& got, const RelocalizationFeatures& want) {
    EXPECT_EQ(got.kind, want.kind);
    ASSERT_EQ(got.pixels.size(), want.pixels.size());
    for (size_t i = 0; i < want.pixels.size(); ++i) {
      EXPECT_EQ(got.pixels[i], want.pixels[i]);
      EXPECT_EQ(got.points[i], want.points[i]);
    }
    EXPECT_EQ(got.descriptors.type(), want.descriptors.type());
    EXPECT_EQ(cv::norm(got.descriptors, want.descriptors, cv::NORM_INF), 0.0);
  };
  expectSame(model.keyframes[0].features, a.features);
  EXPECT_TRUE(model.keyframes[1].features.empty());
  expectSame(model.keyframes[2].features, c.features);

  {
    ModelStore store = ModelStore::open(path);
    store.writeKeyframeFeatures(model.keyframes[1].id, c.features);  // added
    store.writeKeyframeFeatures(model.keyframes[0].id, {});          // removed
    EXPECT_THROW(store.writeKeyframeFeatures(99, c.features), ModelError);
    RelocalizationFeatures bad = c.features;
    bad.points.pop_back();
    EXPECT_THROW(store.writeKeyframeFeatures(model.keyframes[1].id, bad), ModelError);
    bad = c.features;
    bad.points[0].x() = NAN;
    EXPECT_THROW(store.writeKeyframeFeatures(model.keyframes[1].id, bad), ModelError);
  }
  model = ModelStore::open(path).load();
  EXPECT_TRUE(model.keyframes[0].features.empty());
  expectSame(model.keyframes[1].features, c.features);

  // Edited by hand: a count that does not match the blobs.
  test::execSql(path, "UPDATE keyframe_features SET count = count + 1");
  try {
    ModelStore::open(path);
    ADD_FAILURE() << "opened a model whose features do not add up";
  } catch (const ModelError& e) {
    EXPECT_NE(std::string(e.what()).find("features: blob sizes do not match"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace diminish
