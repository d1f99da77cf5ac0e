// Section 4.2: the scene's up axis, ROI cylinders placed by a click, their projected mask, the
// blurred alpha map, the composite, and the stale-model residual around the ROI. Image regions
// (polygons and ellipses drawn on the picture): back-projected, kept on the scene, rasterized.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>
#include <sstream>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "algo/capture/offline_build.h"
#include "algo/diminish/compositor.h"
#include "algo/diminish/roi.h"
#include "algo/diminish/scene_up.h"
#include "algo/render/synthetic_model.h"
#include "hal/camera/datasets/readers.h"
#include "tests/unit/capture/capture_test_data.h"
#include "tools/synth/synthetic_scene.h"

using namespace diminish;

namespace {

double degreesBetween(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0)) * 180 / M_PI;
}

// x_model = scale * rotation * x_world + translation, applied to vertices and camera poses.
struct Similarity {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  double scale = 1;

  Eigen::Vector3d apply(const Eigen::Vector3d& x) const { return scale * rotation * x + translation; }
  WorldToCamera apply(const WorldToCamera& pose) const {
    // x_cam * scale = R_c R^T x_model - R_c R^T t + scale * t_c
    const Eigen::Matrix3d r = pose.rotation * rotation.transpose();
    return WorldToCamera::fromRt(r, scale * pose.translation - r * translation);
  }
};

// The synthetic table-top scene (tools/synth: floor z = 0, back wall, box, leaning board) as a
// T-3DM: vertices every 5 cm on every quad with 3 mm noise, keyframes on the orbit it is filmed on.
// The floor carries about half of the vertices.
TexturedModel tabletopModel(const Similarity& to_model, bool cameras_below_the_floor = false) {
  const cv::Mat texture(8, 8, CV_8UC3, cv::Scalar::all(128));
  const synth::Scene scene = synth::tabletopScene({texture});
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, 0.003);
  TexturedModel model;
  for (const auto& quad : scene.quads) {
    const int nu = std::max(2, int(std::lround(quad.u_edge.norm() / 0.05)) + 1);
    const int nv = std::max(2, int(std::lround(quad.v_edge.norm() / 0.05)) + 1);
    for (int j = 0; j < nv; ++j)
      for (int i = 0; i < nu; ++i) {
        const Eigen::Vector3d p = quad.origin + quad.u_edge * (double(i) / (nu - 1)) + quad.v_edge * (double(j) / (nv - 1)) +
                                  Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
        model.vertices.push_back(to_model.apply(p).cast<float>());
      }
  }
  const auto path = synth::orbitPath(synth::PathOptions{});
  for (size_t i = 0; i < path.size(); i += 9) {
    Keyframe kf;
    kf.id = int64_t(i);
    kf.pose = path[i];
    if (cameras_below_the_floor) {
      Eigen::Vector3d centre = path[i].cameraCentre();
      centre.z() = -centre.z();
      kf.pose = synth::lookAt(centre, Eigen::Vector3d(0, 0, -0.3));
    }
    kf.pose = to_model.apply(kf.pose);
    model.keyframes.push_back(kf);
  }
  return model;
}

Similarity someSimilarity() {
  Similarity s;
  s.rotation = Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.3, -1.0, 0.4).normalized()).toRotationMatrix();
  s.translation = Eigen::Vector3d(2.0, -1.0, 0.5);
  s.scale = 0.37;
  return s;
}

}  // namespace

TEST(SceneUp, SyntheticTableTopFloorIsTheDominantPlane) {
  const Similarity to_model = someSimilarity();
  const TexturedModel model = tabletopModel(to_model);
  std::string why;
  const auto plane = estimateScenePlane(model, SceneUpOptions{}, &why);
  ASSERT_TRUE(plane) << why;
  const Eigen::Vector3d expected = to_model.rotation * Eigen::Vector3d::UnitZ();
  std::printf("table-top: %zu of %zu vertices on the plane (%.0f%%), tolerance %.4f, up off by %.3f deg, cameras %zu above %zu below\n",
              plane->inliers, model.vertices.size(), 100 * plane->fraction, plane->tolerance,
              degreesBetween(plane->up, expected), plane->cameras_above, plane->cameras_below);
  EXPECT_LT(degreesBetween(plane->up, expected), 0.5);
  // The plane passes through the floor: the transformed origin lies on it.
  EXPECT_NEAR(plane->up.dot(to_model.apply(Eigen::Vector3d::Zero())), plane->offset, 0.002 * to_model.scale);
  EXPECT_GT(plane->fraction, 0.45);
  EXPECT_LT(plane->fraction, 0.65);  // the wall and the box are not on it
  EXPECT_EQ(plane->cameras_below, 0u);
  const auto up = estimateSceneUp(model);
  ASSERT_TRUE(up);
  EXPECT_LT(degreesBetween(*up, expected), 0.5);
}

TEST(SceneUp, PointsTowardsTheCameras) {
  const Similarity to_model = someSimilarity();
  const TexturedModel model = tabletopModel(to_model, /*cameras_below_the_floor=*/true);
  const auto up = estimateSceneUp(model);
  ASSERT_TRUE(up);
  EXPECT_LT(degreesBetween(*up, -(to_model.rotation * Eigen::Vector3d::UnitZ())), 0.5);
}

TEST(SceneUp, RefusesWithAReason) {
  std::string why;
  TexturedModel model = tabletopModel(Similarity{});
  // No camera: no side to call up.
  TexturedModel no_cameras = model;
  no_cameras.keyframes.clear();
  EXPECT_FALSE(estimateSceneUp(no_cameras, &why));
  EXPECT_NE(why.find("no keyframes"), std::string::npos) << why;
  // Too few vertices.
  TexturedModel tiny;
  tiny.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  EXPECT_FALSE(estimateSceneUp(tiny, &why));
  EXPECT_NE(why.find("3 vertices"), std::string::npos) << why;
  // Points spread through a ball: no plane holds 30% of them.
  TexturedModel ball = model;
  std::mt19937 rng(9);
  std::uniform_real_distribution<float> coordinate(-1, 1);
  for (auto& v : ball.vertices) {
    do v = Eigen::Vector3f(coordinate(rng), coordinate(rng), coordinate(rng)) * 0.8f;
    while (v.norm() > 0.8f);
  }
  EXPECT_FALSE(estimateSceneUp(ball, &why));
  EXPECT_NE(why.find("no dominant plane"), std::string::npos) << why;
  std::printf("ball: %s\n", why.c_str());
}

