// The dataset readers on real data the project did not write (the shared data, Debian's
// visp-images-data) and on small fixtures written after each format's documentation.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "hal/camera/datasets/readers.h"
#include "tests/unit/hal/hal_test_support.h"

using namespace diminish;
using namespace diminish::hal;
using diminish::test::datasetFixture;
using diminish::test::sharedData;
using diminish::test::vispImages;
using ::testing::HasSubstr;

namespace {

void expectAllRigid(const Dataset& d) {
  for (const auto& v : d.views) {
    ASSERT_TRUE(v.ground_truth) << v.name;
    EXPECT_TRUE(v.ground_truth->isRigid(1e-9)) << v.name;
  }
}

// reference-poses.txt (camera-to-world, by frame index) must describe the same cameras as the
// COLMAP model's images.txt (world-to-camera, by name): two files, two conventions, one truth.
void expectMatchesReferencePoses(const Dataset& d, const std::filesystem::path& reference_file) {
  auto reference = readTrajectory(reference_file);
  ASSERT_TRUE(reference.ok()) << reference.error();
  ASSERT_EQ(reference->size(), d.views.size());
  for (const TrajectoryPose& p : *reference) {
    const auto index = static_cast<size_t>(p.stamp);
    ASSERT_EQ(static_cast<double>(index), p.stamp);
    ASSERT_LT(index, d.views.size());
    const WorldToCamera& w2c = *d.views[index].ground_truth;
    EXPECT_LT((w2c.cameraCentre() - p.camera_to_world.cameraCentre()).norm(), 1e-6) << d.views[index].name;
    EXPECT_LT(rotationAngleBetween(w2c.inverse().rotation, p.camera_to_world.rotation), 1e-6) << d.views[index].name;
  }
}

}  // namespace

// ---- natural order ---------------------------------------------------------------------------

TEST(NaturalOrder, NumbersCompareAsNumbers) {
  EXPECT_TRUE(naturalLess("img2.png", "img10.png"));
  EXPECT_FALSE(naturalLess("img10.png", "img2.png"));
  EXPECT_TRUE(naturalLess("frame9", "frame10"));
  EXPECT_TRUE(naturalLess("a", "b"));
  EXPECT_TRUE(naturalLess("img", "img1"));
  EXPECT_TRUE(naturalLess("image.0009.pgm", "image.0010.pgm"));
  EXPECT_FALSE(naturalLess("x1", "x1"));
  // Equal numbers with different zero padding still get a strict, total order.
  EXPECT_NE(naturalLess("img01", "img1"), naturalLess("img1", "img01"));
  std::vector<std::string> names = {"f10", "f1", "f100", "f2", "f02b", "f20"};
  std::sort(names.begin(), names.end(), [](auto& a, auto& b) { return naturalLess(a, b); });
  EXPECT_EQ(names, (std::vector<std::string>{"f1", "f2", "f02b", "f10", "f20", "f100"}));
}

// ---- Middlebury (real data) ------------------------------------------------------------------

TEST(Middlebury, TempleRing) {
  const auto dir = sharedData("templeRing");
  DIMINISH_SKIP_WITHOUT(dir);
  auto d = readMiddlebury(dir);
  ASSERT_TRUE(d.ok()) << d.error();
  EXPECT_EQ(d->format, "middlebury");
  ASSERT_EQ(d->views.size(), 47u);
  EXPECT_EQ(d->views.front().name, "templeR0001.png");
  EXPECT_EQ(d->views.back().name, "templeR0047.png");
  ASSERT_TRUE(d->intrinsics);  // one K for every view in templeR_par.txt
  EXPECT_EQ(d->intrinsics->width, 640);
  EXPECT_EQ(d->intrinsics->height, 480);
  EXPECT_DOUBLE_EQ(d->intrinsics->fx, 1520.4);
  EXPECT_DOUBLE_EQ(d->intrinsics->fy, 1525.9);
  EXPECT_DOUBLE_EQ(d->intrinsics->cx, 302.32);
  EXPECT_DOUBLE_EQ(d->intrinsics->cy, 246.87);
  EXPECT_FALSE(d->intrinsics->hasDistortion());
  expectAllRigid(*d);
  // templeR0001's R and t as the file prints them.
  const WorldToCamera& first = *d->views.front().ground_truth;
  EXPECT_NEAR(first.rotation(0, 1), 0.98329680886213122, 1e-9);
  EXPECT_NEAR(first.rotation(2, 2), -0.98216479887691122, 1e-9);
  EXPECT_NEAR(first.translation.x(), -0.0292149526928, 1e-12);
  EXPECT_NEAR(first.translation.z(), 0.52269561933, 1e-12);
  // A ring of viewpoints: every camera centre is about as far from the object (README's box).
  const Eigen::Vector3d object =
      0.5 * (Eigen::Vector3d(-0.023121, -0.038009, -0.091940) + Eigen::Vector3d(0.078626, 0.121636, -0.017395));
  double min_r = 1e9, max_r = 0;
  for (const auto& v : d->views) {
    const double r = (v.ground_truth->cameraCentre() - object).norm();
    min_r = std::min(min_r, r);
    max_r = std::max(max_r, r);
    EXPECT_GT(v.ground_truth->apply(object).z(), 0.3) << v.name << " does not look at the temple";
  }
  EXPECT_LT(max_r / min_r, 1.1);
  EXPECT_FALSE(d->hasTimestamps());
}

