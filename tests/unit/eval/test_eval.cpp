// `diminish eval`'s scoring primitives: the pasted 3D occluder (geometry against projected
// corners, texture, distortion, and on real data that it stays on a COLMAP point while the camera
// moves), the simulated lighting, the restoration metrics and the inpainting baselines.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Eigenvalues>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "algo/eval/box_placement.h"
#include "algo/eval/dr_metrics.h"
#include "algo/eval/lighting.h"
#include "algo/eval/occluder.h"
#include "hal/camera/datasets/readers.h"

using namespace diminish;
using namespace diminish::eval;

namespace {

// A camera at `eye` looking at `target`, image up along `world_up` (x right, y down, z forward).
WorldToCamera lookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, const Eigen::Vector3d& world_up) {
  const Eigen::Vector3d z = (target - eye).normalized();
  const Eigen::Vector3d x = z.cross(world_up).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d r;
  r.row(0) = x;
  r.row(1) = y;
  r.row(2) = z;
  return WorldToCamera::fromRt(r, -r * eye);
}

BoxOccluder testBox() {
  BoxOccluder box;
  box.width = 1.0;
  box.depth = 0.6;
  box.height = 0.8;
  return box;
}

std::vector<WorldToCamera> viewsOfTestBox() {
  const Eigen::Vector3d target(0, 0, 0.4), up = Eigen::Vector3d::UnitZ();
  return {lookAt({3, -2, 2}, target, up), lookAt({-2.5, -2.5, 1.2}, target, up), lookAt({0.5, -3, 0.4}, target, up),
          lookAt({1.2, -1.2, 1.5}, {0.6, 0.3, 0.2}, up)};  // the last one close, the box cut by the image border
}

// Pixels that disagree with `inside` (signed distance in px to the expected outline, > 0 inside)
// by more than `band` from the outline.
int disagreementsBeyondBand(const cv::Mat& mask, const std::vector<cv::Point2f>& outline, double band) {
  int bad = 0;
  for (int v = 0; v < mask.rows; ++v)
    for (int u = 0; u < mask.cols; ++u) {
      const double d = cv::pointPolygonTest(outline, cv::Point2f(float(u), float(v)), true);
      const bool covered = mask.at<uint8_t>(v, u) != 0;
      if ((d > band && !covered) || (d < -band && covered)) ++bad;
    }
  return bad;
}

// The box's outline seen through a pinhole: the convex hull of its projected corners.
std::vector<cv::Point2f> pinholeHull(const BoxOccluder& box, const WorldToCamera& pose, const CameraIntrinsics& k) {
  std::vector<cv::Point2f> corners, hull;
  for (const auto& c : box.corners()) {
    const Eigen::Vector3d p = pose.apply(c);
    corners.emplace_back(float(k.fx * p.x() / p.z() + k.cx), float(k.fy * p.y() / p.z() + k.cy));
  }
  cv::convexHull(corners, hull);
  return hull;
}

// The same outline through the lens: each point of the pinhole hull mapped by CameraIntrinsics::project.
std::vector<cv::Point2f> distortedOutline(const std::vector<cv::Point2f>& pinhole_hull, const CameraIntrinsics& k) {
  std::vector<cv::Point2f> outline;
  for (size_t i = 0; i < pinhole_hull.size(); ++i) {
    const cv::Point2f a = pinhole_hull[i], b = pinhole_hull[(i + 1) % pinhole_hull.size()];
    for (int s = 0; s < 200; ++s) {
      const cv::Point2f p = a + (b - a) * (s / 200.0f);
      const Eigen::Vector2d uv = k.project({(p.x - k.cx) / k.fx, (p.y - k.cy) / k.fy, 1.0});
      outline.emplace_back(float(uv.x()), float(uv.y()));
    }
  }
  return outline;
}

int countNonZero8(const cv::Mat& m) { return cv::countNonZero(m); }

}  // namespace

// ---- Occluder ------------------------------------------------------------------------------

TEST(Occluder, PinholeMaskIsTheProjectedCornersConvexHull) {
  const CameraIntrinsics k = CameraIntrinsics::pinhole(320, 240, 260, 260, 159.5, 119.5);
  const BoxOccluder box = testBox();
  for (const WorldToCamera& pose : viewsOfTestBox()) {
    cv::Mat frame(240, 320, CV_8UC3, cv::Scalar(10, 20, 30)), mask;
    const cv::Mat before = frame.clone();
    renderOccluder(box, pose, k, frame, mask);
    ASSERT_EQ(mask.type(), CV_8UC1);
    ASSERT_EQ(mask.size(), frame.size());
    EXPECT_GT(countNonZero8(mask), 2000);
    EXPECT_EQ(disagreementsBeyondBand(mask, pinholeHull(box, pose, k), 1.0), 0);
    // Painted exactly where the mask says, nowhere else.
    cv::Mat changed;
    cv::compare(frame, before, changed, cv::CMP_NE);
    cv::cvtColor(changed, changed, cv::COLOR_BGR2GRAY);
    cv::Mat outside_changed = (changed != 0) & (mask == 0);
    EXPECT_EQ(cv::countNonZero(outside_changed), 0);
  }
}

TEST(Occluder, DistortedMaskFollowsTheLensProjection) {
  CameraIntrinsics k = CameraIntrinsics::pinhole(320, 240, 250, 250, 159.5, 119.5);
  k.distortion[0] = -0.3;
  k.distortion[1] = 0.08;
  const BoxOccluder box = testBox();
  // The box off-centre, where the lens bends its edges most.
  const Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  for (const WorldToCamera& pose : {lookAt({3, -2, 2}, {-0.9, -0.5, 0.9}, up), lookAt({-2.5, -2.5, 1.2}, {0.8, -0.9, -0.2}, up)}) {
    cv::Mat frame(240, 320, CV_8UC1, cv::Scalar(0)), mask;
    renderOccluder(box, pose, k, frame, mask);
    EXPECT_GT(countNonZero8(mask), 1500);
    const auto hull = pinholeHull(box, pose, k);
    EXPECT_EQ(disagreementsBeyondBand(mask, distortedOutline(hull, k), 1.0), 0);
    // And the pinhole outline is clearly wrong here, so the check above is about the lens.
    EXPECT_GT(disagreementsBeyondBand(mask, hull, 1.0), 100);
  }
}

