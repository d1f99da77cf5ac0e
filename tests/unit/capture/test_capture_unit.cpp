// Pieces of pre-observation on exact synthetic data: two-view solvers, meshing and its culling,
// bundle adjustment, trajectory alignment.
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "algo/capture/bundle_adjustment.h"
#include "algo/capture/local_adjustment.h"
#include "algo/capture/mesh_builder.h"
#include "algo/capture/spare_image.h"
#include "algo/capture/two_view_geometry.h"
#include "algo/eval/trajectory.h"

using namespace diminish;

namespace {

const CameraIntrinsics kCamera = CameraIntrinsics::pinhole(640, 480, 500, 500, 319.5, 239.5);

WorldToCamera poseAt(const Eigen::Vector3d& centre, double yaw_deg) {
  const Eigen::Matrix3d r = Eigen::AngleAxisd(yaw_deg * M_PI / 180, Eigen::Vector3d::UnitY()).toRotationMatrix();
  return WorldToCamera::fromRt(r, -r * centre);
}

// Random points in front of the origin camera, depth 2..4.
std::vector<Eigen::Vector3d> randomPoints(size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1), z(2, 4);
  std::vector<Eigen::Vector3d> p;
  for (size_t i = 0; i < n; ++i) {
    const double d = z(rng);
    p.emplace_back(u(rng) * d * 0.55, u(rng) * d * 0.4, d);
  }
  return p;
}

}  // namespace

class EssentialSolvers : public ::testing::TestWithParam<EssentialSolver> {};

TEST_P(EssentialSolvers, RecoverTheRelativePoseWithOutliers) {
  const auto points = randomPoints(300, 3);
  const WorldToCamera a;
  const WorldToCamera b = poseAt({0.3, 0.05, 0.1}, 6);
  const cv::Matx33d k = kCamera.cameraMatrix();
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0, 0.3);
  std::uniform_real_distribution<double> anywhere(0, 400);
  std::vector<cv::Point2f> first, second;
  for (size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector2d pa = projectIdeal(k, a, points[i]), pb = projectIdeal(k, b, points[i]);
    first.emplace_back(float(pa.x() + noise(rng)), float(pa.y() + noise(rng)));
    if (i % 5 == 0)  // 20% gross outliers
      second.emplace_back(float(anywhere(rng)), float(anywhere(rng)));
    else
      second.emplace_back(float(pb.x() + noise(rng)), float(pb.y() + noise(rng)));
  }
  std::vector<uchar> inliers;
  const auto e = estimateEssential(first, second, k, GetParam(), 1.0, inliers);
  ASSERT_TRUE(e.has_value());
  const RelativePose motion = recoverPoseFromEssential(*e, first, second, k, inliers);
  const RelativePose truth = relativePose(a, b);
  EXPECT_LT(rotationAngleBetween(motion.rotation, truth.rotation) * 180 / M_PI, 0.3);
  EXPECT_GT(motion.translation.normalized().dot(truth.translation.normalized()), 0.995);
  size_t outliers_accepted = 0;
  for (size_t i = 0; i < points.size(); i += 5) outliers_accepted += inliers[i];
  EXPECT_LE(outliers_accepted, 3u);
}

INSTANTIATE_TEST_SUITE_P(Capture, EssentialSolvers, ::testing::Values(EssentialSolver::FivePoint, EssentialSolver::EightPoint));

TEST(MeshBuilder, DelaunayOfAGridKeepsEveryCellAndOrientsCounterClockwise) {
  std::vector<Eigen::Vector3f> v;
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 8; ++c) v.emplace_back(float(-0.7 + 0.2 * c), float(-0.5 + 0.2 * r), 2.0f);
  MeshStats stats;
  const auto tris = meshFromView(v, WorldToCamera{}, kCamera, MeshCulling{}, &stats);
  EXPECT_EQ(tris.size(), size_t(2 * 7 * 5));
  const cv::Matx33d k = kCamera.cameraMatrix();
  for (const Triangle& t : tris) {
    const Eigen::Vector2d a = projectIdeal(k, {}, v[t[0]].cast<double>()), b = projectIdeal(k, {}, v[t[1]].cast<double>()),
                          c = projectIdeal(k, {}, v[t[2]].cast<double>());
    const double cross = (b - a).x() * (c - a).y() - (b - a).y() * (c - a).x();
    EXPECT_LT(cross, 0) << "counter-clockwise as displayed means negative in y-down pixels";
  }
  const auto fans = buildTriangleFans(tris, v.size());
  EXPECT_EQ(fans[9].neighbours.size(), 6u);  // an interior vertex of a regular triangulation
}