TEST(Middlebury, DinoFromTheParFile) {
  const auto par = sharedData("dino/dino_par.txt");
  DIMINISH_SKIP_WITHOUT(par);
  auto d = readMiddlebury(par);
  ASSERT_TRUE(d.ok()) << d.error();
  ASSERT_EQ(d->views.size(), 48u);
  EXPECT_EQ(d->views.front().name, "dino0001.png");
  EXPECT_EQ(d->views.front().image_path, sharedData("dino/dino0001.png"));
  ASSERT_TRUE(d->intrinsics);
  EXPECT_DOUBLE_EQ(d->intrinsics->fx, 3310.4);
  EXPECT_DOUBLE_EQ(d->intrinsics->fy, 3325.5);
  EXPECT_DOUBLE_EQ(d->intrinsics->cx, 316.73);
  EXPECT_DOUBLE_EQ(d->intrinsics->cy, 200.55);
  EXPECT_EQ(d->intrinsics->width, 640);
  expectAllRigid(*d);
  EXPECT_NEAR(d->views.front().ground_truth->translation.z(), 0.66025659732745012, 1e-12);
}

// ---- COLMAP text models (real data, written by COLMAP 3.8) -----------------------------------

TEST(ColmapText, Kitti07) {
  const auto model = sharedData("kitti07/colmap");
  DIMINISH_SKIP_WITHOUT(model);
  auto d = readColmapText(model);
  ASSERT_TRUE(d.ok()) << d.error();
  ASSERT_EQ(d->views.size(), 160u);
  // images.txt lists them from 000159 down; views come in name order, found in image_0/.
  EXPECT_EQ(d->views.front().name, "000000.png");
  EXPECT_EQ(d->views.back().name, "000159.png");
  EXPECT_TRUE(std::filesystem::equivalent(d->views.front().image_path, sharedData("kitti07/image_0/000000.png")));
  ASSERT_TRUE(d->intrinsics);
  EXPECT_EQ(d->intrinsics->width, 1226);
  EXPECT_EQ(d->intrinsics->height, 370);
  EXPECT_DOUBLE_EQ(d->intrinsics->fx, 707.09119999999996);
  EXPECT_DOUBLE_EQ(d->intrinsics->fy, 707.09119999999996);
  // COLMAP's pixel centres are at +0.5: OpenCV's principal point is half a pixel less.
  EXPECT_DOUBLE_EQ(d->intrinsics->cx, 601.88729999999998 - 0.5);
  EXPECT_DOUBLE_EQ(d->intrinsics->cy, 183.1104 - 0.5);
  expectAllRigid(*d);
  expectMatchesReferencePoses(*d, model / "reference-poses.txt");
  // The car drives forward: the camera centre moves well away from where it started.
  EXPECT_GT((d->views.back().ground_truth->cameraCentre() - d->views.front().ground_truth->cameraCentre()).norm(), 1.0);
}

TEST(ColmapText, VispCubeMovingFoundThroughImagesFolder) {
  const auto model = sharedData("visp-cube-moving/colmap");
  DIMINISH_SKIP_WITHOUT(model);
  auto d = readColmapText(model);
  ASSERT_TRUE(d.ok()) << d.error();
  ASSERT_EQ(d->views.size(), 80u);
  EXPECT_EQ(d->views[17].name, "image.0017.png");
  EXPECT_TRUE(
      std::filesystem::equivalent(d->views[17].image_path, sharedData("visp-cube-moving/images/image.0017.png")));
  ASSERT_TRUE(d->intrinsics);
  EXPECT_EQ(d->intrinsics->width, 384);
  EXPECT_EQ(d->intrinsics->height, 288);
  EXPECT_DOUBLE_EQ(d->intrinsics->fx, 595.4824758878633);
  EXPECT_DOUBLE_EQ(d->intrinsics->fy, 595.4824758878633);
  EXPECT_DOUBLE_EQ(d->intrinsics->cx, 191.5);
  EXPECT_DOUBLE_EQ(d->intrinsics->distortion[0], -0.097679614601164172);
  for (size_t k = 1; k < 8; ++k) EXPECT_EQ(d->intrinsics->distortion[k], 0.0);
  expectAllRigid(*d);
  expectMatchesReferencePoses(*d, model / "reference-poses.txt");
}

TEST(ColmapText, ExplicitImageRootIsChecked) {
  const auto model = sharedData("visp-cube-moving/colmap");
  DIMINISH_SKIP_WITHOUT(model);
  auto wrong = readColmapText(model, ColmapOptions{sharedData("kitti07/image_0")});
  ASSERT_FALSE(wrong.ok());
  EXPECT_THAT(wrong.error(), HasSubstr("image.00"));
  EXPECT_THAT(wrong.error(), HasSubstr("is not in"));
}

// ---- intrinsics text file, ViSP XML and plain folders (real data) -----------------------------

TEST(IntrinsicsText, SharedDataFile) {
  const auto file = sharedData("visp-cube-moving/intrinsics.txt");
  DIMINISH_SKIP_WITHOUT(file);
  auto c = readIntrinsicsText(file, {384, 288});
  ASSERT_TRUE(c.ok()) << c.error();
  EXPECT_DOUBLE_EQ(c->fx, 595.4824758878633);
  EXPECT_DOUBLE_EQ(c->fy, 595.4824758878633);
  EXPECT_DOUBLE_EQ(c->cx, 192);
  EXPECT_DOUBLE_EQ(c->cy, 144);
  EXPECT_DOUBLE_EQ(c->distortion[0], -0.097679614601164172);
  EXPECT_EQ(c->width, 384);
  EXPECT_EQ(c->height, 288);
}