namespace {

struct ColmapModel {
  TexturedModel model;
  std::map<int64_t, Eigen::Vector3d> optical_axes;  // frame -> optical axis in COLMAP's world
};

// COLMAP's reconstruction of the same video (points3D.txt and reference-poses.txt), made with
// none of this project's code: its table plane is an independent reference.
std::optional<ColmapModel> readColmapModel(const std::string& dir) {
  std::ifstream points(dir + "/points3D.txt"), poses(dir + "/reference-poses.txt");
  if (!points || !poses) return std::nullopt;
  ColmapModel colmap;
  std::string line;
  while (std::getline(points, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream s(line);
    long id;
    float x, y, z;
    if (s >> id >> x >> y >> z) colmap.model.vertices.emplace_back(x, y, z);
  }
  while (std::getline(poses, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream s(line);
    double index, tx, ty, tz, qx, qy, qz, qw;
    if (!(s >> index >> tx >> ty >> tz >> qx >> qy >> qz >> qw)) continue;
    CameraToWorld c2w;
    c2w.rotation = Eigen::Quaterniond(qw, qx, qy, qz).normalized().toRotationMatrix();
    c2w.translation = Eigen::Vector3d(tx, ty, tz);
    Keyframe kf;
    kf.id = int64_t(index);
    kf.pose = c2w.inverse();
    colmap.model.keyframes.push_back(kf);
    colmap.optical_axes[int64_t(index)] = c2w.opticalAxis();
  }
  return colmap;
}

}  // namespace

// The ViSP cube video (a camera over a table covered with posters, a cube on it) captured by
// CaptureSession: the table is the dominant plane. The up axis is compared with COLMAP's through
// what does not depend on the frame either is in: the angle between each frame's optical axis and up.
TEST(SceneUp, CapturedVispCubeTableAgreesWithColmap) {
  const test::Sequence seq = test::vispCubeMoving();
  const auto colmap = readColmapModel(test::sharedData("visp-cube-moving/colmap"));
  if (seq.images.size() < 80 || !colmap) GTEST_SKIP() << "visp-cube-moving not in the shared data";
  CaptureSession session(seq.intrinsics, CaptureOptions{});
  test::runLive(session, seq);
  std::string why;
  const auto ours = estimateScenePlane(session.model(), SceneUpOptions{}, &why);
  ASSERT_TRUE(ours) << why;
  const auto theirs = estimateScenePlane(colmap->model, SceneUpOptions{}, &why);
  ASSERT_TRUE(theirs) << why;
  std::vector<double> differences;
  for (const TrackedPose& tracked : session.trajectory()) {
    const auto it = colmap->optical_axes.find(tracked.frame_index);
    if (it == colmap->optical_axes.end()) continue;
    differences.push_back(std::abs(degreesBetween(tracked.pose.opticalAxis(), ours->up) - degreesBetween(it->second, theirs->up)));
  }
  ASSERT_GE(differences.size(), 40u);
  std::sort(differences.begin(), differences.end());
  const double tilt = degreesBetween(session.trajectory().back().pose.opticalAxis(), -ours->up);
  std::printf("visp cube: ours %zu of %zu vertices (%.0f%%), COLMAP %zu of %zu (%.0f%%); camera tilt from straight down %.1f deg; "
              "|tilt difference| median %.2f max %.2f deg over %zu frames\n",
              ours->inliers, session.model().vertices.size(), 100 * ours->fraction, theirs->inliers,
              colmap->model.vertices.size(), 100 * theirs->fraction, tilt, differences[differences.size() / 2],
              differences.back(), differences.size());
  EXPECT_GT(ours->fraction, 0.5);
  EXPECT_LT(differences[differences.size() / 2], 1.5);
  EXPECT_LT(differences.back(), 3.0);
  // The camera looks down at the table, not up from under it.
  EXPECT_LT(tilt, 80.0);
}

// ---- ROI placement and adjustment ----

namespace {

CameraIntrinsics vgaView() { return CameraIntrinsics::pinhole(640, 480, 500, 500, 319.5, 239.5); }

// A floor (z = 0, 2 x 2) as a mesh, and its z-buffer depth seen from `pose`.
cv::Mat floorDepth(const WorldToCamera& pose, const CameraIntrinsics& view) {
  const std::vector<Eigen::Vector3f> vertices = {{-1, -1, 0}, {1, -1, 0}, {1, 1, 0}, {-1, 1, 0}};
  const std::vector<Triangle> triangles = {{0, 1, 2}, {0, 2, 3}};
  cv::Mat depth;
  synthetic::renderMesh(vertices, triangles, [](const Eigen::Vector3f&) { return cv::Vec3f(0.5f, 0.5f, 0.5f); }, pose, view,
                        {1, 1, 1}, &depth);
  return depth;
}

// Where the ray through `pixel` meets the floor z = 0.
Eigen::Vector3d floorUnder(cv::Point2f pixel, const WorldToCamera& pose, const CameraIntrinsics& view) {
  const CameraToWorld c2w = pose.inverse();
  const Eigen::Vector3d direction = c2w.rotation * view.unproject(Eigen::Vector2d(pixel.x, pixel.y));
  const Eigen::Vector3d origin = c2w.cameraCentre();
  return origin - direction * (origin.z() / direction.z());
}

WorldToCamera floorCamera() { return synthetic::lookAt({0.3, -1.6, 1.2}, {0.1, 0.2, 0}, Eigen::Vector3d::UnitZ()); }

}  // namespace

TEST(RoiPlacement, ClickOnTheFloorPlacesTheBaseThere) {
  const CameraIntrinsics view = vgaView();
  const WorldToCamera pose = floorCamera();
  const cv::Mat depth = floorDepth(pose, view);
  const Eigen::Vector3d up(0, 0, 1);
  for (const cv::Point2f pixel : {cv::Point2f(320, 240), cv::Point2f(101.3f, 377.8f), cv::Point2f(480.6f, 330.2f)}) {
    ASSERT_GT(depth.at<float>(cvRound(pixel.y), cvRound(pixel.x)), 0) << "the floor must be under " << pixel;
    const auto roi = placeRoiAtPixel(pixel, depth, view, pose, up, 0.2, 0.5);
    ASSERT_TRUE(roi) << pixel;
    const Eigen::Vector3d expected = floorUnder(pixel, pose, view);
    const double z = pose.apply(expected).z();
    SCOPED_TRACE(::testing::Message() << "pixel " << pixel << " at depth " << z);
    EXPECT_LT((roi->base_centre - expected).norm(), 1e-3 * z);
    EXPECT_EQ(roi->axis, up);
    EXPECT_EQ(roi->radius, 0.2);
    EXPECT_EQ(roi->height, 0.5);
    EXPECT_TRUE(roiValidationError(*roi).empty());
  }
}

TEST(RoiPlacement, SizedInPixelsAtTheBaseDepth) {
  const CameraIntrinsics view = vgaView();
  const WorldToCamera pose = floorCamera();
  const cv::Mat depth = floorDepth(pose, view);
  const auto roi = placeRoiAtPixelSized({320, 300}, 40, 120, depth, view, pose, Eigen::Vector3d(0, 0, 3));
  ASSERT_TRUE(roi);
  const double z = pose.apply(roi->base_centre).z();
  EXPECT_NEAR(roi->radius, 40 * z / view.fx, 1e-9);
  EXPECT_NEAR(roi->height, 120 * z / view.fy, 1e-9);
  EXPECT_NEAR(roi->axis.norm(), 1.0, 1e-12);  // the up axis is normalised
}

TEST(RoiPlacement, NoDepthNoRoi) {
  const CameraIntrinsics view = vgaView();
  const WorldToCamera pose = floorCamera();
  cv::Mat depth = floorDepth(pose, view);
  const Eigen::Vector3d up(0, 0, 1);
  EXPECT_FALSE(placeRoiAtPixel({-3, 100}, depth, view, pose, up, 0.2, 0.5));
  EXPECT_FALSE(placeRoiAtPixel({100, 480.6f}, depth, view, pose, up, 0.2, 0.5));
  EXPECT_FALSE(placeRoiAtPixel({NAN, 100}, depth, view, pose, up, 0.2, 0.5));
  // A hole wider than the neighbourhood: nothing. Holes inside it: the median of what is left.
  depth(cv::Rect(200, 200, 11, 11)).setTo(0);
  EXPECT_FALSE(placeRoiAtPixel({205, 205}, depth, view, pose, up, 0.2, 0.5));
  const auto edge = placeRoiAtPixel({198.4f, 207}, depth, view, pose, up, 0.2, 0.5);  // the hole starts at x = 200
  ASSERT_TRUE(edge);
  EXPECT_LT((edge->base_centre - floorUnder({198.4f, 207}, pose, view)).norm(), 0.01);
  // Bad input is named.
  EXPECT_THROW(placeRoiAtPixel({1, 1}, cv::Mat(480, 640, CV_64F, 1.0), view, pose, up, 0.2, 0.5), std::invalid_argument);
  EXPECT_THROW(placeRoiAtPixel({1, 1}, cv::Mat(240, 320, CV_32F, 1.0f), view, pose, up, 0.2, 0.5), std::invalid_argument);
  EXPECT_THROW(placeRoiAtPixel({1, 1}, depth, view, pose, Eigen::Vector3d::Zero(), 0.2, 0.5), std::invalid_argument);
  EXPECT_THROW(placeRoiAtPixel({1, 1}, depth, view, pose, up, -0.2, 0.5), std::invalid_argument);
}

TEST(RoiAdjust, MovesGrowsTiltsAndClamps) {
  Roi roi;
  roi.base_centre = {1, 2, 3};
  roi.radius = 0.3;
  roi.height = 1.0;
  RoiAdjustment a;
  a.move = {0.1, 0, -0.2};
  a.radius_delta = 0.05;
  a.height_delta = -0.25;
  a.tilt = {M_PI / 2, 0, 0};  // a quarter turn about x takes +z to -y
  const Roi moved = adjustRoi(roi, a);
  EXPECT_TRUE((moved.base_centre - Eigen::Vector3d(1.1, 2, 2.8)).norm() < 1e-12);
  EXPECT_TRUE((moved.axis - Eigen::Vector3d(0, -1, 0)).norm() < 1e-12);
  EXPECT_DOUBLE_EQ(moved.radius, 0.35);
  EXPECT_DOUBLE_EQ(moved.height, 0.75);
  EXPECT_TRUE(roiValidationError(moved).empty());
  RoiAdjustment shrink;
  shrink.radius_delta = -5;
  shrink.height_delta = -5;
  const Roi tiny = adjustRoi(roi, shrink);
  EXPECT_GT(tiny.radius, 0);
  EXPECT_GT(tiny.height, 0);
  EXPECT_TRUE(roiValidationError(tiny).empty());
  EXPECT_EQ(adjustRoi(roi, RoiAdjustment{}), roi);
}

TEST(RoiAdjust, ValidationNamesTheProblem) {
  Roi roi;
  roi.radius = 0.3;
  roi.height = 1.0;
  EXPECT_EQ(roiValidationError(roi), "");
  Roi bad = roi;
  bad.axis = {0, 0, 2};
  EXPECT_NE(roiValidationError(bad).find("unit"), std::string::npos);
  bad = roi;
  bad.base_centre.x() = NAN;
  EXPECT_NE(roiValidationError(bad).find("base centre"), std::string::npos);
  bad = roi;
  bad.radius = 0;
  EXPECT_NE(roiValidationError(bad).find("radius"), std::string::npos);
  bad = roi;
  bad.height = INFINITY;
  EXPECT_NE(roiValidationError(bad).find("height"), std::string::npos);
}

// The model's extent bounds what an ROI may be: a radius of 1e297 or a base far off is refused.
TEST(RoiBounds, RefusesRoisFarBeyondTheModel) {
  TexturedModel model;
  model.vertices = {{0, 0, 1}, {1, 0, 1}, {0, 1, 1}, {1, 1, 1.5f}};
  Keyframe k;
  k.pose.translation = {0, 0, 0};
  model.keyframes.push_back(k);
  const RoiBounds bounds = roiBoundsOf(model);
  EXPECT_NEAR(bounds.extent, std::sqrt(1.0 + 1.0 + 1.5 * 1.5), 1e-6);
  EXPECT_NEAR(bounds.centre.z(), 0.75, 1e-6);
  Roi roi;
  roi.base_centre = {0.5, 0.5, 1};
  roi.radius = 0.1;
  roi.height = 0.2;
  EXPECT_EQ(roiBoundsError(roi, bounds), "");
  Roi bad = roi;
  bad.radius = 1e297;
  EXPECT_NE(roiBoundsError(bad, bounds).find("the radius 1e+297 is far larger than the model"), std::string::npos)
      << roiBoundsError(bad, bounds);
  bad = roi;
  bad.height = 100;
  EXPECT_NE(roiBoundsError(bad, bounds).find("height"), std::string::npos);
  bad = roi;
  bad.base_centre.x() = 1e300;
  EXPECT_NE(roiBoundsError(bad, bounds).find("base centre"), std::string::npos);
  bad = roi;
  bad.radius = INFINITY;
  EXPECT_NE(roiBoundsError(bad, bounds).find("finite"), std::string::npos) << "validation comes first";
  // Just inside the reach is accepted.
  bad = roi;
  bad.radius = 0.99 * RoiBounds::kReach * bounds.extent;
  EXPECT_EQ(roiBoundsError(bad, bounds), "");
  // A model without geometry bounds nothing but validity.
  EXPECT_EQ(roiBoundsError(roi, roiBoundsOf(TexturedModel{})), "");
}

// ---- Rasterization ----

namespace {

Roi standingCylinder() {
  Roi roi;
  roi.base_centre = {0, 0, 0};
  roi.axis = {0, 0, 1};
  roi.radius = 0.3;
  roi.height = 0.8;
  return roi;
}

// Exact silhouette: pixels whose ray from the camera centre meets the solid cylinder at t > 0.
cv::Mat rayCastSilhouette(const Roi& roi, const WorldToCamera& pose, const CameraIntrinsics& view) {
  cv::Mat out(view.height, view.width, CV_8U, cv::Scalar(0));
  const CameraToWorld c2w = pose.inverse();
  const Eigen::Vector3d o = c2w.cameraCentre() - roi.base_centre;
  const Eigen::Vector3d& a = roi.axis;
  const double oa = o.dot(a);
  const Eigen::Vector3d op = o - oa * a;
  for (int y = 0; y < view.height; ++y)
    for (int x = 0; x < view.width; ++x) {
      const Eigen::Vector3d d = c2w.rotation * Eigen::Vector3d((x - view.cx) / view.fx, (y - view.cy) / view.fy, 1);
      const double da = d.dot(a);
      const Eigen::Vector3d dp = d - da * a;
      double lo = 1e-9, hi = 1e30;
      // Between the caps: 0 <= oa + t da <= h.
      if (std::abs(da) < 1e-15) {
        if (oa < 0 || oa > roi.height) continue;
      } else {
        double t0 = -oa / da, t1 = (roi.height - oa) / da;
        if (t0 > t1) std::swap(t0, t1);
        lo = std::max(lo, t0), hi = std::min(hi, t1);
      }
      // Inside the infinite cylinder: |op + t dp|^2 <= r^2.
      const double qa = dp.squaredNorm(), qb = 2 * op.dot(dp), qc = op.squaredNorm() - roi.radius * roi.radius;
      if (qa < 1e-15) {
        if (qc > 0) continue;
      } else {
        const double disc = qb * qb - 4 * qa * qc;
        if (disc < 0) continue;
        const double s = std::sqrt(disc);
        lo = std::max(lo, (-qb - s) / (2 * qa)), hi = std::min(hi, (-qb + s) / (2 * qa));
      }
      if (lo <= hi) out.at<uint8_t>(y, x) = 255;
    }
  return out;
}

struct MaskAgreement {
  int reference = 0, mask = 0;
  int missed = 0;     // silhouette pixels the mask lacks
  int far_off = 0;    // mask pixels more than one pixel from the silhouette
  // The largest distance of a mask pixel to a silhouette pixel: the mask takes every pixel whose
  // square the projection touches (the silhouette here, pixels whose centre it holds), and
  // fillConvexPoly may reach half a pixel further.
  double farthest = 0;
};

MaskAgreement compareMasks(const cv::Mat& mask, const cv::Mat& reference) {
  MaskAgreement m;
  m.reference = cv::countNonZero(reference);
  m.mask = cv::countNonZero(mask);
  cv::Mat missed, grown, far;
  cv::bitwise_and(reference, ~mask, missed);
  m.missed = cv::countNonZero(missed);
  cv::dilate(reference, grown, cv::Mat());
  cv::bitwise_and(mask, ~grown, far);
  m.far_off = cv::countNonZero(far);
  cv::Mat distance;
  cv::distanceTransform(~reference, distance, cv::DIST_L2, cv::DIST_MASK_PRECISE);
  cv::minMaxLoc(distance, nullptr, &m.farthest, nullptr, nullptr, mask);
  std::printf("mask %d px, silhouette %d px: missed %d, %d more than a pixel away, farthest %.2f px\n", m.mask, m.reference, m.missed,
              m.far_off, m.farthest);
  return m;
}

}  // namespace

TEST(RoiRaster, MaskCoversTheDenselySampledSurfaceAndNothingFarOff) {
  const CameraIntrinsics view = vgaView();
  const Roi roi = standingCylinder();
  const WorldToCamera pose = synthetic::lookAt({1.5, -2.0, 1.2}, {0, 0, 0.4}, Eigen::Vector3d::UnitZ());
  cv::Mat mask;
  cv::Rect filled;
  ASSERT_TRUE(rasterizeRoi(roi, pose, view, mask, filled));
  ASSERT_EQ(mask.type(), CV_8U);
  ASSERT_EQ(mask.size(), cv::Size(640, 480));
  // Points on the side and both caps, a few per pixel.
  cv::Mat hits(view.height, view.width, CV_8U, cv::Scalar(0));
  int samples = 0, outside = 0;
  for (int i = 0; i < 2000; ++i) {
    const double theta = 2 * M_PI * i / 2000;
    const Eigen::Vector3d radial(std::cos(theta), std::sin(theta), 0);
    auto sample = [&](const Eigen::Vector3d& world) {
      const Eigen::Vector2d px = view.project(pose.apply(world));
      const int x = int(std::lround(px.x())), y = int(std::lround(px.y()));
      ASSERT_TRUE(x >= 0 && y >= 0 && x < view.width && y < view.height);
      hits.at<uint8_t>(y, x) = 255;
      ++samples;
      if (!mask.at<uint8_t>(y, x)) ++outside;
    };
    for (int k = 0; k <= 400; ++k) sample(roi.base_centre + roi.radius * radial + roi.axis * (roi.height * k / 400));
    for (int k = 0; k <= 150; ++k) {
      sample(roi.base_centre + radial * (roi.radius * k / 150));
      sample(roi.base_centre + radial * (roi.radius * k / 150) + roi.axis * roi.height);
    }
  }
  cv::Mat far, grown;
  cv::dilate(hits, grown, cv::Mat());
  cv::bitwise_and(mask, ~grown, far);
  std::printf("sampled %d surface points: %d outside the mask; mask %d px, %d px beyond 1 px of a sample\n", samples, outside,
              cv::countNonZero(mask), cv::countNonZero(far));
  EXPECT_EQ(outside, 0);  // a pixel a sample falls in is in the mask, even at the silhouette's edge
  EXPECT_EQ(cv::countNonZero(far), 0);
  // The box it reports holds every pixel it drew.
  EXPECT_TRUE((cv::boundingRect(mask) & filled) == cv::boundingRect(mask));
  // And against the exact silhouette.
  const MaskAgreement m = compareMasks(mask, rayCastSilhouette(roi, pose, view));
  EXPECT_EQ(m.missed, 0);
  EXPECT_LE(m.farthest, 2.0);
}

TEST(RoiRaster, PartlyBehindTheCameraIsClippedNotMirrored) {
  const CameraIntrinsics view = vgaView();
  const Roi roi = standingCylinder();
  // Beside the cylinder, 5 cm from its side, looking past it; and above its top looking forward and
  // down: in both a fifth to a sixth of the cylinder is behind the camera.
  for (const WorldToCamera& pose : {synthetic::lookAt({0.35, -0.05, 0.5}, {-0.3, 1, 0.4}, Eigen::Vector3d::UnitZ()),
                                    synthetic::lookAt({0, 0, 1.0}, {1, 0.1, 0.5}, Eigen::Vector3d::UnitZ())}) {
    int behind = 0;
    for (int i = 0; i < 64; ++i)
      for (double h : {0.0, 0.4, 0.8})
        if (pose.apply(Eigen::Vector3d(0.3 * std::cos(i * M_PI / 32), 0.3 * std::sin(i * M_PI / 32), h)).z() < 0) ++behind;
    ASSERT_GT(behind, 20) << "part of the cylinder must be behind the camera for this test";
    cv::Mat mask;
    ASSERT_TRUE(rasterizeRoi(roi, pose, view, mask));
    const cv::Mat reference = rayCastSilhouette(roi, pose, view);
    const MaskAgreement m = compareMasks(mask, reference);
    EXPECT_GT(m.reference, 1000);
    EXPECT_LT(m.reference, 640 * 480);
    EXPECT_EQ(m.missed, 0);
    EXPECT_LE(m.farthest, 2.0);
  }
}

TEST(RoiRaster, CameraInsideFillsTheImageAndOutOfViewDrawsNothing) {
  const CameraIntrinsics view = vgaView();
  const Roi roi = standingCylinder();
  cv::Mat mask;
  ASSERT_TRUE(rasterizeRoi(roi, synthetic::lookAt({0.05, 0, 0.4}, {1, 1, 0.5}, Eigen::Vector3d::UnitZ()), view, mask));
  EXPECT_EQ(cv::countNonZero(mask), 640 * 480);
  // Wholly behind, and in front but beside the field of view.
  cv::Mat none = cv::Mat::zeros(480, 640, CV_8U);
  cv::Rect filled(1, 2, 3, 4);
  EXPECT_FALSE(rasterizeRoi(roi, synthetic::lookAt({0, -3, 0.4}, {0, -4, 0.4}, Eigen::Vector3d::UnitZ()), view, none, filled));
  EXPECT_TRUE(filled.empty());
  EXPECT_FALSE(rasterizeRoi(roi, synthetic::lookAt({0, -3, 0.4}, {3, -2, 0.4}, Eigen::Vector3d::UnitZ()), view, none));
  EXPECT_EQ(cv::countNonZero(none), 0);
  // Partly out of the image: what is in it matches the silhouette.
  const WorldToCamera edge = synthetic::lookAt({1.5, -2.0, 1.2}, {-1.0, -1.0, 0.4}, Eigen::Vector3d::UnitZ());
  cv::Mat cut;
  ASSERT_TRUE(rasterizeRoi(roi, edge, view, cut));
  EXPECT_GT(cv::countNonZero(cut.col(639)), 100);
  const MaskAgreement m = compareMasks(cut, rayCastSilhouette(roi, edge, view));
  EXPECT_GT(m.reference, 500);
  EXPECT_EQ(m.missed, 0);
  EXPECT_LE(m.farthest, 2.0);
  // The mask is ORed into, never cleared.
  cv::Mat mark = cv::Mat::zeros(480, 640, CV_8U);
  mark.at<uint8_t>(0, 0) = 255;
  rasterizeRoi(roi, edge, view, mark);
  EXPECT_EQ(mark.at<uint8_t>(0, 0), 255);
}

TEST(RoiRaster, RejectsBadInput) {
  const Roi roi = standingCylinder();
  const WorldToCamera pose = synthetic::lookAt({1.5, -2.0, 1.2}, {0, 0, 0.4}, Eigen::Vector3d::UnitZ());
  cv::Mat mask;
  CameraIntrinsics distorted = vgaView();
  distorted.distortion[0] = -0.1;
  EXPECT_THROW(rasterizeRoi(roi, pose, distorted, mask), std::invalid_argument);
  Roi bad = roi;
  bad.radius = -1;
  EXPECT_THROW(rasterizeRoi(bad, pose, vgaView(), mask), std::invalid_argument);
  cv::Mat wrong(100, 100, CV_8U);
  EXPECT_THROW(rasterizeRoi(roi, pose, vgaView(), wrong), std::invalid_argument);
}

// ---- Compositor ----

namespace {

// Chebyshev distance of each pixel to the nearest non-zero pixel of `mask`.
cv::Mat chebyshevDistance(const cv::Mat& mask) {
  cv::Mat distance;
  cv::distanceTransform(~mask, distance, cv::DIST_C, 3);
  return distance;
}

cv::Mat pattern(cv::Size size, int seed) {
  cv::Mat image(size, CV_8UC3);
  for (int y = 0; y < size.height; ++y)
    for (int x = 0; x < size.width; ++x)
      image.at<cv::Vec3b>(y, x) = cv::Vec3b(uint8_t((x * 3 + seed * 17) % 256), uint8_t((y * 5 + x + seed * 31) % 256),
                                            uint8_t((x * y / 7 + seed * 13) % 256));
  return image;
}

cv::Mat withAlpha(const cv::Mat& bgr, uint8_t alpha = 255) {
  cv::Mat bgra;
  cv::cvtColor(bgr, bgra, cv::COLOR_BGR2BGRA);
  std::vector<cv::Mat> channels;
  cv::split(bgra, channels);
  channels[3].setTo(alpha);
  cv::merge(channels, bgra);
  return bgra;
}

WorldToCamera compositorPose() { return synthetic::lookAt({1.5, -2.0, 1.2}, {0, 0, 0.4}, Eigen::Vector3d::UnitZ()); }

}  // namespace

namespace {

// A still camera's view of its model: the plane z = 2 ahead of a 320 x 240 pinhole at the identity.
const CameraIntrinsics kRegionView = CameraIntrinsics::pinhole(320, 240, 300, 300, 159.5, 119.5);
cv::Mat planeDepth(float z = 2) { return cv::Mat(kRegionView.height, kRegionView.width, CV_32F, cv::Scalar(z)); }

// The reference: the pixels whose centres are inside `polygon` (cv::fillPoly at 8 bits of sub-pixel).
cv::Mat referenceFill(const std::vector<cv::Point2f>& polygon, cv::Point2f shift = {}) {
  cv::Mat mask = cv::Mat::zeros(kRegionView.height, kRegionView.width, CV_8U);
  std::vector<cv::Point> fixed;
  for (const cv::Point2f& p : polygon) fixed.emplace_back(cvRound((p.x + shift.x) * 256), cvRound((p.y + shift.y) * 256));
  cv::fillPoly(mask, std::vector<std::vector<cv::Point>>{fixed}, cv::Scalar(255), cv::LINE_8, 8);
  return mask;
}

// Every pixel of `inner` is in `outer`, and `outer` is within `grow` pixels of `inner`.
void expectCoversWithin(const cv::Mat& outer, const cv::Mat& inner, int grow) {
  cv::Mat missed, grown, beyond;
  cv::subtract(inner, outer, missed);
  EXPECT_EQ(cv::countNonZero(missed), 0) << "pixels of the region left out";
  cv::dilate(inner, grown, cv::getStructuringElement(cv::MORPH_RECT, {2 * grow + 1, 2 * grow + 1}));
  cv::subtract(outer, grown, beyond);
  EXPECT_EQ(cv::countNonZero(beyond), 0) << "pixels more than " << grow << " px outside the region";
}

}  // namespace

TEST(RegionRoi, AConcavePolygonIsDrawnWhereItWasPlacedNotItsHull) {
  // An L: its notch (top right) must stay empty.
  const std::vector<cv::Point2f> l_shape = {{60, 40}, {140, 40}, {140, 120}, {220, 120}, {220, 200}, {60, 200}};
  const auto roi = placeRegionRoi(l_shape, planeDepth(), kRegionView, WorldToCamera{});
  ASSERT_TRUE(roi);
  ASSERT_TRUE(roi->isRegion());
  ASSERT_EQ(roi->outline.size(), l_shape.size());
  for (const Eigen::Vector3d& p : roi->outline) EXPECT_NEAR(p.z(), 2, 1e-9);  // on the surface
  EXPECT_EQ(roiValidationError(*roi), "");
  cv::Mat mask;
  ASSERT_TRUE(rasterizeRoi(*roi, WorldToCamera{}, kRegionView, mask));
  expectCoversWithin(mask, referenceFill(l_shape), 1);
  EXPECT_EQ(mask.at<uint8_t>(60, 200), 0) << "the notch was filled";
  EXPECT_EQ(mask.at<uint8_t>(160, 100), 255);
}

TEST(RegionRoi, StaysOnTheSceneWhenTheCameraMoves) {
  const std::vector<cv::Point2f> box = {{100, 80}, {180, 80}, {180, 160}, {100, 160}};
  const auto roi = placeRegionRoi(box, planeDepth(), kRegionView, WorldToCamera{});
  ASSERT_TRUE(roi);
  // The camera slides 0.04 along x: the plane at depth 2 moves 300 * 0.04 / 2 = 6 px to the left.
  const WorldToCamera slid = WorldToCamera::fromRt(Eigen::Matrix3d::Identity(), Eigen::Vector3d(-0.04, 0, 0));
  cv::Mat mask;
  ASSERT_TRUE(rasterizeRoi(*roi, slid, kRegionView, mask));
  expectCoversWithin(mask, referenceFill(box, {-6, 0}), 1);
  // Turned away (the plane behind the camera): nothing is drawn, nothing is mirrored.
  const WorldToCamera away = WorldToCamera::fromRt(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitY()).toRotationMatrix(),
                                                   Eigen::Vector3d::Zero());
  cv::Mat none;
  EXPECT_FALSE(rasterizeRoi(*roi, away, kRegionView, none));
  EXPECT_EQ(cv::countNonZero(none), 0);
  // Half out of the picture: the part inside is drawn, up to the border.
  const WorldToCamera aside = WorldToCamera::fromRt(Eigen::Matrix3d::Identity(), Eigen::Vector3d(1.2, 0, 0));  // 180 px right
  cv::Mat half;
  cv::Rect filled;
  ASSERT_TRUE(rasterizeRoi(*roi, aside, kRegionView, half, filled));
  expectCoversWithin(half, referenceFill(box, {180, 0}), 1);
  EXPECT_EQ(half.at<uint8_t>(120, kRegionView.width - 1), 255);
  EXPECT_EQ(filled.br().x, kRegionView.width);
}

TEST(RegionRoi, CornersWithoutDepthTakeTheOthersMedianAndOutsideThePictureTheBorder) {
  cv::Mat depth = planeDepth(2);
  depth(cv::Rect(150, 0, 170, 60)).setTo(0);  // no surface at the top right
  const std::vector<cv::Point2f> corners = {{100, 100}, {200, 30}, {400, 100}, {200, 180}};  // one beyond the right edge
  const auto roi = placeRegionRoi(corners, depth, kRegionView, WorldToCamera{});
  ASSERT_TRUE(roi);
  for (const Eigen::Vector3d& p : roi->outline) EXPECT_NEAR(p.z(), 2, 1e-9);
  const Eigen::Vector2d right = kRegionView.project(roi->outline[2]);
  EXPECT_NEAR(right.x(), kRegionView.width - 1, 1e-3) << "the corner beyond the picture is moved onto its border";
  EXPECT_NEAR(right.y(), 100, 1e-3);
  // No depth anywhere: no region.
  EXPECT_FALSE(placeRegionRoi(corners, cv::Mat::zeros(kRegionView.height, kRegionView.width, CV_32F), kRegionView, WorldToCamera{}));
}

TEST(RegionRoi, BadOutlinesAreRefusedWithAReason) {
  const cv::Mat depth = planeDepth();
  const auto refused = [&](const std::vector<cv::Point2f>& outline, const std::string& words) {
    try {
      placeRegionRoi(outline, depth, kRegionView, WorldToCamera{});
      ADD_FAILURE() << "accepted an outline that should be refused (" << words << ")";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(words), std::string::npos) << e.what();
    }
  };
  refused({{10, 10}, {50, 50}}, "3 to 256 points");
  refused(std::vector<cv::Point2f>(300, {10, 10}), "3 to 256 points");
  refused({{10, 10}, {50, 50}, {90, 90}}, "no area");          // a line
  refused({{-50, -50}, {-10, -50}, {-30, -10}}, "no area");    // wholly outside the picture
  refused({{10, 10}, {50, NAN}, {90, 20}}, "finite");
  EXPECT_THROW(ellipseOutline({100, 100}, {0, 20}, 0), std::invalid_argument);
  EXPECT_THROW(ellipseOutline({100, 100}, {20, 20}, 0, 4), std::invalid_argument);