TEST(Occluder, HeadOnFaceShowsTheTexture) {
  // f = 400 at depth 4: 1 px = 0.01 world units. The +forward face spans 128 x 96 px exactly, from
  // pixel 96 to 223 and 72 to 167 (pixel edges at integer - 0.5).
  const CameraIntrinsics k = CameraIntrinsics::pinhole(320, 240, 400, 400, 159.5, 119.5);
  BoxOccluder box;
  box.up = {0, -1, 0};       // image up
  box.forward = {0, 0, -1};  // the +forward face looks at the camera; side = up x forward = +x (image right)
  box.width = 1.0;
  box.depth = 1.28;
  box.height = 0.96;
  box.base_centre = {0, 0.48, 4.0 + box.width / 2};
  box.texture = makeOccluderTexture(256, 7);
  box.face_shade.fill(1.0);
  const cv::Rect face(96, 72, 128, 96);

  cv::Mat colour(240, 320, CV_8UC3, cv::Scalar(0, 0, 0)), mask;
  renderOccluder(box, WorldToCamera{}, k, colour, mask);
  cv::Mat expected_mask(240, 320, CV_8UC1, cv::Scalar(0));
  expected_mask(face).setTo(255);
  EXPECT_EQ(cv::countNonZero(mask != expected_mask), 0);

  cv::Mat resized;
  cv::resize(box.texture, resized, face.size(), 0, 0, cv::INTER_LINEAR);
  cv::Mat diff;
  cv::absdiff(colour(face), resized, diff);
  double max_diff = 0;
  cv::minMaxLoc(diff.reshape(1), nullptr, &max_diff);
  EXPECT_LE(max_diff, 2.0);  // cv::resize uses fixed-point weights
  EXPECT_LT(cv::mean(diff)[0], 0.5);

  // A grey frame gets the texture's grey.
  cv::Mat grey(240, 320, CV_8UC1, cv::Scalar(0)), resized_grey;
  renderOccluder(box, WorldToCamera{}, k, grey, mask);
  cv::cvtColor(resized, resized_grey, cv::COLOR_BGR2GRAY);
  cv::absdiff(grey(face), resized_grey, diff);
  cv::minMaxLoc(diff, nullptr, &max_diff);
  EXPECT_LE(max_diff, 3.0);

  // The face's shade factor scales it.
  box.face_shade[size_t(BoxFace::PlusForward)] = 0.5;
  cv::Mat shaded(240, 320, CV_8UC3, cv::Scalar(0, 0, 0));
  renderOccluder(box, WorldToCamera{}, k, shaded, mask);
  EXPECT_NEAR(cv::mean(shaded(face))[1], 0.5 * cv::mean(resized)[1], 1.0);
}

TEST(Occluder, FacesAreShadedApart) {
  const CameraIntrinsics k = CameraIntrinsics::pinhole(320, 240, 260, 260, 159.5, 119.5);
  BoxOccluder box = testBox();
  box.texture = cv::Mat(64, 64, CV_8UC3, cv::Scalar(200, 200, 200));  // plain: only the shading differs
  cv::Mat frame(240, 320, CV_8UC1, cv::Scalar(0)), mask;
  renderOccluder(box, viewsOfTestBox()[0], k, frame, mask);
  std::set<int> levels;
  for (int v = 0; v < frame.rows; ++v)
    for (int u = 0; u < frame.cols; ++u)
      if (mask.at<uint8_t>(v, u)) levels.insert(frame.at<uint8_t>(v, u));
  EXPECT_EQ(levels.size(), 3u);  // three faces in view, three brightnesses
}

TEST(Occluder, BehindTheCameraPaintsNothing) {
  const CameraIntrinsics k = CameraIntrinsics::pinhole(320, 240, 260, 260, 159.5, 119.5);
  BoxOccluder box = testBox();
  box.base_centre = {0, 0, -5};  // the camera (identity pose) looks along +z
  cv::Mat frame(240, 320, CV_8UC3, cv::Scalar(1, 2, 3)), mask;
  const cv::Mat before = frame.clone();
  renderOccluder(box, WorldToCamera{}, k, frame, mask);
  ASSERT_EQ(mask.size(), frame.size());
  EXPECT_EQ(cv::countNonZero(mask), 0);
  EXPECT_EQ(cv::norm(frame, before, cv::NORM_INF), 0);

  // Straddling the camera plane: only its part in front shows, and some does.
  box.base_centre = {0, 0.3, -0.5};
  box.up = {0, -1, 0};
  box.forward = {1, 0, 0};
  box.depth = 3;  // from z = -2 to z = 1 (side = up x forward = +z)
  renderOccluder(box, WorldToCamera{}, k, frame, mask);
  EXPECT_GT(cv::countNonZero(mask), 100);
}

TEST(Occluder, RejectsBadInput) {
  const CameraIntrinsics k = CameraIntrinsics::pinhole(320, 240, 260, 260, 159.5, 119.5);
  cv::Mat frame(240, 320, CV_8UC1, cv::Scalar(0)), mask;
  BoxOccluder box = testBox();
  box.up = {0, 0, 2};
  EXPECT_THROW(renderOccluder(box, WorldToCamera{}, k, frame, mask), std::invalid_argument);
  box = testBox();
  box.forward = Eigen::Vector3d(1, 0, 1).normalized();
  EXPECT_THROW(renderOccluder(box, WorldToCamera{}, k, frame, mask), std::invalid_argument);
  box = testBox();
  box.height = 0;
  EXPECT_THROW(boundingCylinder(box), std::invalid_argument);
  box = testBox();
  cv::Mat float_frame(240, 320, CV_32F);
  EXPECT_THROW(renderOccluder(box, WorldToCamera{}, k, float_frame, mask), std::invalid_argument);
  cv::Mat small(120, 160, CV_8UC1);
  EXPECT_THROW(renderOccluder(box, WorldToCamera{}, k, small, mask), std::invalid_argument);
  EXPECT_THROW(makeOccluderTexture(4), std::invalid_argument);
  std::string message;  // the message names the problem
  try {
    box.up = {0, 0, 2};
    renderOccluder(box, WorldToCamera{}, k, frame, mask);
  } catch (const std::invalid_argument& e) {
    message = e.what();
  }
  EXPECT_NE(message.find("up is not a unit vector"), std::string::npos) << message;
}