TEST(VispXml, MbtCubeSequence) {
  const auto dir = vispImages("mbt/cube");
  DIMINISH_SKIP_WITHOUT(dir);
  auto d = readVispSequence(dir, vispImages("mbt/cube.xml"));
  ASSERT_TRUE(d.ok()) << d.error();
  EXPECT_EQ(d->format, "visp");
  ASSERT_EQ(d->views.size(), 218u);
  EXPECT_EQ(d->views.front().name, "image0000.pgm");
  EXPECT_EQ(d->views.back().name, "image0217.pgm");
  ASSERT_TRUE(d->intrinsics);
  EXPECT_EQ(d->intrinsics->width, 640);
  EXPECT_EQ(d->intrinsics->height, 480);
  EXPECT_DOUBLE_EQ(d->intrinsics->fx, 547.7367575);
  EXPECT_DOUBLE_EQ(d->intrinsics->fy, 542.0744058);
  EXPECT_DOUBLE_EQ(d->intrinsics->cx, 338.7036994);
  EXPECT_DOUBLE_EQ(d->intrinsics->cy, 234.5083345);
  EXPECT_FALSE(d->intrinsics->hasDistortion());
  EXPECT_EQ(d->groundTruthCount(), 0u);
  // cube.xml (a tracker <conf> file) has no distortion model to give.
  auto distorted = readVispSequence(dir, vispImages("mbt/cube.xml"), {"", true});
  ASSERT_FALSE(distorted.ok());
  EXPECT_THAT(distorted.error(), HasSubstr("perspectiveProjWithDistortion"));
}

TEST(ImageDirectory, VispCubePgm) {
  const auto dir = vispImages("cube");
  DIMINISH_SKIP_WITHOUT(dir);
  auto d = readImageDirectory(dir);
  ASSERT_TRUE(d.ok()) << d.error();
  ASSERT_EQ(d->views.size(), 80u);
  for (size_t i = 0; i < d->views.size(); ++i) {
    char name[32];
    std::snprintf(name, sizeof name, "image.%04zu.pgm", i);
    EXPECT_EQ(d->views[i].name, name);
  }
  EXPECT_FALSE(d->intrinsics);
  auto size = probeImageSize(d->views.front().image_path);
  ASSERT_TRUE(size.ok());
  EXPECT_EQ(*size, cv::Size(384, 288));
}

TEST(ImageDirectory, EmptyOrMissingFolder) {
  diminish::test::TempDir tmp;
  diminish::test::writeText(tmp / "notes.txt", "no images here");
  auto empty = readImageDirectory(tmp.path());
  ASSERT_FALSE(empty.ok());
  EXPECT_THAT(empty.error(), HasSubstr("holds no images"));
  auto missing = readImageDirectory(tmp / "nowhere");
  ASSERT_FALSE(missing.ok());
  EXPECT_THAT(missing.error(), HasSubstr("not a folder"));
}

// ---- NeRF fixtures ---------------------------------------------------------------------------

TEST(Nerf, BlenderSceneWithCameraAngleOnly) {
  auto d = readNerf(datasetFixture("nerf_blender"));
  ASSERT_TRUE(d.ok()) << d.error();
  ASSERT_EQ(d->views.size(), 3u);
  // file_path has no extension: the .png beside it is found.
  EXPECT_EQ(d->views[0].image_path.filename(), "r_0.png");
  EXPECT_EQ(d->views[0].name, "./train/r_0");
  ASSERT_TRUE(d->intrinsics);
  EXPECT_EQ(d->intrinsics->width, 16);  // from the image: the file gives no w, h
  EXPECT_EQ(d->intrinsics->height, 12);
  const double f = 0.5 * 16 / std::tan(0.5 * 0.6911112070083618);
  EXPECT_NEAR(d->intrinsics->fx, f, 1e-12);
  EXPECT_NEAR(d->intrinsics->fy, f, 1e-12);
  EXPECT_DOUBLE_EQ(d->intrinsics->cx, 7.5);  // the image centre in OpenCV's convention
  EXPECT_DOUBLE_EQ(d->intrinsics->cy, 5.5);
  expectAllRigid(*d);

  // Frame 0: OpenGL camera at (0, 0, 4) looking down -z at the origin, y up.
  const WorldToCamera& w2c = *d->views[0].ground_truth;
  EXPECT_LT((w2c.apply({0, 0, 0}) - Eigen::Vector3d(0, 0, 4)).norm(), 1e-12);   // in front: +z
  EXPECT_LT((w2c.apply({1, 0, 0}) - Eigen::Vector3d(1, 0, 4)).norm(), 1e-12);   // x stays right
  EXPECT_LT((w2c.apply({0, 1, 0}) - Eigen::Vector3d(0, -1, 4)).norm(), 1e-12);  // world up is image up (-y)
  // Frame 1: camera at (4, 0, 0) looking at the origin.
  const WorldToCamera& side = *d->views[1].ground_truth;
  EXPECT_LT((side.cameraCentre() - Eigen::Vector3d(4, 0, 0)).norm(), 1e-12);
  EXPECT_LT((side.apply({0, 0, 0}) - Eigen::Vector3d(0, 0, 4)).norm(), 1e-12);
  EXPECT_LT((side.opticalAxis() - Eigen::Vector3d(-1, 0, 0)).norm(), 1e-12);
  // Frame 2 (a lego-scene camera): it too looks at the origin, 4 units away.
  const WorldToCamera& lego = *d->views[2].ground_truth;
  EXPECT_NEAR(lego.cameraCentre().norm(), 4.03, 0.01);
  const Eigen::Vector3d origin = lego.apply({0, 0, 0});
  EXPECT_GT(origin.z(), 3.9);
  EXPECT_LT(origin.head<2>().norm() / origin.z(), 0.02);
}