  Roi region;
  region.outline = {Eigen::Vector3d(1, 1, 2), Eigen::Vector3d(1, 1, 2), Eigen::Vector3d(1, 1, 2)};
  EXPECT_NE(roiValidationError(region).find("all the same"), std::string::npos);
  region.outline[1].x() = INFINITY;
  EXPECT_NE(roiValidationError(region).find("not finite"), std::string::npos);
  cv::Mat mask;
  EXPECT_THROW(rasterizeRoi(region, WorldToCamera{}, kRegionView, mask), std::invalid_argument);
}

TEST(RegionRoi, AnEllipseIsCircumscribedByItsPolygon) {
  const cv::Point2f centre(160, 120);
  const cv::Size2f radii(70, 40);
  const std::vector<cv::Point2f> outline = ellipseOutline(centre, radii, 30);
  ASSERT_EQ(outline.size(), 48u);
  // Every point of the true ellipse lies inside the polygon, and none of the polygon far beyond it.
  const double angle = 30 * M_PI / 180;
  for (int i = 0; i < 720; ++i) {
    const double t = 2 * M_PI * i / 720, x = radii.width * std::cos(t), y = radii.height * std::sin(t);
    const cv::Point2f p(float(centre.x + std::cos(angle) * x - std::sin(angle) * y), float(centre.y + std::sin(angle) * x + std::cos(angle) * y));
    EXPECT_GE(cv::pointPolygonTest(outline, p, true), -1e-3) << "t = " << t;
  }
  for (const cv::Point2f& v : outline) {
    const double x = std::cos(angle) * (v.x - centre.x) + std::sin(angle) * (v.y - centre.y);
    const double y = -std::sin(angle) * (v.x - centre.x) + std::cos(angle) * (v.y - centre.y);
    EXPECT_LT(std::hypot(x / radii.width, y / radii.height), 1.01);
  }
}