TEST(Occluder, BoundingCylinderHoldsTheBox) {
  BoxOccluder box = testBox();
  box.base_centre = {1, 2, 3};
  box.up = Eigen::Vector3d(0, 1, 1).normalized();
  box.forward = Eigen::Vector3d(1, 0, 0);
  for (double margin : {0.0, 0.1}) {
    const Roi roi = boundingCylinder(box, margin);
    EXPECT_EQ(roi.base_centre, box.base_centre);
    EXPECT_EQ(roi.axis, box.up);
    double widest = 0;
    for (const auto& c : box.corners()) {
      const Eigen::Vector3d r = c - roi.base_centre;
      const double along = r.dot(roi.axis);
      const double across = (r - along * roi.axis).norm();
      EXPECT_GE(along, -1e-12);
      EXPECT_LE(along, roi.height + 1e-12);
      EXPECT_LE(across, roi.radius + 1e-12);
      widest = std::max(widest, across);
    }
    // Smallest: the corners touch it (before the margin).
    EXPECT_NEAR(roi.radius, widest * (1 + margin), 1e-12);
    EXPECT_NEAR(roi.height, box.height * (1 + margin), 1e-12);
  }
}

TEST(Occluder, TextureIsDeterministicColourfulAndContrasted) {
  const cv::Mat a = makeOccluderTexture(256, 3), b = makeOccluderTexture(256, 3), c = makeOccluderTexture(256, 4);
  ASSERT_EQ(a.type(), CV_8UC3);
  ASSERT_EQ(a.size(), cv::Size(256, 256));
  EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0);
  EXPECT_GT(cv::norm(a, c, cv::NORM_L1), 0);
  cv::Mat grey, hsv;
  cv::cvtColor(a, grey, cv::COLOR_BGR2GRAY);
  cv::Scalar mean, stddev;
  cv::meanStdDev(grey, mean, stddev);
  EXPECT_GT(stddev[0], 40);  // high contrast, in grey too
  cv::cvtColor(a, hsv, cv::COLOR_BGR2HSV);
  std::vector<cv::Mat> channels;
  cv::split(hsv, channels);
  EXPECT_GT(cv::mean(channels[1])[0], 150);  // saturated colours
  double min_hue = 0, max_hue = 0;
  cv::minMaxLoc(channels[0], &min_hue, &max_hue);
  EXPECT_GT(max_hue - min_hue, 90);  // many hues
}

// ---- Occluder on real data: the ViSP cube with COLMAP's reference poses --------------------

namespace {

struct ColmapPoint {
  Eigen::Vector3d position;
  std::set<int64_t> images;  // COLMAP image ids that observe it
};

std::map<int64_t, ColmapPoint> readPoints3D(const std::string& file) {
  std::map<int64_t, ColmapPoint> points;
  std::ifstream in(file);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream s(line);
    int64_t id = 0;
    ColmapPoint p;
    double r, g, b, error;
    s >> id >> p.position.x() >> p.position.y() >> p.position.z() >> r >> g >> b >> error;
    int64_t image = 0, index = 0;
    while (s >> image >> index) p.images.insert(image);
    points[id] = p;
  }
  return points;
}

// COLMAP's observations of one point: frame index (from the image name) -> pixel (COLMAP's pixel
// convention, the top-left pixel's centre at (0.5, 0.5)).
std::map<int, Eigen::Vector2d> observationsOf(const std::string& images_txt, int64_t point_id) {
  std::map<int, Eigen::Vector2d> seen;
  std::ifstream in(images_txt);
  std::string header, points;
  while (std::getline(in, header)) {
    if (header.empty() || header[0] == '#') continue;
    if (!std::getline(in, points)) break;
    std::istringstream h(header);
    std::string token, name;
    for (int i = 0; i < 10; ++i) h >> (i == 9 ? name : token);
    const int frame = std::stoi(name.substr(name.find('.') + 1, 4));  // image.NNNN.png
    std::istringstream p(points);
    double x, y;
    int64_t id;
    while (p >> x >> y >> id)
      if (id == point_id) seen[frame] = {x, y};
  }
  return seen;
}

}  // namespace