TEST(Nerf, InstantNgpFileWithFullCalibration) {
  auto d = readNerf(datasetFixture("nerf_ngp/transforms.json"));
  ASSERT_TRUE(d.ok()) << d.error();
  ASSERT_EQ(d->views.size(), 2u);
  ASSERT_TRUE(d->intrinsics);
  const CameraIntrinsics& c = *d->intrinsics;
  EXPECT_EQ(c.width, 16);
  EXPECT_EQ(c.height, 12);
  EXPECT_DOUBLE_EQ(c.fx, 10.5);
  EXPECT_DOUBLE_EQ(c.fy, 10.25);
  EXPECT_DOUBLE_EQ(c.cx, 7.75);  // 8.25 with pixel centres at +0.5
  EXPECT_DOUBLE_EQ(c.cy, 5.25);
  EXPECT_DOUBLE_EQ(c.distortion[0], -0.05);   // k1
  EXPECT_DOUBLE_EQ(c.distortion[1], 0.01);    // k2
  EXPECT_DOUBLE_EQ(c.distortion[2], 0.001);   // p1
  EXPECT_DOUBLE_EQ(c.distortion[3], -0.002);  // p2
  EXPECT_DOUBLE_EQ(c.distortion[4], 0.0);
  expectAllRigid(*d);
  // Frame 0 is an OpenGL camera at (0.5, -3, 0.25) looking along world +y, up along +z.
  const WorldToCamera& w2c = *d->views[0].ground_truth;
  EXPECT_LT((w2c.cameraCentre() - Eigen::Vector3d(0.5, -3, 0.25)).norm(), 1e-12);
  EXPECT_LT((w2c.opticalAxis() - Eigen::Vector3d(0, 1, 0)).norm(), 1e-12);
  EXPECT_LT((w2c.rotation.row(1).transpose() - Eigen::Vector3d(0, 0, -1)).norm(), 1e-12);  // image down = world -z
}

TEST(Nerf, PerFrameIntrinsicsAndPrecedence) {
  diminish::test::TempDir tmp;
  const std::string image = datasetFixture("nerf_ngp/images/0001.jpg").string();
  const std::string identity = "[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]";
  // nerfstudio style: the calibration per frame; fl_x beats camera_angle_x; fl_y defaults to fl_x.
  diminish::test::writeText(tmp / "transforms.json", R"({
    "camera_model": "OPENCV", "camera_angle_x": 0.5, "w": 16, "h": 12,
    "frames": [
      {"file_path": ")" + image + R"(", "fl_x": 30, "transform_matrix": )" +
                                                         identity + R"(},
      {"file_path": ")" + image + R"(", "fl_x": 40, "fl_y": 41, "cx": 9, "cy": 7, "k1": 0.1,
       "transform_matrix": )" + identity + R"(}]})");
  auto d = readNerf(tmp.path());
  ASSERT_TRUE(d.ok()) << d.error();
  EXPECT_FALSE(d->intrinsics);
  ASSERT_TRUE(d->views[0].intrinsics && d->views[1].intrinsics);
  EXPECT_DOUBLE_EQ(d->views[0].intrinsics->fx, 30);
  EXPECT_DOUBLE_EQ(d->views[0].intrinsics->fy, 30);
  EXPECT_DOUBLE_EQ(d->views[0].intrinsics->cx, 7.5);
  EXPECT_DOUBLE_EQ(d->views[1].intrinsics->fy, 41);
  EXPECT_DOUBLE_EQ(d->views[1].intrinsics->cx, 8.5);
  EXPECT_DOUBLE_EQ(d->views[1].intrinsics->distortion[0], 0.1);
  EXPECT_EQ(d->intrinsicsOf(1), &*d->views[1].intrinsics);
}

// ---- COLMAP fixture: one camera per supported model ------------------------------------------

TEST(ColmapText, EveryCameraModel) {
  auto d = readColmapText(datasetFixture("colmap_models"));
  ASSERT_TRUE(d.ok()) << d.error();
  ASSERT_EQ(d->views.size(), 6u);
  std::vector<std::string> names;
  for (const auto& v : d->views) names.push_back(v.name);
  EXPECT_EQ(names, (std::vector<std::string>{"frame1.png", "frame2.png", "frame3.png", "frame10.png", "frame11.png",
                                             "frame20.png"}));
  EXPECT_FALSE(d->intrinsics);  // six cameras: each view has its own
  auto at = [&](size_t i) { return *d->views[i].intrinsics; };
  // SIMPLE_PINHOLE f cx cy
  EXPECT_DOUBLE_EQ(at(0).fx, 20.5);
  EXPECT_DOUBLE_EQ(at(0).fy, 20.5);
  EXPECT_DOUBLE_EQ(at(0).cx, 7.5);
  EXPECT_DOUBLE_EQ(at(0).cy, 5.5);
  EXPECT_FALSE(at(0).hasDistortion());
  // PINHOLE fx fy cx cy
  EXPECT_DOUBLE_EQ(at(1).fy, 21.5);
  EXPECT_DOUBLE_EQ(at(1).cx, 7.75);
  // SIMPLE_RADIAL f cx cy k
  EXPECT_DOUBLE_EQ(at(2).fx, 19);
  EXPECT_DOUBLE_EQ(at(2).distortion[0], -0.125);
  EXPECT_DOUBLE_EQ(at(2).distortion[1], 0);
  // RADIAL f cx cy k1 k2
  EXPECT_DOUBLE_EQ(at(3).distortion[0], -0.125);
  EXPECT_DOUBLE_EQ(at(3).distortion[1], 0.0625);
  // OPENCV fx fy cx cy k1 k2 p1 p2
  EXPECT_DOUBLE_EQ(at(4).fy, 21);
  EXPECT_DOUBLE_EQ(at(4).cy, 5.75);
  EXPECT_EQ(at(4).distortionCoefficients(), (std::vector<double>{-0.1, 0.02, 0.001, -0.002, 0}));
  // FULL_OPENCV adds k3 k4 k5 k6: OpenCV's rational model.
  EXPECT_EQ(at(5).distortionCoefficients(),
            (std::vector<double>{-0.1, 0.02, 0.001, -0.002, 0.003, 0.01, 0.002, 0.0005}));
  // frame10: a quarter turn about z, then t = (1, 2, 3).
  const WorldToCamera& w2c = *d->views[3].ground_truth;
  EXPECT_LT((w2c.apply({1, 0, 0}) - Eigen::Vector3d(1, 3, 3)).norm(), 1e-12);
  EXPECT_LT((w2c.translation - Eigen::Vector3d(1, 2, 3)).norm(), 1e-15);
  expectAllRigid(*d);
}