TEST(MeshBuilder, CullsDepthDiscontinuitiesAndSlivers) {
  // Left half at depth 2, right half at depth 6: triangles across the step are culled.
  std::vector<Eigen::Vector3f> v;
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 8; ++c) {
      const float z = c < 4 ? 2.0f : 6.0f;
      v.emplace_back(float((-0.7 + 0.2 * c) * z / 2), float((-0.5 + 0.2 * r) * z / 2), z);
    }
  MeshStats stats;
  const auto tris = meshFromView(v, WorldToCamera{}, kCamera, MeshCulling{}, &stats);
  EXPECT_GT(stats.depth_discontinuity, 0u);
  for (const Triangle& t : tris) {
    const float zmin = std::min({v[t[0]].z(), v[t[1]].z(), v[t[2]].z()});
    const float zmax = std::max({v[t[0]].z(), v[t[1]].z(), v[t[2]].z()});
    EXPECT_EQ(zmin, zmax) << "a triangle spans the depth step";
  }
  // Nearly collinear points make slivers; they are dropped.
  std::vector<Eigen::Vector3f> line;
  for (int i = 0; i < 10; ++i) line.emplace_back(float(-0.5 + 0.1 * i), float(0.001 * (i % 2)), 2.0f);
  MeshStats sliver_stats;
  EXPECT_TRUE(meshFromView(line, WorldToCamera{}, kCamera, MeshCulling{}, &sliver_stats).empty());
}

TEST(MeshBuilder, ExtendingAddsNoOverlapAndReusesBorderVertices) {
  // A mesh of the left half, then the right half added from a second view.
  std::vector<Eigen::Vector3f> v;
  std::vector<uint32_t> right;
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 8; ++c) {
      if (c >= 4) right.push_back(uint32_t(v.size()));
      v.emplace_back(float(-0.7 + 0.2 * c), float(-0.5 + 0.2 * r), 2.0f);
    }
  std::vector<Eigen::Vector3f> left_only(v);
  std::vector<Triangle> tris;
  std::vector<uint32_t> left;
  for (uint32_t i = 0; i < v.size(); ++i)
    if (std::find(right.begin(), right.end(), i) == right.end()) left.push_back(i);
  extendMeshInView(tris, v, left, WorldToCamera{}, kCamera, MeshCulling{});
  // Only triangles among the left vertices may exist so far: mesh them alone.
  tris.erase(std::remove_if(tris.begin(), tris.end(),
                            [&](const Triangle& t) {
                              return std::find(right.begin(), right.end(), t[0]) != right.end() ||
                                     std::find(right.begin(), right.end(), t[1]) != right.end() ||
                                     std::find(right.begin(), right.end(), t[2]) != right.end();
                            }),
             tris.end());
  const size_t before = tris.size();
  const MeshStats grown = extendMeshInView(tris, v, right, poseAt({0.2, 0, 0}, 3), kCamera, MeshCulling{});
  EXPECT_GT(grown.kept, 0u);
  EXPECT_EQ(tris.size(), size_t(2 * 7 * 5)) << "the union is the full grid: no gap, no overlap";
  // Extending again with the same vertices adds nothing: everything is covered.
  const MeshStats again = extendMeshInView(tris, v, right, WorldToCamera{}, kCamera, MeshCulling{});
  EXPECT_EQ(again.kept, 0u);
  EXPECT_GT(before, 0u);
  cv::Mat mask;
  EXPECT_GT(meshCoverage(tris, v, WorldToCamera{}, kCamera, mask, 4), 0.25);
}