TEST(RegionRoi, OnlyMovesAndStaysWithinTheModelsBounds) {
  const auto roi = placeRegionRoi(ellipseOutline({160, 120}, {40, 30}, 0), planeDepth(), kRegionView, WorldToCamera{});
  ASSERT_TRUE(roi);
  RoiAdjustment move;
  move.move = {0.1, -0.2, 0.3};
  EXPECT_EQ(regionAdjustmentError(move), "");
  const Roi moved = adjustRoi(*roi, move);
  for (size_t i = 0; i < roi->outline.size(); ++i) EXPECT_TRUE((moved.outline[i] - roi->outline[i] - move.move).norm() < 1e-12);
  RoiAdjustment grow;
  grow.radius_delta = 0.1;
  EXPECT_NE(regionAdjustmentError(grow), "");
  RoiAdjustment tilt;
  tilt.tilt = {0, 0.1, 0};
  EXPECT_NE(regionAdjustmentError(tilt), "");

  RoiBounds bounds;
  bounds.centre = {0, 0, 2};
  bounds.extent = 1;
  EXPECT_EQ(roiBoundsError(*roi, bounds), "");
  Roi far = *roi;
  far.outline[3].x() = 1e6;
  EXPECT_NE(roiBoundsError(far, bounds).find("outline point"), std::string::npos) << roiBoundsError(far, bounds);
}