// ---- TUM RGB-D fixture -----------------------------------------------------------------------

TEST(Tum, TimestampsAndNearestGroundTruth) {
  auto d = readTum(datasetFixture("tum"));
  ASSERT_TRUE(d.ok()) << d.error();
  ASSERT_EQ(d->views.size(), 5u);
  EXPECT_TRUE(d->hasTimestamps());
  for (size_t i = 0; i < 5; ++i) EXPECT_EQ(*d->views[i].timestamp_ns, 1305031102100000000 + int64_t(i) * 20000000);
  EXPECT_EQ(d->views[2].name, "rgb/1305031102.140000.png");
  EXPECT_FALSE(d->intrinsics);  // TUM's files carry none
  // groundtruth.txt has a gap from .119 to .185: frames .140 and .160 have no pose within 20 ms.
  ASSERT_TRUE(d->views[0].ground_truth);
  ASSERT_TRUE(d->views[1].ground_truth);
  EXPECT_FALSE(d->views[2].ground_truth);
  EXPECT_FALSE(d->views[3].ground_truth);
  ASSERT_TRUE(d->views[4].ground_truth);
  // Nearest in time: .100 takes .0990 (not .1090), .120 takes .1190, .180 takes .1850.
  EXPECT_NEAR(d->views[0].ground_truth->cameraCentre().x(), 1.0, 1e-12);
  EXPECT_NEAR(d->views[1].ground_truth->cameraCentre().x(), 1.2, 1e-12);
  EXPECT_NEAR(d->views[4].ground_truth->cameraCentre().x(), 1.3, 1e-12);
  EXPECT_NEAR(d->views[4].ground_truth->cameraCentre().z(), 1.5, 1e-12);
  // 3 degrees about z (qz = 0.0262), camera-to-world.
  EXPECT_NEAR(d->views[4].ground_truth->inverse().rotation(1, 0), std::sin(3 * M_PI / 180), 1e-3);
  expectAllRigid(Dataset{"", "", {}, {d->views[0], d->views[1], d->views[4]}});

  // A wider tolerance reaches across the gap.
  auto wide = readTum(datasetFixture("tum/rgb.txt"), TumOptions{std::nullopt, 0.03});
  ASSERT_TRUE(wide.ok()) << wide.error();
  EXPECT_EQ(wide->groundTruthCount(), 5u);
  EXPECT_NEAR(wide->views[2].ground_truth->cameraCentre().x(), 1.2, 1e-12);
}

TEST(Tum, FreiburgCalibration) {
  auto fr1 = tumFreiburgIntrinsics("fr1");
  ASSERT_TRUE(fr1.ok());
  EXPECT_DOUBLE_EQ(fr1->fx, 517.3);
  EXPECT_DOUBLE_EQ(fr1->cy, 255.3);
  EXPECT_DOUBLE_EQ(fr1->distortion[4], 1.1633);
  EXPECT_EQ(fr1->width, 640);
  auto fr3 = tumFreiburgIntrinsics("fr3");
  ASSERT_TRUE(fr3.ok());
  EXPECT_FALSE(fr3->hasDistortion());
  auto unknown = tumFreiburgIntrinsics("fr4");
  ASSERT_FALSE(unknown.ok());
  EXPECT_THAT(unknown.error(), HasSubstr("fr4"));

  // Given intrinsics without a size take it from the images.
  CameraIntrinsics c = *fr3;
  c.width = c.height = 0;
  auto d = readTum(datasetFixture("tum"), TumOptions{c, 0.02});
  ASSERT_TRUE(d.ok()) << d.error();
  ASSERT_TRUE(d->intrinsics);
  EXPECT_EQ(d->intrinsics->width, 16);
  EXPECT_DOUBLE_EQ(d->intrinsics->fx, 535.4);
}

TEST(Trajectory, ReferencePosesAreIndexedFrames) {
  const auto file = sharedData("kitti07/colmap/reference-poses.txt");
  DIMINISH_SKIP_WITHOUT(file);
  auto poses = readTrajectory(file);
  ASSERT_TRUE(poses.ok()) << poses.error();
  ASSERT_EQ(poses->size(), 160u);
  for (size_t i = 0; i < poses->size(); ++i) EXPECT_EQ((*poses)[i].stamp, double(i));
  // "0 2.523965079 -0.172205295 -3.950430261 -0.012360303 0.456198358 -0.007872314 0.889757443"
  EXPECT_NEAR((*poses)[0].camera_to_world.translation.x(), 2.523965079, 1e-12);
  const Eigen::Quaterniond q(0.889757443, -0.012360303, 0.456198358, -0.007872314);
  EXPECT_LT(rotationAngleBetween((*poses)[0].camera_to_world.rotation, q.normalized().toRotationMatrix()), 1e-9);
}