namespace {

// Five keyframes seeing 200 points with 0.3 px noise; points and three of the poses perturbed.
void perturbedProblem(TexturedModel& model, std::vector<Observation>& observations) {
  const auto points = randomPoints(200, 11);
  std::mt19937 rng(2);
  std::normal_distribution<double> pixel_noise(0, 0.3), point_noise(0, 0.03), angle_noise(0, 0.01);
  for (int k = 0; k < 5; ++k) {
    Keyframe kf;
    kf.intrinsics = kCamera;
    kf.pose = poseAt({0.15 * k, 0.02 * k, 0}, 2.0 * k);
    model.keyframes.push_back(kf);
  }
  const cv::Matx33d kk = kCamera.cameraMatrix();
  for (size_t i = 0; i < points.size(); ++i) {
    for (uint32_t k = 0; k < 5; ++k) {
      const Eigen::Vector2d p = projectIdeal(kk, model.keyframes[k].pose, points[i]);
      observations.push_back({k, uint32_t(i), p + Eigen::Vector2d(pixel_noise(rng), pixel_noise(rng))});
    }
    model.vertices.push_back((points[i] + Eigen::Vector3d(point_noise(rng), point_noise(rng), point_noise(rng))).cast<float>());
  }
  for (int k = 2; k < 5; ++k) {  // perturb all but the two gauge keyframes
    auto& pose = model.keyframes[k].pose;
    pose.rotation = Eigen::AngleAxisd(angle_noise(rng), Eigen::Vector3d::UnitX()).toRotationMatrix() * pose.rotation;
    pose.translation += Eigen::Vector3d(0.01, -0.01, 0.005);
  }
}

}  // namespace

TEST(BundleAdjustment, ReducesTheErrorOfAPerturbedProblem) {
  TexturedModel model;
  std::vector<Observation> observations;
  perturbedProblem(model, observations);
  BundleOptions options;
  options.fixed_keyframes = 2;  // origin and scale
  const BundleReport report = bundleAdjust(model, observations, options);
  ASSERT_TRUE(report.ran) << report.message;
  EXPECT_GT(report.rms_before_px, 3.0);
  EXPECT_LT(report.rms_after_px, 0.5);
  EXPECT_LT(report.rms_after_px, report.rms_before_px / 5);
  // Observations referring to missing keyframes are refused, not crashed on.
  observations.push_back({9, 0, Eigen::Vector2d(0, 0)});
  EXPECT_FALSE(bundleAdjust(model, observations).ran);
}

// The capture's local adjustment on its worker: what takeUp writes is what bundleAdjust gives in
// line on the same input, and what the frame path added meanwhile (a vertex, a keyframe) and
// what it must not touch stays as it is.
TEST(LocalAdjustment, TakesUpWhatBundleAdjustGivesAndLeavesLaterAdditionsAlone) {
  TexturedModel model;
  std::vector<Observation> observations;
  perturbedProblem(model, observations);
  BundleOptions options;
  options.window_keyframes = 3;
  options.max_iterations = 10;
  options.threads = 1;
  TexturedModel in_line = model;
  ASSERT_TRUE(bundleAdjust(in_line, observations, options).ran);

  LocalAdjustmentJob job(options);
  job.start(model, observations);
  ASSERT_TRUE(job.started());
  // The frame path goes on meanwhile: a new vertex and keyframe, more observations.
  const Eigen::Vector3f added_vertex(0.5f, 0.25f, 3.0f);
  model.vertices.push_back(added_vertex);
  Keyframe added;
  added.intrinsics = kCamera;
  added.pose = poseAt({0.9, 0.1, 0}, 11);
  model.keyframes.push_back(added);
  observations.push_back({5, uint32_t(model.vertices.size() - 1), Eigen::Vector2d(100, 100)});
  const TexturedModel before = model;

  ASSERT_TRUE(job.takeUp(model));
  EXPECT_FALSE(job.started());
  EXPECT_TRUE(job.report().ran);
  EXPECT_LT(job.report().rms_after_px, job.report().rms_before_px);
  for (size_t i = 0; i + 1 < model.vertices.size(); ++i) ASSERT_EQ(model.vertices[i], in_line.vertices[i]) << i;
  for (size_t k = 0; k + 1 < model.keyframes.size(); ++k) {
    EXPECT_EQ(model.keyframes[k].pose.rotation, in_line.keyframes[k].pose.rotation) << k;
    EXPECT_EQ(model.keyframes[k].pose.translation, in_line.keyframes[k].pose.translation) << k;
  }
  EXPECT_EQ(model.vertices.back(), added_vertex);
  EXPECT_EQ(model.keyframes.back().pose.translation, before.keyframes.back().pose.translation);
  // The first two keyframes are outside the window of 3 and stayed put.
  EXPECT_EQ(model.keyframes[0].pose.translation, before.keyframes[0].pose.translation);
  EXPECT_EQ(model.keyframes[1].pose.translation, before.keyframes[1].pose.translation);
  EXPECT_NE(model.keyframes[4].pose.translation, before.keyframes[4].pose.translation);
  EXPECT_THROW(job.takeUp(model), std::logic_error);
}