TEST(RoiCompositorTest, AlphaIsOneOverTheMaskAndZeroBeyondTheBlur) {
  const CameraIntrinsics view = vgaView();
  for (int radius : {0, 3, 8, 15}) {
    RoiCompositor compositor;
    compositor.setBlurRadius(radius);
    compositor.buildMask({standingCylinder()}, compositorPose(), view);
    ASSERT_FALSE(compositor.empty());
    const cv::Mat& mask = compositor.mask();
    const cv::Mat& alpha = compositor.alpha();
    ASSERT_EQ(alpha.type(), CV_8U);
    const cv::Mat distance = chebyshevDistance(mask);
    int not_one = 0, not_zero = 0, not_positive = 0;
    for (int y = 0; y < mask.rows; ++y)
      for (int x = 0; x < mask.cols; ++x) {
        const float d = distance.at<float>(y, x);
        const uint8_t a = alpha.at<uint8_t>(y, x);
        if (mask.at<uint8_t>(y, x) && a != 255) ++not_one;
        if (d > 2 * radius && a != 0) ++not_zero;
        if (d <= radius && a == 0) ++not_positive;
      }
    SCOPED_TRACE("blur radius " + std::to_string(radius));
    EXPECT_EQ(not_one, 0);
    EXPECT_EQ(not_zero, 0);
    EXPECT_EQ(not_positive, 0);
    // The fade is gradual: some alpha strictly between 0 and 255 when there is a blur.
    if (radius > 0) {
      EXPECT_GT(cv::countNonZero((alpha > 0) & (alpha < 255)), 100);
    }
    // The same mask as rasterizing the ROI alone.
    cv::Mat direct;
    rasterizeRoi(standingCylinder(), compositorPose(), view, direct);
    EXPECT_EQ(cv::countNonZero(direct != mask), 0);
  }
}