// ---- ViSP XML fixture: vpXmlParserCamera layout with two cameras ------------------------------

TEST(VispXml, CameraSelection) {
  const auto xml = datasetFixture("visp/camera.xml");
  // The images are 16x12: only "Camera" fits; the default is the model without distortion.
  auto d = readVispSequence(datasetFixture("visp/images"), xml);
  ASSERT_TRUE(d.ok()) << d.error();
  ASSERT_EQ(d->views.size(), 3u);
  EXPECT_DOUBLE_EQ(d->intrinsics->fx, 21.5);
  EXPECT_DOUBLE_EQ(d->intrinsics->fy, 21.25);
  EXPECT_DOUBLE_EQ(d->intrinsics->cx, 7.75);
  EXPECT_DOUBLE_EQ(d->intrinsics->cy, 5.5);
  EXPECT_FALSE(d->intrinsics->hasDistortion());
  // With distortion: that model's own px..v0, and kud as OpenCV's k1 (kdu is its inverse).
  auto distorted = readVispSequence(datasetFixture("visp/images"), xml, {"", true});
  ASSERT_TRUE(distorted.ok()) << distorted.error();
  EXPECT_DOUBLE_EQ(distorted->intrinsics->fx, 22);
  EXPECT_DOUBLE_EQ(distorted->intrinsics->cy, 5.25);
  EXPECT_DOUBLE_EQ(distorted->intrinsics->distortion[0], -0.125);
  EXPECT_EQ(distorted->intrinsics->distortionCoefficients(), (std::vector<double>{-0.125, 0, 0, 0, 0}));

  // By name, without an image size: the file's size is used.
  auto other = readVispCameraXml(xml, {"Other", false});
  ASSERT_TRUE(other.ok()) << other.error();
  EXPECT_EQ(other->width, 640);
  EXPECT_DOUBLE_EQ(other->fx, 600);
  // "Other" is calibrated for 640x480, not for these images.
  auto wrong_size = readVispSequence(datasetFixture("visp/images"), xml, {"Other", false});
  ASSERT_FALSE(wrong_size.ok());
  EXPECT_THAT(wrong_size.error(), HasSubstr("16x12"));
  // Two cameras and nothing to choose between them.
  auto ambiguous = readVispCameraXml(xml, {});
  ASSERT_FALSE(ambiguous.ok());
  EXPECT_THAT(ambiguous.error(), HasSubstr("choose one by name"));
  auto no_distortion = readVispCameraXml(xml, {"Other", true});
  ASSERT_FALSE(no_distortion.ok());
  EXPECT_THAT(no_distortion.error(), HasSubstr("perspectiveProjWithDistortion"));
}

// ---- malformed inputs: a clear error each, never a crash --------------------------------------

namespace {

struct BadInput {
  const char* name;
  std::string contents;
  const char* expected;  // a piece of the error message
};

std::string middleburyLine(const std::string& name, const std::string& replace_first_r = "1") {
  return name + " 100 0 8 0 100 6 0 0 1 " + replace_first_r + " 0 0 0 1 0 0 0 1 0.1 0.2 0.3\n";
}

}  // namespace

TEST(Malformed, Middlebury) {
  const std::string image = datasetFixture("colmap_models/images/frame1.png").string();
  const std::vector<BadInput> cases = {
      {"count mismatch", "2\n" + middleburyLine(image), "says 2 images but lists 1"},
      {"count garbage", "two\n" + middleburyLine(image), "expected the number of images"},
      {"short line", "1\n" + image + " 100 0 8 0 100 6 0 0 1\n", "found 10 fields"},
      {"nan", "1\n" + middleburyLine(image, "nan"), "'nan' is not a finite number"},
      {"garbage number", "1\n" + middleburyLine(image, "1.2.3"), "'1.2.3' is not a finite number"},
      {"not a rotation", "1\n" + middleburyLine(image, "2"), "R is not a rotation matrix"},
      {"missing image", "1\n" + middleburyLine("/nonexistent/x.png"), "does not exist"},
      {"skew", "1\n" + image + " 100 3 8 0 100 6 0 0 1 1 0 0 0 1 0 0 0 1 0 0 0\n", "skew"},
      {"empty", "", "is empty"},
  };
  for (const auto& c : cases) {
    diminish::test::TempDir tmp;
    diminish::test::writeText(tmp / "bad_par.txt", c.contents);
    auto d = readMiddlebury(tmp.path());
    ASSERT_FALSE(d.ok()) << c.name;
    EXPECT_THAT(d.error(), HasSubstr(c.expected)) << c.name;
    EXPECT_THAT(d.error(), HasSubstr("bad_par.txt")) << c.name;
  }
}