// A copy of a kept frame comes from a buffer made ahead on the worker, owns its pixels, and the
// next copy gets a buffer of its own.
TEST(SpareImage, CopiesOwnTheirPixelsAndComeFromTheSpareAfterTheFirst) {
  SpareImage spare;
  cv::Mat frame(48, 64, CV_8UC3);
  cv::randu(frame, 0, 255);
  const cv::Mat first = spare.copyOf(frame);
  EXPECT_EQ(spare.spareCopies(), 0u);  // no spare of that size yet: a clone
  EXPECT_EQ(cv::norm(first, frame, cv::NORM_INF), 0);
  frame.setTo(cv::Scalar(7, 8, 9));
  const cv::Mat second = spare.copyOf(frame);
  EXPECT_EQ(spare.spareCopies(), 1u);
  EXPECT_EQ(cv::norm(second, frame, cv::NORM_INF), 0);
  EXPECT_GT(cv::norm(first, frame, cv::NORM_INF), 0) << "the first copy kept its own pixels";
  EXPECT_NE(first.data, frame.data);
  EXPECT_NE(second.data, frame.data);
  EXPECT_NE(second.data, first.data);
  const cv::Mat third = spare.copyOf(frame);
  EXPECT_EQ(spare.spareCopies(), 2u);
  EXPECT_NE(third.data, second.data);
  // Another size: a clone again, then spares of that size.
  const cv::Mat grey(10, 12, CV_8UC1, cv::Scalar(3));
  EXPECT_EQ(cv::norm(spare.copyOf(grey), grey, cv::NORM_INF), 0);
  EXPECT_EQ(spare.spareCopies(), 2u);
  EXPECT_EQ(cv::norm(spare.copyOf(grey), grey, cv::NORM_INF), 0);
  EXPECT_EQ(spare.spareCopies(), 3u);
}

TEST(Trajectory, SimilarityAlignmentRecoversAKnownTransform) {
  std::vector<Eigen::Vector3d> reference, estimated;
  const Eigen::Matrix3d r = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  for (int i = 0; i < 50; ++i) {
    const Eigen::Vector3d p(std::cos(0.1 * i), std::sin(0.13 * i), 0.05 * i);
    reference.push_back(p);
    estimated.push_back(0.25 * (r * p) + Eigen::Vector3d(3, -1, 2));
  }
  const eval::TrajectoryError e = eval::absoluteTrajectoryError(estimated, reference);
  EXPECT_NEAR(e.alignment.scale, 4.0, 1e-9);
  EXPECT_LT(e.ate_rmse, 1e-9);
  EXPECT_NEAR(e.path_length, eval::pathLength(reference), 1e-12);
  // A wrong frame shows up.
  estimated[10] += Eigen::Vector3d(0.5, 0, 0);
  EXPECT_GT(eval::absoluteTrajectoryError(estimated, reference).ate_rmse, 0.01);
  // Too few pairs: identity, no crash.
  EXPECT_EQ(eval::alignSimilarity({reference[0]}, {reference[1]}).scale, 1.0);
}