TEST(RoiCompositorTest, AlphaStaysOneWhereTheRoiMeetsTheImageEdge) {
  const CameraIntrinsics view = vgaView();
  RoiCompositor compositor;
  compositor.buildMask({standingCylinder()}, synthetic::lookAt({1.5, -2.0, 1.2}, {-1.0, -1.0, 0.4}, Eigen::Vector3d::UnitZ()),
                       view);
  ASSERT_FALSE(compositor.empty());
  const cv::Mat edge_column = compositor.mask().col(639);
  ASSERT_GT(cv::countNonZero(edge_column), 10) << "the ROI must reach the right edge for this test";
  EXPECT_EQ(cv::countNonZero(compositor.mask() & (compositor.alpha() != 255)), 0);
}

TEST(RoiCompositorTest, UnionOfRoisAndEmptyWhenOutOfView) {
  const CameraIntrinsics view = vgaView();
  RoiCompositor compositor;
  Roi second = standingCylinder();
  second.base_centre = {-0.9, 0.6, 0};
  compositor.buildMask({standingCylinder(), second}, compositorPose(), view);
  cv::Mat both, one, other;
  rasterizeRoi(standingCylinder(), compositorPose(), view, one);
  rasterizeRoi(second, compositorPose(), view, other);
  cv::bitwise_or(one, other, both);
  EXPECT_EQ(cv::countNonZero(both != compositor.mask()), 0);
  EXPECT_GT(cv::countNonZero(other & ~one), 1000);
  // Then out of view: empty, alpha all zero (nothing left over from the previous frame).
  compositor.buildMask({standingCylinder(), second}, synthetic::lookAt({0, -3, 0.4}, {0, -4, 0.4}, Eigen::Vector3d::UnitZ()), view);
  EXPECT_TRUE(compositor.empty());
  EXPECT_EQ(cv::countNonZero(compositor.mask()), 0);
  EXPECT_EQ(cv::countNonZero(compositor.alpha()), 0);
  const cv::Mat live = pattern({640, 480}, 1);
  cv::Mat out;
  compositor.composite(live, withAlpha(pattern({640, 480}, 2)), out);
  EXPECT_EQ(cv::norm(out, live, cv::NORM_INF), 0);
  compositor.buildMask({}, compositorPose(), view);
  EXPECT_TRUE(compositor.empty());
}