TEST(Malformed, Nerf) {
  const std::string image = datasetFixture("nerf_ngp/images/0001.jpg").string();
  const std::string identity = "[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]";
  auto frame = [&](const std::string& extra, const std::string& matrix) {
    return R"({"file_path": ")" + image + R"(", )" + extra + R"("transform_matrix": )" + matrix + "}";
  };
  auto file = [&](const std::string& top, const std::string& frames) {
    return "{" + top + R"("frames": [)" + frames + "]}";
  };
  const std::vector<BadInput> cases = {
      {"not json", "{\"frames\": [", "not valid JSON"},
      {"NaN literal", file(R"("fl_x": NaN, )", frame("", identity)), "not valid JSON"},
      {"no frames", R"({"fl_x": 10})", "no non-empty 'frames' array"},
      {"no file_path", file(R"("fl_x": 10, )", R"({"transform_matrix": )" + identity + "}"), "no 'file_path'"},
      {"no matrix", file(R"("fl_x": 10, )", R"({"file_path": ")" + image + R"("})"), "no 'transform_matrix'"},
      {"scaled matrix", file(R"("fl_x": 10, )", frame("", "[[2,0,0,0],[0,2,0,0],[0,0,2,0],[0,0,0,1]]")),
       "not a rigid motion"},
      {"short row", file(R"("fl_x": 10, )", frame("", "[[1,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]")), "row 0"},
      {"string focal", file(R"("fl_x": "ten", )", frame("", identity)), "'fl_x' is not a finite number"},
      {"no focal", file("", frame("", identity)), "no focal length"},
      {"fisheye", file(R"("fl_x": 10, "camera_model": "OPENCV_FISHEYE", )", frame("", identity)), "OPENCV_FISHEYE"},
      {"k4", file(R"("fl_x": 10, "k4": 0.1, )", frame("", identity)), "k4"},
      {"bad angle", file(R"("camera_angle_x": 4, )", frame("", identity)), "camera_angle_x"},
      {"missing image",
       file(R"("fl_x": 10, )", R"({"file_path": "nowhere/r_9", "transform_matrix": )" + identity + "}"),
       "nowhere/r_9 does not exist"},
      {"bad last row", file(R"("fl_x": 10, )", frame("", "[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,1,1]]")), "last row"},
  };
  for (const auto& c : cases) {
    diminish::test::TempDir tmp;
    diminish::test::writeText(tmp / "transforms.json", c.contents);
    auto d = readNerf(tmp.path());
    ASSERT_FALSE(d.ok()) << c.name;
    EXPECT_THAT(d.error(), HasSubstr(c.expected)) << c.name;
  }
}

TEST(Malformed, ColmapText) {
  const std::string good_camera = "1 PINHOLE 16 12 20 20 8 6\n";
  const std::string good_image = "1 1 0 0 0 0 0 1 1 frame1.png\n\n";
  struct Case {
    const char* name;
    std::string cameras, images;
    const char* expected;
  };
  const std::vector<Case> cases = {
      {"unknown model", "1 FANCY 16 12 1 2 3\n", good_image, "unknown camera model 'FANCY'"},
      {"unsupported model", "1 OPENCV_FISHEYE 16 12 20 20 8 6 0 0 0 0\n", good_image,
       "camera model OPENCV_FISHEYE is not supported"},
      {"param count", "1 PINHOLE 16 12 20 20 8\n", good_image, "PINHOLE takes 4 parameters, found 3"},
      {"garbage param", "1 PINHOLE 16 12 20 2x0 8 6\n", good_image, "'2x0' is not a finite number"},
      {"bad size", "1 PINHOLE -16 12 20 20 8 6\n", good_image, "not positive whole pixels"},
      {"duplicate camera", good_camera + good_camera, good_image, "appears twice"},
      {"no cameras", "# nothing\n", good_image, "lists no camera"},
      {"not unit quaternion", good_camera, "1 2 0 0 0 0 0 1 1 frame1.png\n\n", "not a unit quaternion"},
      {"nan pose", good_camera, "1 1 0 0 0 nan 0 1 1 frame1.png\n\n", "'nan' is not a finite number"},
      {"unknown camera", good_camera, "1 1 0 0 0 0 0 1 7 frame1.png\n\n", "camera '7' is not in cameras.txt"},
      {"short image line", good_camera, "1 1 0 0 0 0 0 1 frame1.png\n\n", "found 9 fields"},
      {"duplicate image", good_camera, good_image + "2 1 0 0 0 0 0 1 1 frame1.png\n\n",
       "image frame1.png appears twice"},
      {"points not triples", good_camera, "1 1 0 0 0 0 0 1 1 frame1.png\n1.0 2.0\n", "POINTS2D"},
      {"missing image", good_camera, "1 1 0 0 0 0 0 1 1 frame99.png\n\n", "frame99.png"},
      {"no images", good_camera, "# nothing\n", "lists no image"},
  };
  for (const auto& c : cases) {
    diminish::test::TempDir tmp;
    diminish::test::writeText(tmp / "model/cameras.txt", c.cameras);
    diminish::test::writeText(tmp / "model/images.txt", c.images);
    std::filesystem::copy(datasetFixture("colmap_models/images"), tmp / "images");
    auto d = readColmapText(tmp / "model");
    ASSERT_FALSE(d.ok()) << c.name;
    EXPECT_THAT(d.error(), HasSubstr(c.expected)) << c.name;
  }
  diminish::test::TempDir binary;
  diminish::test::writeText(binary / "cameras.bin", "binary");
  diminish::test::writeText(binary / "images.bin", "binary");
  auto d = readColmapText(binary.path());
  ASSERT_FALSE(d.ok());
  EXPECT_THAT(d.error(), HasSubstr("model_converter"));
}