TEST(Occluder, StaysOnAColmapPointOnTheVispCube) {
  const std::string data = std::string(DIMINISH_SHARED_DIR) + "/data/visp-cube-moving/";
  const std::string images = std::string(DIMINISH_VISP_IMAGES_DIR) + "/cube/";
  if (!std::filesystem::exists(data + "colmap/points3D.txt") || !std::filesystem::exists(images + "image.0000.pgm"))
    GTEST_SKIP() << "the ViSP cube or its COLMAP model is not here";
  const auto intrinsics = hal::readIntrinsicsText(data + "intrinsics.txt", {384, 288});
  ASSERT_TRUE(intrinsics.ok()) << intrinsics.error();
  ASSERT_TRUE(intrinsics->hasDistortion());
  const auto trajectory = hal::readTrajectory(data + "colmap/reference-poses.txt");
  ASSERT_TRUE(trajectory.ok()) << trajectory.error();
  ASSERT_EQ(trajectory->size(), 80u);
  std::vector<WorldToCamera> poses;
  for (size_t i = 0; i < trajectory->size(); ++i) {
    ASSERT_EQ((*trajectory)[i].stamp, double(i));
    poses.push_back((*trajectory)[i].camera_to_world.inverse());
  }
  const auto points = readPoints3D(data + "colmap/points3D.txt");
  ASSERT_GT(points.size(), 1000u);

  // The table: the plane through the points (its normal, turned towards the cameras, is up).
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& [id, p] : points) mean += p.position;
  mean /= double(points.size());
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (const auto& [id, p] : points) scatter += (p.position - mean) * (p.position - mean).transpose();
  Eigen::Vector3d up = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(scatter).eigenvectors().col(0);
  if (up.dot(poses[0].cameraCentre() - mean) < 0) up = -up;

  // A point seen in every frame that stays well inside each of them, the farthest from the image
  // centre (on average) of those: there the lens moves it by 1-2 px, so the box must be drawn
  // through the distortion to pass.
  int64_t chosen = -1;
  double best_offset = -1;
  for (const auto& [id, p] : points) {
    if (p.images.size() < poses.size()) continue;
    bool inside = true;
    double offset = 0;
    for (const auto& pose : poses) {
      const Eigen::Vector3d c = pose.apply(p.position);
      const Eigen::Vector2d uv = intrinsics->project(c);
      inside &= c.z() > 0 && uv.x() > 35 && uv.x() < 384 - 35 && uv.y() > 35 && uv.y() < 288 - 35;
      offset += (uv - Eigen::Vector2d(192, 144)).norm();
    }
    if (inside && offset > best_offset) {
      chosen = id;
      best_offset = offset;
    }
  }
  ASSERT_GE(chosen, 0);
  const Eigen::Vector3d anchor = points.at(chosen).position;

  // COLMAP saw the point where the reference pose and the intrinsics file put it (COLMAP's pixel
  // convention on both sides: intrinsics.txt carries COLMAP's principal point as it is).
  const auto seen = observationsOf(data + "colmap/images.txt", chosen);
  ASSERT_EQ(seen.size(), poses.size());
  for (const auto& [frame, pixel] : seen)
    EXPECT_LT((intrinsics->project(poses[size_t(frame)].apply(anchor)) - pixel).norm(), 1.5) << "frame " << frame;

  // A box centred on the point, about 24 px across in frame 0 (small, so that perspective moves
  // its mask's centroid off the centre's projection by well under a pixel).
  const double size = 0.04 * (anchor - poses[0].cameraCentre()).norm();
  BoxOccluder box;
  box.up = up;
  box.forward = (poses[0].rotation.row(0).transpose() - up * up.dot(poses[0].rotation.row(0).transpose())).normalized();
  box.width = box.depth = box.height = size;
  box.base_centre = anchor - up * (size / 2);

  double largest_motion = 0, worst_centroid = 0, worst_observation = 0;
  for (const auto& [frame, pixel] : seen)
    worst_observation =
        std::max(worst_observation, (intrinsics->project(poses[size_t(frame)].apply(anchor)) - pixel).norm());
  Eigen::Vector2d first = Eigen::Vector2d::Zero();
  cv::Mat mask;
  for (int frame = 0; frame < 80; ++frame) {
    char name[32];
    std::snprintf(name, sizeof name, "image.%04d.pgm", frame);
    cv::Mat image = cv::imread(images + name, cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(image.empty()) << name;
    renderOccluder(box, poses[size_t(frame)], *intrinsics, image, mask);
    const cv::Moments m = cv::moments(mask, true);
    ASSERT_GT(m.m00, 300) << "frame " << frame;
    const Eigen::Vector2d centroid(m.m10 / m.m00, m.m01 / m.m00);
    const Eigen::Vector2d projected = intrinsics->project(poses[size_t(frame)].apply(anchor));
    EXPECT_LT((centroid - projected).norm(), 1.0) << "frame " << frame;
    worst_centroid = std::max(worst_centroid, (centroid - projected).norm());
    if (frame == 0) first = projected;
    largest_motion = std::max(largest_motion, (projected - first).norm());
  }
  // The point travels across the image, so a box fixed in the image would have failed above.
  EXPECT_GT(largest_motion, 40.0);
  std::printf("ViSP cube: COLMAP point %lld seen in %zu frames, worst reprojection against COLMAP %.2f px; box ~%.0f px wide "
              "in frame 79, its mask centroid within %.2f px of the point in frames 0-79 while the point moved up to "
              "%.0f px\n",
              (long long)chosen, seen.size(), worst_observation, std::sqrt(cv::countNonZero(mask)), worst_centroid,
              largest_motion);
}

// ---- Lighting ------------------------------------------------------------------------------

TEST(Lighting, GainRampIsExactAtItsEndsAndMiddle) {
  cv::Mat frame(60, 80, CV_8UC3);
  cv::randu(frame, 0, 256);
  LightingChange change;
  change.gain_start = {0.5, 1.0, 1.5};
  change.gain_end = {1.5, 0.75, 0.25};
  const std::pair<double, Eigen::Vector3d> expected_gains[] = {
      {0.0, {0.5, 1.0, 1.5}}, {0.5, {1.0, 0.875, 0.875}}, {1.0, {1.5, 0.75, 0.25}}};
  for (const auto& [t, gain] : expected_gains) {
    cv::Mat out = frame.clone();
    applyLighting(out, t, change, cv::Mat(), WorldToCamera{}, CameraIntrinsics{});
    int wrong = 0;
    for (int v = 0; v < frame.rows; ++v)
      for (int u = 0; u < frame.cols; ++u)
        for (int c = 0; c < 3; ++c)
          wrong += out.at<cv::Vec3b>(v, u)[c] != cv::saturate_cast<uint8_t>(frame.at<cv::Vec3b>(v, u)[c] * gain[c]);
    EXPECT_EQ(wrong, 0) << "t = " << t;
  }
  // It saturates rather than wraps.
  cv::Mat bright(4, 4, CV_8UC3, cv::Scalar(250, 250, 250));
  applyLighting(bright, 0.0, change, cv::Mat(), WorldToCamera{}, CameraIntrinsics{});
  EXPECT_EQ(bright.at<cv::Vec3b>(0, 0), cv::Vec3b(125, 250, 255));

  // Grey frames get the gain's luminance.
  LightingChange grey_change;
  grey_change.gain_end = {0.6, 0.6, 0.6};
  cv::Mat grey(30, 40, CV_8UC1), out;
  cv::randu(grey, 0, 256);
  out = grey.clone();
  applyLighting(out, 1.0, grey_change, cv::Mat(), WorldToCamera{}, CameraIntrinsics{});
  cv::Mat expected;
  grey.convertTo(expected, CV_8U, 0.6);
  EXPECT_LE(cv::norm(out, expected, cv::NORM_INF), 1);
}

namespace {

// A ridge facing the camera (identity pose, looking along +z): the left half of the image sees
// the plane z = 4 - x (facing left), the right half z = 4 + x (facing right); `hole` has no depth.
cv::Mat ridgeDepth(const CameraIntrinsics& k, const cv::Rect& hole) {
  cv::Mat depth(k.height, k.width, CV_32F);
  for (int v = 0; v < k.height; ++v)
    for (int u = 0; u < k.width; ++u) depth.at<float>(v, u) = float(4.0 / (1.0 - std::abs((u - k.cx) / k.fx)));
  depth(hole).setTo(0);
  return depth;
}

}  // namespace