TEST(RoiCompositorTest, CompositeBlendsWithAlphaAndKeepsLiveWithoutCoverage) {
  const CameraIntrinsics view = vgaView();
  RoiCompositor compositor;
  compositor.buildMask({standingCylinder()}, compositorPose(), view);
  const cv::Mat live = pattern({640, 480}, 1);
  cv::Mat ibr = withAlpha(pattern({640, 480}, 2));
  // The IBR has no coverage over a band through the ROI, half coverage on another.
  const cv::Rect bounds = cv::boundingRect(compositor.mask());
  const cv::Rect no_coverage(bounds.x, bounds.y + bounds.height / 3, bounds.width, 12);
  const cv::Rect half_coverage(bounds.x, bounds.y + 2 * bounds.height / 3, bounds.width, 12);
  cv::Mat ibr_alpha;
  cv::extractChannel(ibr, ibr_alpha, 3);
  ibr_alpha(no_coverage).setTo(0);
  ibr_alpha(half_coverage).setTo(128);
  cv::insertChannel(ibr_alpha, ibr, 3);
  cv::Mat out;
  compositor.composite(live, ibr, out);
  ASSERT_EQ(out.type(), CV_8UC3);
  int wrong = 0, inside_is_ibr = 0, inside = 0;
  for (int y = 0; y < out.rows; ++y)
    for (int x = 0; x < out.cols; ++x) {
      const double a = compositor.alpha().at<uint8_t>(y, x) / 255.0 * ibr.at<cv::Vec4b>(y, x)[3] / 255.0;
      for (int c = 0; c < 3; ++c) {
        const double expected = a * ibr.at<cv::Vec4b>(y, x)[c] + (1 - a) * live.at<cv::Vec3b>(y, x)[c];
        if (std::abs(out.at<cv::Vec3b>(y, x)[c] - expected) > 1.0) ++wrong;
      }
      if (compositor.mask().at<uint8_t>(y, x) && ibr.at<cv::Vec4b>(y, x)[3] == 255) {
        ++inside;
        const cv::Vec4b i = ibr.at<cv::Vec4b>(y, x);
        if (out.at<cv::Vec3b>(y, x) == cv::Vec3b(i[0], i[1], i[2])) ++inside_is_ibr;
      }
    }
  EXPECT_EQ(wrong, 0);
  EXPECT_GT(inside, 5000);
  EXPECT_EQ(inside_is_ibr, inside);  // exactly the IBR where alpha is 1
  EXPECT_EQ(cv::norm(out(no_coverage), live(no_coverage), cv::NORM_INF), 0);
  // Far from the ROI: the live frame untouched.
  EXPECT_EQ(cv::norm(out.colRange(0, 40), live.colRange(0, 40), cv::NORM_INF), 0);
  // In place gives the same, and a second call reuses the output buffer.
  cv::Mat in_place = live.clone();
  compositor.composite(in_place, ibr, in_place);
  EXPECT_EQ(cv::norm(in_place, out, cv::NORM_INF), 0);
  const uint8_t* buffer = out.data;
  compositor.composite(live, ibr, out);
  EXPECT_EQ(out.data, buffer);
  // Wrong images are named.
  EXPECT_THROW(compositor.composite(live, pattern({640, 480}, 2), out), std::invalid_argument);
  EXPECT_THROW(compositor.composite(pattern({320, 240}, 1), withAlpha(pattern({320, 240}, 2)), out), std::invalid_argument);
  RoiCompositor fresh;
  EXPECT_THROW(fresh.composite(live, ibr, out), std::logic_error);
  EXPECT_THROW(fresh.setBlurRadius(-1), std::invalid_argument);
}