TEST(Malformed, Tum) {
  const std::string image = "rgb/1305031102.100000.png";
  struct Case {
    const char* name;
    std::string rgb, groundtruth;
    const char* expected;
  };
  const std::string good_rgb = "1305031102.100000 " + image + "\n";
  const std::vector<Case> cases = {
      {"three fields", "1305031102.100000 " + image + " extra\n", "", "expected 'timestamp filename'"},
      {"bad stamp", "13050x1102.1 " + image + "\n", "", "is not a timestamp"},
      {"decreasing", good_rgb + "1305031102.000000 " + image + "\n", "", "do not increase"},
      {"missing image", "1305031102.100000 rgb/none.png\n", "", "rgb/none.png does not exist"},
      {"no images", "# only comments\n", "", "lists no image"},
      {"gt field count", good_rgb, "1305031102.1 1 2 3 0 0 0\n", "found 7 fields"},
      {"gt quaternion", good_rgb, "1305031102.1 1 2 3 0 0 0 0.5\n", "not a unit quaternion"},
      {"gt garbage", good_rgb, "1305031102.1 1 2 3 0 0 zero 1\n", "'zero' is not a finite number"},
      {"gt empty", good_rgb, "# nothing\n", "holds no pose"},
  };
  for (const auto& c : cases) {
    diminish::test::TempDir tmp;
    std::filesystem::copy(datasetFixture("tum/rgb"), tmp / "rgb");
    diminish::test::writeText(tmp / "rgb.txt", c.rgb);
    if (!c.groundtruth.empty()) diminish::test::writeText(tmp / "groundtruth.txt", c.groundtruth);
    auto d = readTum(tmp.path());
    ASSERT_FALSE(d.ok()) << c.name;
    EXPECT_THAT(d.error(), HasSubstr(c.expected)) << c.name;
  }
}

TEST(Malformed, VispXml) {
  const std::string model_open = "<root><camera><name>c</name><model>";
  const std::string model_close = "</model></camera></root>";
  const std::string no_distortion_params = "<px>10</px><py>10</py><u0>8</u0><v0>6</v0>";
  const std::vector<BadInput> cases = {
      {"unclosed", "<root><camera><px>10</px>", "is not closed"},
      {"mismatched", "<root><camera></root></camera>", "</root> closes <camera>"},
      {"no camera", "<root><other/></root>", "holds no <camera>"},
      {"garbage number",
       model_open + "<type>perspectiveProjWithoutDistortion</type><px>1O</px><py>10</py><u0>8</u0><v0>6</v0>" +
           model_close,
       "<px> holds '1O', not a finite number"},
      {"missing param",
       model_open + "<type>perspectiveProjWithoutDistortion</type><px>10</px><py>10</py><u0>8</u0>" + model_close,
       "has no <v0>"},
      {"missing kud",
       model_open + "<type>perspectiveProjWithDistortion</type>" + no_distortion_params + "<kdu>0</kdu>" + model_close,
       "has no <kud>"},
      {"unknown type", model_open + "<type>fisheye</type>" + no_distortion_params + model_close, "'fisheye'"},
      {"negative focal",
       model_open +
           "<type>perspectiveProjWithoutDistortion</type><px>-10</px><py>10</py><u0>8</u0>"
           "<v0>6</v0>" +
           model_close,
       "px and py must be positive"},
      {"bare ampersand", "<root><camera><name>a & b</name></camera></root>", "bare '&'"},
      {"two roots", "<root/><root/>", "content after the root element"},
      {"not xml", "px 10 py 10", "expected the root element"},
  };
  for (const auto& c : cases) {
    diminish::test::TempDir tmp;
    diminish::test::writeText(tmp / "camera.xml", c.contents);
    auto intrinsics = readVispCameraXml(tmp / "camera.xml", {}, {16, 12});
    ASSERT_FALSE(intrinsics.ok()) << c.name;
    EXPECT_THAT(intrinsics.error(), HasSubstr(c.expected)) << c.name;
  }
  // Comments, entities and CDATA are XML too.
  diminish::test::TempDir tmp;
  diminish::test::writeText(tmp / "camera.xml",
                            "<?xml version=\"1.0\"?>\n<!-- c -->\n<root><camera><name>a &amp; b"
                            "</name><model><type><![CDATA[perspectiveProjWithoutDistortion]]></type>"
                            "<px>10</px><!-- x --><py>11</py><u0>8</u0><v0>6</v0></model>"
                            "</camera></root>\n");
  auto ok = readVispCameraXml(tmp / "camera.xml", {"a & b", false}, {16, 12});
  ASSERT_TRUE(ok.ok()) << ok.error();
  EXPECT_DOUBLE_EQ(ok->fy, 11);
}

TEST(Malformed, IntrinsicsText) {
  const std::vector<BadInput> cases = {
      {"too few", "600 600 320\n", "found 3 fields"},
      {"too many", "1 2 3 4 5 6 7 8 9 10 11 12 13\n", "found 13 fields"},
      {"two lines", "600 600 320 240\n600 600 320 240\n", "second line"},
      {"garbage", "600 six 320 240\n", "'six' is not a finite number"},
      {"negative focal", "-600 600 320 240\n", "focal length"},
      {"only comments", "# fx fy cx cy\n", "holds no"},
  };
  for (const auto& c : cases) {
    diminish::test::TempDir tmp;
    diminish::test::writeText(tmp / "intrinsics.txt", c.contents);
    auto intrinsics = readIntrinsicsText(tmp / "intrinsics.txt", {640, 480});
    ASSERT_FALSE(intrinsics.ok()) << c.name;
    EXPECT_THAT(intrinsics.error(), HasSubstr(c.expected)) << c.name;
  }
  diminish::test::TempDir tmp;
  diminish::test::writeText(tmp / "intrinsics.txt",
                            "# fx fy cx cy k1 k2 p1 p2\n600 601 320 240 -0.1 0.01 0.001 0.002\n");
  auto c = readIntrinsicsText(tmp / "intrinsics.txt", {640, 480});
  ASSERT_TRUE(c.ok()) << c.error();
  EXPECT_EQ(c->distortionCoefficients(), (std::vector<double>{-0.1, 0.01, 0.001, 0.002, 0}));
}