TEST(Lighting, MovingLightFavoursSurfacesFacingIt) {
  const CameraIntrinsics k = CameraIntrinsics::pinhole(160, 120, 100, 100, 79.5, 59.5);
  const cv::Rect hole(70, 5, 20, 10);
  const cv::Mat depth = ridgeDepth(k, hole);
  LightingChange change;
  change.light_start = {-6, 0, 2};
  change.light_end = {6, 0, 2};
  change.strength = 1.0;
  change.ambient = 0.9;
  change.falloff = 5;
  const cv::Mat frame(120, 160, CV_8UC3, cv::Scalar(100, 100, 100));
  const cv::Rect left(5, 20, 60, 80), right(95, 20, 60, 80);

  auto lit = [&](double t, const WorldToCamera& pose, const LightingChange& c) {
    cv::Mat out = frame.clone();
    applyLighting(out, t, c, depth, pose, k);
    return out;
  };
  const cv::Mat start = lit(0.0, WorldToCamera{}, change), middle = lit(0.5, WorldToCamera{}, change),
                end = lit(1.0, WorldToCamera{}, change);
  EXPECT_GT(cv::mean(start(left))[0], cv::mean(start(right))[0] + 10);  // the light on the left
  EXPECT_GT(cv::mean(end(right))[0], cv::mean(end(left))[0] + 10);      // ... then on the right
  EXPECT_NEAR(cv::mean(middle(left))[0], cv::mean(middle(right))[0], 1.0);  // in between: symmetric
  EXPECT_GT(cv::mean(start(left))[0], 100);  // a light adds

  // Not one gain: on a single plane the light's effect changes with distance and angle.
  double lo = 0, hi = 0;
  cv::Mat left_green;
  cv::extractChannel(start(left), left_green, 1);
  cv::minMaxLoc(left_green, &lo, &hi);
  EXPECT_GT(hi - lo, 5);
  // Unknown depth gets the ambient term alone.
  EXPECT_EQ(start.at<cv::Vec3b>(hole.y + 5, hole.x + 10), cv::Vec3b(90, 90, 90));

  // The same scene in another world frame: the light is placed in world coordinates, the depth is
  // the camera's, so moving both by one rigid motion changes nothing.
  const Eigen::Matrix3d r = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const WorldToCamera moved = WorldToCamera::fromRt(r, Eigen::Vector3d(0.5, -1, 2));
  LightingChange in_world = change;
  in_world.light_start = moved.inverse().apply(change.light_start);
  in_world.light_end = moved.inverse().apply(change.light_end);
  EXPECT_LE(cv::norm(lit(0.0, moved, in_world), start, cv::NORM_INF), 1);
}

TEST(Lighting, RejectsBadInput) {
  const CameraIntrinsics k = CameraIntrinsics::pinhole(160, 120, 100, 100, 79.5, 59.5);
  cv::Mat frame(120, 160, CV_8UC1, cv::Scalar(100));
  LightingChange change;
  EXPECT_THROW(applyLighting(frame, 1.5, change, cv::Mat(), WorldToCamera{}, k), std::invalid_argument);
  change.strength = 1;
  EXPECT_THROW(applyLighting(frame, 0.5, change, cv::Mat(), WorldToCamera{}, k), std::invalid_argument);
  EXPECT_THROW(applyLighting(frame, 0.5, change, cv::Mat(60, 80, CV_32F, cv::Scalar(1)), WorldToCamera{}, k),
               std::invalid_argument);
  change.falloff = 0;
  EXPECT_THROW(applyLighting(frame, 0.5, change, ridgeDepth(k, {}), WorldToCamera{}, k), std::invalid_argument);
}

// ---- Metrics -------------------------------------------------------------------------------

namespace {

cv::Mat discMask(cv::Size size, cv::Point centre, int radius) {
  cv::Mat mask(size, CV_8UC1, cv::Scalar(0));
  cv::circle(mask, centre, radius, cv::Scalar(255), cv::FILLED);
  return mask;
}

cv::Mat randomImage(cv::Size size, int type, int lo, int hi, uint64_t seed) {
  cv::Mat m(size, type);
  cv::RNG rng(seed);
  rng.fill(m, cv::RNG::UNIFORM, lo, hi);
  return m;
}

}  // namespace

TEST(Metrics, IdenticalImagesScoreTheCapAndOne) {
  const cv::Mat truth = randomImage({120, 90}, CV_8UC3, 0, 256, 1);
  const cv::Mat mask = discMask(truth.size(), {60, 45}, 20);
  RestorationScorer scorer;
  scorer.add(truth, truth, mask);
  const RestorationScore s = scorer.result();
  EXPECT_EQ(s.psnr_mask, kPsnrCapDb);
  EXPECT_EQ(s.psnr_box, kPsnrCapDb);
  EXPECT_NEAR(s.ssim_mask, 1.0, 1e-6);
  EXPECT_NEAR(s.ssim_box, 1.0, 1e-6);
  EXPECT_EQ(s.mask_pixels, size_t(cv::countNonZero(mask)));
  EXPECT_EQ(s.frames, 1u);
  EXPECT_TRUE(std::isfinite(s.psnr_mask));
}

TEST(Metrics, KnownErrorGivesKnownPsnr) {
  const cv::Mat truth = randomImage({120, 90}, CV_8UC3, 20, 200, 2);
  const cv::Mat mask = discMask(truth.size(), {60, 45}, 20);
  cv::Mat output = truth.clone();
  cv::add(output, cv::Scalar(4, 4, 4), output, mask);  // error 4 in every channel of every mask pixel
  RestorationScorer colour;
  colour.add(output, truth, mask);
  const double mask_px = cv::countNonZero(mask), box_px = cv::boundingRect(mask).area();
  EXPECT_NEAR(colour.result().psnr_mask, 10 * std::log10(255.0 * 255.0 / 16.0), 1e-9);
  EXPECT_NEAR(colour.result().psnr_box, 10 * std::log10(255.0 * 255.0 / (16.0 * mask_px / box_px)), 1e-9);

  // Either grey: compared as grey (a uniform +4 stays +4 in grey, up to rounding in the conversion).
  cv::Mat truth_grey, output_grey;
  cv::cvtColor(truth, truth_grey, cv::COLOR_BGR2GRAY);
  output_grey = truth_grey.clone();
  cv::add(output_grey, cv::Scalar(3), output_grey, mask);
  RestorationScorer mixed;
  mixed.add(output_grey, truth, mask);
  EXPECT_NEAR(mixed.result().psnr_mask, 10 * std::log10(255.0 * 255.0 / 9.0), 1e-9);
}