TEST(RoiCompositorTest, SurroundResidualSeesAStaleModelAroundTheRoi) {
  const CameraIntrinsics view = vgaView();
  RoiCompositor compositor;
  compositor.setBlurRadius(6);
  compositor.buildMask({standingCylinder()}, compositorPose(), view);
  const cv::Mat scene = pattern({640, 480}, 3);
  const cv::Mat ibr = withAlpha(scene);
  // The live frame is the model's image with an object inside the ROI: the ring does not see it.
  cv::Mat live = scene.clone();
  live.setTo(cv::Scalar(0, 0, 255), compositor.mask());
  const auto same = compositor.surroundResidual(live, ibr, 16, 40);
  EXPECT_GT(same.pixels, 5000u);
  EXPECT_EQ(same.mean_abs, 0);
  EXPECT_EQ(same.outlier_fraction, 0);
  // The ring: alpha 0, within 2 r + 16 of the mask.
  const cv::Mat distance = chebyshevDistance(compositor.mask());
  int misplaced = 0;
  for (int y = 0; y < 480; ++y)
    for (int x = 0; x < 640; ++x)
      if (compositor.ring().at<uint8_t>(y, x)) {
        const float d = distance.at<float>(y, x);
        if (compositor.alpha().at<uint8_t>(y, x) != 0 || d <= 12 || d > 28) ++misplaced;
      }
  EXPECT_EQ(misplaced, 0);
  EXPECT_EQ(size_t(cv::countNonZero(compositor.ring())), same.pixels);
  // The scene around the ROI changed (something moved): large.
  cv::Mat changed = live.clone();
  cv::add(changed, cv::Scalar::all(70), changed, compositor.alpha() == 0);
  const auto stale = compositor.surroundResidual(changed, ibr, 16, 40);
  std::printf("surround residual: same %.2f (%.3f of %zu px), changed %.2f (%.3f)\n", same.mean_abs, same.outlier_fraction,
              same.pixels, stale.mean_abs, stale.outlier_fraction);
  EXPECT_GT(stale.mean_abs, 50);
  EXPECT_GT(stale.outlier_fraction, 0.8);
  // Structure: the same scene under other light (gain and offset) still correlates; other
  // content around the ROI (furniture moved) does not, whatever its brightness.
  EXPECT_LT(same.structure_change, 0.01);
  EXPECT_GT(same.textured, same.pixels / 2);
  cv::Mat relit;
  scene.convertTo(relit, -1, 0.6, 30);
  relit.setTo(cv::Scalar(0, 0, 255), compositor.mask());
  const auto lit = compositor.surroundResidual(relit, ibr, 16, 40);
  EXPECT_LT(lit.structure_change, 0.05) << "a lighting change is not a stale model";
  cv::Mat moved = pattern({640, 480}, 11);
  const auto other = compositor.surroundResidual(moved, ibr, 16, 40);
  EXPECT_GT(other.structure_change, 0.6);
  std::printf("structure change: same %.3f, relit %.3f, other content %.3f\n", same.structure_change, lit.structure_change,
              other.structure_change);
  // Pixels the IBR does not cover are not counted.
  cv::Mat half = ibr.clone();
  half.colRange(0, 320).setTo(cv::Scalar::all(0));
  const auto partial = compositor.surroundResidual(live, half, 16, 40);
  EXPECT_LT(partial.pixels, same.pixels);
  EXPECT_GT(partial.pixels, 0u);
  // Nothing in view: nothing measured.
  compositor.buildMask({}, compositorPose(), view);
  EXPECT_EQ(compositor.surroundResidual(live, ibr).pixels, 0u);
}

// ---- The refusal path on a real model that is not a planar scene ----

// templeRing (Middlebury): a plaster temple on a black cloth; the offline model holds the temple
// alone (the cloth has no features), which no plane dominates.
TEST(SceneUp, TempleRingOfflineModel) {
  const auto dataset = hal::readMiddlebury(test::sharedData("templeRing"));
  if (!dataset) GTEST_SKIP() << "templeRing not in the shared data";
  std::vector<PosedImage> views;
  for (size_t i = 0; i < dataset->views.size(); i += 2) {
    PosedImage view;
    view.image = cv::imread(dataset->views[i].image_path.string(), cv::IMREAD_COLOR);
    view.intrinsics = *dataset->intrinsicsOf(i);
    view.pose = *dataset->views[i].ground_truth;
    view.name = dataset->views[i].name;
    ASSERT_FALSE(view.image.empty());
    views.push_back(std::move(view));
  }
  const OfflineResult built = buildFromPosedImages(views, CaptureOptions{});
  ASSERT_TRUE(built.message.empty()) << built.message;
  std::string why;
  const auto plane = estimateScenePlane(built.model, SceneUpOptions{}, &why);
  if (plane)
    std::printf("templeRing: plane with %zu of %zu vertices (%.0f%%), up (%.3f %.3f %.3f), cameras %zu above %zu below\n",
                plane->inliers, built.model.vertices.size(), 100 * plane->fraction, plane->up.x(), plane->up.y(), plane->up.z(),
                plane->cameras_above, plane->cameras_below);
  else
    std::printf("templeRing: %s\n", why.c_str());
  EXPECT_FALSE(plane);
  EXPECT_NE(why.find("no dominant plane"), std::string::npos) << why;
}