TEST(Metrics, SsimMatchesClosedFormsAndFallsWithNoise) {
  const cv::Size size(100, 80);
  const cv::Mat mask = discMask(size, {50, 40}, 15);
  // Flat images: SSIM = (2ab + C1) / (a^2 + b^2 + C1).
  {
    RestorationScorer scorer;
    scorer.add(cv::Mat(size, CV_8UC1, cv::Scalar(100)), cv::Mat(size, CV_8UC1, cv::Scalar(110)), mask);
    const double c1 = 2.55 * 2.55;
    EXPECT_NEAR(scorer.result().ssim_mask, (2 * 100.0 * 110 + c1) / (100.0 * 100 + 110.0 * 110 + c1), 1e-6);
  }
  // A one-pixel chequerboard (+-20 about 128) against flat 128: same means, variance 400, no
  // covariance, SSIM = C2 / (400 + C2).
  {
    cv::Mat checker(size, CV_8UC1);
    for (int v = 0; v < size.height; ++v)
      for (int u = 0; u < size.width; ++u) checker.at<uint8_t>(v, u) = (u + v) % 2 ? 148 : 108;
    RestorationScorer scorer;
    scorer.add(checker, cv::Mat(size, CV_8UC1, cv::Scalar(128)), mask);
    const double c2 = 7.65 * 7.65;
    EXPECT_NEAR(scorer.result().ssim_mask, c2 / (400 + c2), 2e-3);
  }
  // Noise lowers it, more noise more.
  cv::Mat truth;
  cv::resize(makeOccluderTexture(64, 5), truth, size);
  double previous = 1.0;
  for (double sigma : {5.0, 15.0, 40.0}) {
    cv::Mat noise(size, CV_16SC3), noisy;
    cv::RNG(9).fill(noise, cv::RNG::NORMAL, 0, sigma);
    truth.convertTo(noisy, CV_16SC3);
    noisy += noise;
    noisy.convertTo(noisy, CV_8UC3);
    RestorationScorer scorer;
    scorer.add(noisy, truth, mask);
    const double ssim = scorer.result().ssim_mask;
    EXPECT_LT(ssim, previous) << "sigma " << sigma;
    EXPECT_GT(ssim, 0.0);
    previous = ssim;
  }
  EXPECT_LT(previous, 0.7);
}

TEST(Metrics, PoolsOverFrames) {
  const cv::Size size(80, 60);
  const cv::Mat truth = randomImage(size, CV_8UC1, 30, 200, 3);
  const cv::Mat mask_a = discMask(size, {20, 20}, 6), mask_b = discMask(size, {50, 35}, 12);
  cv::Mat out_a = truth.clone(), out_b = truth.clone();
  cv::add(out_a, cv::Scalar(2), out_a, mask_a);
  cv::add(out_b, cv::Scalar(6), out_b, mask_b);
  RestorationScorer a, b, both;
  a.add(out_a, truth, mask_a);
  b.add(out_b, truth, mask_b);
  both.add(out_a, truth, mask_a);
  both.add(truth, truth, cv::Mat(size, CV_8UC1, cv::Scalar(0)));  // an empty mask adds a frame, no pixels
  both.add(out_b, truth, mask_b);
  const double na = cv::countNonZero(mask_a), nb = cv::countNonZero(mask_b);
  const RestorationScore s = both.result();
  EXPECT_EQ(s.frames, 3u);
  EXPECT_EQ(s.mask_pixels, size_t(na + nb));
  // PSNR of the pooled MSE, not the mean of the frames' PSNRs.
  EXPECT_NEAR(s.psnr_mask, 10 * std::log10(255.0 * 255.0 / ((4 * na + 36 * nb) / (na + nb))), 1e-9);
  EXPECT_GT(std::abs(s.psnr_mask - (a.result().psnr_mask + b.result().psnr_mask) / 2), 1.0);
  // SSIM averaged over all mask pixels.
  EXPECT_NEAR(s.ssim_mask, (na * a.result().ssim_mask + nb * b.result().ssim_mask) / (na + nb), 1e-9);

  const RestorationScore nothing = RestorationScorer{}.result();
  EXPECT_EQ(nothing.mask_pixels, 0u);
  EXPECT_EQ(nothing.psnr_mask, 0);
  EXPECT_EQ(nothing.frames, 0u);
}

TEST(Metrics, RejectsMismatchedInput) {
  RestorationScorer scorer;
  const cv::Mat a(60, 80, CV_8UC1, cv::Scalar(0)), b(60, 81, CV_8UC1, cv::Scalar(0));
  EXPECT_THROW(scorer.add(a, b, a), std::invalid_argument);
  EXPECT_THROW(scorer.add(a, a, cv::Mat(60, 80, CV_32F)), std::invalid_argument);
  EXPECT_THROW(scorer.add(cv::Mat(60, 80, CV_16U), a, a), std::invalid_argument);
  EXPECT_EQ(scorer.result().frames, 0u);
}

// ---- Inpainting baselines ------------------------------------------------------------------

TEST(Inpaint, BaselinesChangeOnlyMaskPixelsAndFillThem) {
  // A smooth gradient with a black hole punched in: both methods should fill it back closely.
  cv::Mat truth(90, 120, CV_8UC3);
  for (int v = 0; v < truth.rows; ++v)
    for (int u = 0; u < truth.cols; ++u) truth.at<cv::Vec3b>(v, u) = cv::Vec3b(uint8_t(u * 2), uint8_t(v * 2), 128);
  const cv::Mat mask = discMask(truth.size(), {60, 45}, 10);
  cv::Mat holed = truth.clone();
  holed.setTo(cv::Scalar(0, 0, 0), mask);
  for (InpaintMethod method : {InpaintMethod::Telea, InpaintMethod::NavierStokes}) {
    for (bool grey : {false, true}) {
      cv::Mat frame = holed.clone(), truth_in = truth;
      if (grey) {
        cv::cvtColor(holed, frame, cv::COLOR_BGR2GRAY);
        cv::cvtColor(truth, truth_in, cv::COLOR_BGR2GRAY);
      }
      cv::Mat out;
      inpaintBaseline(frame, mask, method, out);
      ASSERT_EQ(out.type(), frame.type());
      cv::Mat outside_diff;
      cv::absdiff(out, frame, outside_diff);
      outside_diff.setTo(cv::Scalar::all(0), mask);
      EXPECT_EQ(cv::norm(outside_diff, cv::NORM_INF), 0);
      RestorationScorer scorer;
      scorer.add(out, truth_in, mask);
      EXPECT_GT(scorer.result().psnr_mask, 28.0);
      // In place gives the same.
      cv::Mat in_place = frame.clone();
      inpaintBaseline(in_place, mask, method, in_place);
      EXPECT_EQ(cv::norm(in_place, out, cv::NORM_INF), 0);
    }
  }
  cv::Mat out;
  EXPECT_THROW(inpaintBaseline(holed, cv::Mat(10, 10, CV_8UC1), InpaintMethod::Telea, out), std::invalid_argument);
  EXPECT_THROW(inpaintBaseline(holed, mask, InpaintMethod::Telea, out, 0), std::invalid_argument);
}

// ---- Where the box stands (eval/box_placement.h) ----

namespace {

// Where the ray through `pixel` of the pinhole `view` at `pose` meets the floor z = 0.
Eigen::Vector3d floorUnder(const WorldToCamera& pose, const CameraIntrinsics& view, const Eigen::Vector2d& pixel) {
  const Eigen::Vector3d ray = pose.rotation.transpose() * Eigen::Vector3d((pixel.x() - view.cx) / view.fx,
                                                                           (pixel.y() - view.cy) / view.fy, 1.0);
  const Eigen::Vector3d c = pose.cameraCentre();
  return c - c.z() / ray.z() * ray;
}

// The camera z of the floor z = 0 at every pixel of `view` (0 where the ray misses it).
cv::Mat floorDepth(const WorldToCamera& pose, const CameraIntrinsics& view) {
  cv::Mat depth(view.height, view.width, CV_32F, cv::Scalar(0));
  const Eigen::Vector3d c = pose.cameraCentre();
  for (int v = 0; v < view.height; ++v)
    for (int u = 0; u < view.width; ++u) {
      const Eigen::Vector3d d(double(u - view.cx) / view.fx, double(v - view.cy) / view.fy, 1.0);
      const double dz = (pose.rotation.transpose() * d).z();
      if (dz < 0) depth.at<float>(v, u) = float(-c.z() / dz);
    }
  return depth;
}

// A flat floor z = 0 over [-3, 3]^2 (0.1 apart), a keyframe camera above it, and where `lid` is
// given, a small square 0.3 above it there: an object standing on the floor.
TexturedModel floorModel(const std::optional<Eigen::Vector3d>& lid) {
  TexturedModel m;
  const int n = 61;
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) m.vertices.emplace_back(-3 + 0.1f * i, -3 + 0.1f * j, 0.0f);
  for (uint32_t j = 0; j + 1 < uint32_t(n); ++j)
    for (uint32_t i = 0; i + 1 < uint32_t(n); ++i) {
      const uint32_t a = j * n + i;
      m.triangles.push_back({a, a + 1, a + n + 1});
      m.triangles.push_back({a, a + n + 1, a + n});
    }
  if (lid) {
    const uint32_t a = uint32_t(m.vertices.size());
    for (int j = 0; j < 3; ++j)
      for (int i = 0; i < 3; ++i) m.vertices.push_back((*lid + Eigen::Vector3d(-0.1 + 0.1 * i, -0.1 + 0.1 * j, 0.3)).cast<float>());
    for (uint32_t j = 0; j < 2; ++j)
      for (uint32_t i = 0; i < 2; ++i) {
        const uint32_t b = a + j * 3 + i;
        m.triangles.push_back({b, b + 1, b + 4});
        m.triangles.push_back({b, b + 4, b + 3});
      }
  }
  Keyframe kf;
  kf.pose = lookAt({0, -3, 3}, {0, 0, 0}, Eigen::Vector3d::UnitZ());
  m.keyframes.push_back(kf);
  return m;
}

// Five held-out views on an arc around the floor's centre.
std::vector<WorldToCamera> arcViews() {
  std::vector<WorldToCamera> poses;
  for (double a : {-0.2, -0.1, 0.0, 0.1, 0.2})
    poses.push_back(lookAt({3.2 * std::sin(a), -3.2 * std::cos(a), 2}, {0, 0, 0}, Eigen::Vector3d::UnitZ()));
  return poses;
}

std::vector<Eigen::Vector3d> verticesOf(const TexturedModel& model) {
  std::vector<Eigen::Vector3d> points;
  for (const auto& v : model.vertices)
    if (v.z() == 0) points.push_back(v.cast<double>());
  return points;
}

void expectWhollyInView(const BoxOccluder& box, const std::vector<WorldToCamera>& poses, const CameraIntrinsics& view) {
  const double margin = 0.03 * std::min(view.width, view.height);
  for (const WorldToCamera& pose : poses)
    for (const Eigen::Vector3d& corner : box.corners()) {
      const Eigen::Vector3d c = pose.apply(corner);
      ASSERT_GT(c.z(), 0);
      const Eigen::Vector2d px = view.project(c);
      EXPECT_GE(px.x(), margin);
      EXPECT_GE(px.y(), margin);
      EXPECT_LE(px.x(), view.width - margin);
      EXPECT_LE(px.y(), view.height - margin);
    }
}

}  // namespace

TEST(BoxPlacement, BoxFacingStandsUprightAndFacesTheCamera) {
  // A camera rolled by 30 degrees: the box's width still lies flat, along its x axis as far as it can.
  WorldToCamera pose = lookAt({1, -3, 2}, {0, 0, 0}, Eigen::Vector3d::UnitZ());
  pose.rotation = Eigen::AngleAxisd(30 * M_PI / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix() * pose.rotation;
  const Eigen::Vector3d up = Eigen::Vector3d::UnitZ(), base(0.2, 0.1, 0);
  const BoxOccluder box = boxFacing(pose, base, up, 0.5, 0.3, 0.8);
  EXPECT_EQ(box.validationError(), "");
  EXPECT_NEAR(box.forward.norm(), 1, 1e-12);
  EXPECT_NEAR(box.forward.dot(up), 0, 1e-12);
  const Eigen::Vector3d camera_x = pose.rotation.row(0).transpose();
  EXPECT_NEAR(box.forward.dot(camera_x), (camera_x - camera_x.dot(up) * up).norm(), 1e-12);  // the flat part of x
  EXPECT_EQ(box.base_centre, base);
  EXPECT_EQ(box.up, up);
  EXPECT_EQ(box.width, 0.5);
  EXPECT_EQ(box.depth, 0.3);
  EXPECT_EQ(box.height, 0.8);
}

TEST(BoxPlacement, BoxAtPixelStandsOnTheSurfaceUnderThePixel) {
  const CameraIntrinsics view = CameraIntrinsics::pinhole(320, 240, 300, 300, 159.5, 119.5);
  const WorldToCamera pose = lookAt({0.3, -3, 2}, {0, 0, 0}, Eigen::Vector3d::UnitZ());
  const cv::Mat depth = floorDepth(pose, view);
  const Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  const auto box = boxAtPixel({180, 150}, 40, 60, depth, view, pose, up);
  ASSERT_TRUE(box);
  EXPECT_EQ(box->validationError(), "");
  const Eigen::Vector3d expected = floorUnder(pose, view, {180, 150});
  EXPECT_LT((box->base_centre - expected).norm(), 0.01) << box->base_centre.transpose() << " vs " << expected.transpose();
  EXPECT_EQ(box->up, up);
  const double z = pose.apply(box->base_centre).z();
  EXPECT_NEAR(box->width, 40 * z / view.fx, 1e-9);
  EXPECT_NEAR(box->depth, 0.7 * box->width, 1e-12);
  EXPECT_NEAR(box->height, 60 * z / view.fy, 1e-9);
  EXPECT_GT(box->forward.dot(pose.rotation.row(0).transpose()), 0.999);  // the camera's x axis is level here
  // No surface under the pixel: no box.
  EXPECT_FALSE(boxAtPixel({180, 150}, 40, 60, cv::Mat::zeros(240, 320, CV_32F), view, pose, up));
}

TEST(BoxPlacement, HeldOutBoxStandsNearTheLowerMiddleWhollyInView) {
  const CameraIntrinsics view = CameraIntrinsics::pinhole(320, 240, 300, 300, 159.5, 119.5);
  const std::vector<WorldToCamera> poses = arcViews();
  const TexturedModel model = floorModel(std::nullopt);
  std::vector<std::string> notes;
  const BoxOccluder box = placeHeldOutBox(verticesOf(model), model, view, poses, 0.15,
                                          [&](const std::string& note) { notes.push_back(note); });
  ASSERT_EQ(notes.size(), 1u);
  EXPECT_EQ(notes[0].rfind("the box stands on the dominant plane (", 0), 0u) << notes[0];
  EXPECT_LT((box.up - Eigen::Vector3d::UnitZ()).norm(), 1e-6) << box.up.transpose();
  EXPECT_EQ(box.base_centre.z(), 0);
  const Eigen::Vector3d target = floorUnder(poses[2], view, {0.5 * view.width, 0.55 * view.height});
  EXPECT_LT((box.base_centre - target).norm(), 0.08) << box.base_centre.transpose() << " vs " << target.transpose();
  const double z = poses[2].apply(box.base_centre).z();
  EXPECT_NEAR(box.width, 0.15 * view.width * z / view.fx, 1e-9);
  EXPECT_NEAR(box.depth, 0.6 * box.width, 1e-12);
  EXPECT_NEAR(box.height, 1.2 * box.width, 1e-12);
  expectWhollyInView(box, poses, view);
}

TEST(BoxPlacement, HeldOutBoxKeepsClearOfAnObjectOnThePlane) {
  const CameraIntrinsics view = CameraIntrinsics::pinhole(320, 240, 300, 300, 159.5, 119.5);
  const std::vector<WorldToCamera> poses = arcViews();
  const Eigen::Vector3d target = floorUnder(poses[2], view, {0.5 * view.width, 0.55 * view.height});
  const TexturedModel model = floorModel(target);  // an object right where the box would go
  const BoxOccluder box = placeHeldOutBox(verticesOf(model), model, view, poses, 0.15);
  EXPECT_EQ(box.base_centre.z(), 0);
  // Not within about the box's width of the object's vertices.
  EXPECT_GT((box.base_centre - target).head<2>().norm(), 0.1 + 0.5 * box.width) << box.base_centre.transpose();
  expectWhollyInView(box, poses, view);
}

TEST(BoxPlacement, HeldOutBoxSaysWhyWhenNoPlaceQualifies) {
  const CameraIntrinsics view = CameraIntrinsics::pinhole(320, 240, 300, 300, 159.5, 119.5);
  const std::vector<WorldToCamera> poses = arcViews();
  const TexturedModel model = floorModel(std::nullopt);
  try {
    placeHeldOutBox({Eigen::Vector3d(0, -10, 0)}, model, view, poses, 0.15);  // behind every camera
    FAIL() << "a place behind the cameras was accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("no place for the box"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("(0 candidates wholly in view"), std::string::npos) << e.what();
  }
  EXPECT_THROW(placeHeldOutBox(verticesOf(model), model, view, {}, 0.15), std::invalid_argument);
}

TEST(Metrics, ObjectPsnrScoresOnlyTheCoveredObject) {
  // A bright object on a dark cloth, a bright speck on the cloth; the render is 10 off on the
  // object, far off on the cloth, the speck and the uncovered part of the object.
  cv::Mat photo(64, 64, CV_8UC3, cv::Scalar::all(25));
  photo(cv::Rect(16, 16, 32, 32)).setTo(cv::Scalar(120, 130, 140));
  photo.at<cv::Vec3b>(5, 5) = {200, 200, 200};
  cv::Mat render;
  cv::add(photo, cv::Scalar::all(10), render);
  cv::Mat cloth(64, 64, CV_8U, cv::Scalar(255));
  cloth(cv::Rect(16, 16, 32, 32)).setTo(0);
  render.setTo(cv::Scalar::all(0), cloth);  // 25 off on the cloth, 200 on the speck
  render(cv::Rect(40, 16, 8, 32)).setTo(cv::Scalar::all(255));
  cv::Mat coverage(64, 64, CV_8U, cv::Scalar(255));
  coverage(cv::Rect(40, 16, 8, 32)).setTo(0);
  EXPECT_NEAR(objectPsnr(render, coverage, photo), 20 * std::log10(255.0 / 10), 1e-4);
  EXPECT_NEAR(objectPsnr(photo, coverage, photo), 10 * std::log10(255.0 * 255.0 / 1e-10), 1e-6);  // no error
  EXPECT_EQ(objectPsnr(render, cv::Mat::zeros(64, 64, CV_8U), photo), 0);  // nothing covered
  EXPECT_EQ(objectPsnr(render, coverage, photo, 150), 0);                    // no object that bright
}
