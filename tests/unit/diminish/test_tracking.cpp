// Geometric registration of diminish mode (paper 4.1): the CPU mesh z-buffer, tracking by
// synthesis and relocalization, on a synthetic scene and on the real ViSP cube video with a
// T-3DM captured from it, scored against COLMAP's independent reference trajectory.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "algo/diminish/mesh_depth.h"
#include "algo/diminish/relocalizer.h"
#include "algo/diminish/synthesis_tracker.h"
#include "algo/eval/trajectory.h"
#include "algo/model/model_store.h"
#include "algo/render/ibr_renderer.h"
#include "algo/render/synthetic_model.h"
#include "tests/unit/diminish/test_tracking_data.h"
#include "tests/unit/render/gpu_test_support.h"

using namespace diminish;
using namespace diminish::test;

namespace {

double degrees(double radians) { return radians * 180.0 / M_PI; }
double rotationErrorDeg(const WorldToCamera& a, const WorldToCamera& b) {
  return degrees(rotationAngleBetween(a.rotation, b.rotation));
}

cv::Mat noiseImage(cv::Size size, uint64_t seed) {
  cv::Mat noise(size, CV_8UC1);
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
  return noise;
}

// The height field's own colour is too smooth to track corners on (periods of 70-200 px): a
// blotchy value noise (random grey levels on a 0.04-unit grid, ~6 px in the views here,
// interpolated bilinearly) gives Harris corners that LK can follow to a small fraction of a pixel.
cv::Vec3f blotches(const Eigen::Vector3f& p) {
  auto value = [](int i, int j) {
    uint32_t h = uint32_t(i) * 73856093u ^ uint32_t(j) * 19349663u;
    h ^= h >> 13;
    h *= 0x5bd1e995u;
    h ^= h >> 15;
    return float(h & 0xffff) / 65535.0f;
  };
  const float cell = 0.04f;
  const float x = p.x() / cell, y = p.y() / cell;
  const int i = int(std::floor(x)), j = int(std::floor(y));
  const float ax = x - float(i), ay = y - float(j);
  const float v = (1 - ay) * ((1 - ax) * value(i, j) + ax * value(i + 1, j)) +
                  ay * ((1 - ax) * value(i, j + 1) + ax * value(i + 1, j + 1));
  const float g = 0.15f + 0.7f * v;
  return {g, g, g};
}

synthetic::Scene texturedHeightField() {
  synthetic::HeightFieldOptions o;
  o.render_images = false;
  synthetic::Scene scene = synthetic::makeHeightField(o);
  scene.colour = blotches;
  return scene;
}

// The software render of a synthetic scene as an IBR frame: BGRA with alpha 255 on the surface.
void softwareIbr(const synthetic::Scene& scene, const WorldToCamera& pose, const CameraIntrinsics& view, cv::Mat& colour,
                 cv::Mat& depth) {
  const cv::Mat bgr = synthetic::renderMesh(scene.model.vertices, scene.model.triangles, scene.colour, pose, view,
                                            {1, 1, 1}, &depth);
  cv::cvtColor(bgr, colour, cv::COLOR_BGR2BGRA);
  std::vector<cv::Mat> channels;
  cv::split(colour, channels);
  cv::compare(depth, 0, channels[3], cv::CMP_GT);
  cv::merge(channels, colour);
}

cv::Mat greyOfBgr(const cv::Mat& bgr) {
  cv::Mat grey;
  cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
  return grey;
}

struct DepthAgreement {
  int both = 0, only_one = 0;     // pixels with depth in both maps / in just one
  double median_relative = 0, p99_relative = 0;
};

DepthAgreement compareDepth(const cv::Mat& a, const cv::Mat& b) {
  DepthAgreement r;
  std::vector<double> relative;
  for (int y = 0; y < a.rows; ++y)
    for (int x = 0; x < a.cols; ++x) {
      const float da = a.at<float>(y, x), db = b.at<float>(y, x);
      if (da > 0 && db > 0) {
        ++r.both;
        relative.push_back(std::abs(da - db) / db);
      } else if (da > 0 || db > 0) {
        ++r.only_one;
      }
    }
  if (relative.empty()) return r;
  std::sort(relative.begin(), relative.end());
  r.median_relative = relative[relative.size() / 2];
  r.p99_relative = relative[std::min(relative.size() - 1, size_t(0.99 * double(relative.size())))];
  return r;
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

class GpuTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const Result<void> current = gpuContext().makeCurrent();
    ASSERT_TRUE(current) << current.error();
  }
};
class MeshDepthGl : public GpuTest {};

}  // namespace

// ---- The CPU z-buffer -----------------------------------------------------------------------

TEST(MeshDepth, MatchesTheSoftwareRendererOfTheSyntheticScene) {
  synthetic::HeightFieldOptions o;
  o.render_images = false;
  const synthetic::Scene scene = synthetic::makeHeightField(o);
  const CameraIntrinsics view = synthetic::heightFieldIntrinsics(o);
  for (double tilt : {0.0, 25.0, 40.0}) {
    const WorldToCamera pose = synthetic::capPose(2.6, tilt, 35);
    cv::Mat reference;
    synthetic::renderMesh(scene.model.vertices, scene.model.triangles, scene.colour, pose, view, {1, 1, 1}, &reference);
    const cv::Mat depth = renderMeshDepth(scene.model, pose, view);
    ASSERT_EQ(depth.type(), CV_32F);
    ASSERT_EQ(depth.size(), cv::Size(view.width, view.height));
    const DepthAgreement a = compareDepth(depth, reference);
    EXPECT_GT(a.both, view.width * view.height / 4) << "tilt " << tilt;
    EXPECT_LE(a.only_one, a.both / 500) << "tilt " << tilt;  // at most a few rim pixels
    EXPECT_LT(a.p99_relative, 1e-5) << "tilt " << tilt;
  }
}

TEST(MeshDepth, ClipsTrianglesThatReachBehindTheCamera) {
  // A floor (z = 0) far larger than the view, seen from 1 unit above it looking ahead and down:
  // every triangle has corners behind the camera, so only near-plane clipping draws it.
  TexturedModel floor;
  floor.vertices = {{-50, -50, 0}, {50, -50, 0}, {50, 50, 0}, {-50, 50, 0}};
  floor.triangles = {{0, 1, 2}, {0, 2, 3}};
  const Eigen::Vector3d eye(0, 0, 1);
  const WorldToCamera pose = synthetic::lookAt(eye, Eigen::Vector3d(0, 3, 0), Eigen::Vector3d::UnitZ());
  const CameraIntrinsics view = CameraIntrinsics::pinhole(160, 120, 150, 150, 79.5, 59.5);
  const cv::Mat depth = renderMeshDepth(floor, pose, view);
  int hits = 0, checked = 0;
  for (int y = 0; y < view.height; y += 3)
    for (int x = 0; x < view.width; x += 3) {
      // The ray through (x, y) with camera z = 1, in world coordinates; where it meets z = 0.
      const Eigen::Vector3d ray_camera((x - view.cx) / view.fx, (y - view.cy) / view.fy, 1.0);
      const Eigen::Vector3d ray = pose.rotation.transpose() * ray_camera;
      const double lambda = ray.z() < 0 ? -eye.z() / ray.z() : -1;
      const Eigen::Vector3d hit = eye + lambda * ray;
      const bool on_floor = lambda > 0 && std::abs(hit.x()) < 49 && std::abs(hit.y()) < 49;
      const float d = depth.at<float>(y, x);
      ++checked;
      if (!on_floor) {
        if (lambda < 0) {
          EXPECT_EQ(d, 0.0f) << "sky at " << x << "," << y;
        }
        continue;
      }
      ++hits;
      ASSERT_GT(d, 0.0f) << "floor missing at " << x << "," << y;
      EXPECT_NEAR(d, lambda, 1e-4 * lambda) << x << "," << y;  // camera z of the hit is lambda
    }
  EXPECT_GT(hits, checked / 3);
}

TEST(MeshDepth, RefusesDistortedViewsAndBadTriangles) {
  TexturedModel model;
  model.vertices = {{0, 0, 2}, {1, 0, 2}, {0, 1, 2}};
  model.triangles = {{0, 1, 2}};
  CameraIntrinsics view = CameraIntrinsics::pinhole(64, 48, 50, 50, 31.5, 23.5);
  EXPECT_GT(cv::countNonZero(renderMeshDepth(model, WorldToCamera{}, view)), 0);
  CameraIntrinsics distorted = view;
  distorted.distortion[0] = -0.1;
  EXPECT_THROW(renderMeshDepth(model, WorldToCamera{}, distorted), std::invalid_argument);
  model.triangles = {{0, 1, 7}};
  EXPECT_THROW(renderMeshDepth(model, WorldToCamera{}, view), std::invalid_argument);
}

TEST_F(MeshDepthGl, AgreesWithTheGlRenderersDepthOnTheSyntheticScene) {
  synthetic::HeightFieldOptions o;
  o.cameras = 8;
  const synthetic::Scene scene = synthetic::makeHeightField(o);
  const CameraIntrinsics view = synthetic::heightFieldIntrinsics(o);
  IbrRenderer renderer;
  renderer.setModel(scene.model);
  for (double tilt : {5.0, 30.0}) {
    const WorldToCamera pose = synthetic::capPose(2.4, tilt, 120);
    const RenderedView gl = renderModelAtPose(renderer, pose, view, RenderSettings{});
    const DepthAgreement a = compareDepth(renderMeshDepth(scene.model, pose, view), gl.depth);
    std::printf("mesh depth vs GL (synthetic, tilt %.0f): %d px in both, %d in one, relative median %.2e p99 %.2e\n",
                tilt, a.both, a.only_one, a.median_relative, a.p99_relative);
    EXPECT_GT(a.both, view.width * view.height / 4);
    EXPECT_LE(a.only_one, a.both / 1000);  // rim pixels, where the two rasterisers' rules differ
    EXPECT_LT(a.median_relative, 1e-5);
    EXPECT_LT(a.p99_relative, 1e-4);
  }
}

// ---- Harris corners on kept buffers, against OpenCV's goodFeaturesToTrack ------------------

TEST(HarrisCorners, FindTheCornersGoodFeaturesToTrackFinds) {
  const synthetic::Scene scene = texturedHeightField();
  const CameraIntrinsics view = synthetic::heightFieldIntrinsics({});
  cv::Mat unused;
  std::vector<cv::Mat> images = {greyOfBgr(synthetic::renderMesh(scene.model.vertices, scene.model.triangles, scene.colour,
                                                                 synthetic::capPose(2.6, 20, 30), view, {1, 1, 1}, &unused))};
  const cv::Mat real = cv::imread(vispImage("cube/image.%04d.pgm", 40), cv::IMREAD_GRAYSCALE);
  if (!real.empty()) images.push_back(real);
  HarrisCorners harris;
  std::vector<cv::Point2f> ours, theirs;
  for (const cv::Mat& image : images) {
    cv::Mat mask(image.size(), CV_8UC1, cv::Scalar(255));
    mask(cv::Rect(image.cols / 3, image.rows / 3, image.cols / 3, image.rows / 3)).setTo(0);
    for (int round = 0; round < 2; ++round) {  // the second call reuses the buffers of the first
      harris.detect(image, mask, 300, 0.01, 7, ours);
      cv::goodFeaturesToTrack(image, theirs, 300, 0.01, 7, mask, 3, true, 0.04);
      ASSERT_FALSE(ours.empty());
      // Same corners, give or take the order of equal responses and the disc vs. distance test.
      int matched = 0;
      for (const cv::Point2f& p : ours) {
        ASSERT_NE(mask.at<uchar>(int(p.y), int(p.x)), 0) << "corner inside the mask's hole";
        for (const cv::Point2f& q : theirs)
          if (cv::norm(p - q) < 0.5) {
            ++matched;
            break;
          }
      }
      if (round == 0)
        std::printf("Harris %dx%d: %zu corners, goodFeaturesToTrack %zu, %d of ours within 0.5 px of theirs\n",
                    image.cols, image.rows, ours.size(), theirs.size(), matched);
      EXPECT_NEAR(double(ours.size()), double(theirs.size()), 0.03 * double(theirs.size()));
      EXPECT_GE(matched, int(0.95 * double(ours.size()))) << matched << " of " << ours.size();
    }
  }
}

// ---- Tracking by synthesis on the synthetic scene (no GL: the IBR is the software render) ----

// One step of about 2.5 degrees over the synthetic scene: the IBR drawn at `previous`, the live
// frame at `current`.
struct SyntheticStep {
  CameraIntrinsics view = synthetic::heightFieldIntrinsics({});
  WorldToCamera previous = synthetic::capPose(2.6, 20, 30), current = synthetic::capPose(2.55, 22, 32.5);
  cv::Mat ibr_colour, ibr_depth, live;
};
SyntheticStep syntheticStep() {
  const synthetic::Scene scene = texturedHeightField();
  SyntheticStep s;
  cv::Mat unused_depth;
  softwareIbr(scene, s.previous, s.view, s.ibr_colour, s.ibr_depth);
  s.live = greyOfBgr(synthetic::renderMesh(scene.model.vertices, scene.model.triangles, scene.colour, s.current, s.view,
                                           {1, 1, 1}, &unused_depth));
  return s;
}

TEST(SynthesisTracker, RecoversAMotionAndRefusesWhatDoesNotMatch) {
  const SyntheticStep step = syntheticStep();
  const CameraIntrinsics& view = step.view;
  const WorldToCamera &previous = step.previous, &current = step.current;
  const cv::Mat &ibr_colour = step.ibr_colour, &ibr_depth = step.ibr_depth, &live = step.live;
  TrackingOptions options;
  SynthesisTracker tracker(options);
  const TrackingResult r = tracker.track(ibr_colour, ibr_depth, view, previous, cv::Mat(), live, view);
  std::printf("synthetic: corners %d tracked %d inliers %d rms %.3f px, rotation error %.4f deg, centre error %.5f\n",
              r.corners, r.tracked, r.inliers, r.rms_px, rotationErrorDeg(r.pose, current),
              (r.pose.cameraCentre() - current.cameraCentre()).norm());
  ASSERT_TRUE(r.ok) << r.failure;
  EXPECT_STREQ(r.failure, "");
  EXPECT_GE(r.inliers, options.min_inliers);
  EXPECT_LT(rotationErrorDeg(r.pose, current), 0.05);
  EXPECT_LT((r.pose.cameraCentre() - current.cameraCentre()).norm(), 0.005);  // of 2.6 units away
  // The motion was ~2.5 degrees: staying put would be far off, so the test can tell.
  EXPECT_GT(rotationErrorDeg(previous, current), 1.0);

  // The gate: a live frame of noise does not match the model.
  SynthesisTracker fresh(options);
  const TrackingResult noise = fresh.track(ibr_colour, ibr_depth, view, previous, cv::Mat(), noiseImage(live.size(), 7), view);
  EXPECT_FALSE(noise.ok);
  EXPECT_STRNE(noise.failure, "");
  std::printf("synthetic noise: refused (%s), tracked %d inliers %d\n", noise.failure, noise.tracked, noise.inliers);

  // Everything excluded: no corners are left to track.
  const cv::Mat everything(ibr_colour.size(), CV_8UC1, cv::Scalar(255));
  const TrackingResult excluded = fresh.track(ibr_colour, ibr_depth, view, previous, everything, live, view);
  EXPECT_FALSE(excluded.ok);
  EXPECT_EQ(excluded.corners, 0);
  EXPECT_STREQ(excluded.failure, "too few corners with depth in the IBR image");

  // Bad input is named, not crashed on.
  const TrackingResult wrong_type = fresh.track(greyOfBgr(ibr_colour(cv::Rect(0, 0, 8, 8)).clone()), ibr_depth, view,
                                                previous, cv::Mat(), live, view);
  EXPECT_FALSE(wrong_type.ok);
  EXPECT_STREQ(wrong_type.failure, "IBR colour is not a CV_8UC4 (BGRA) image");
  cv::Mat odd_live;
  cv::resize(live, odd_live, cv::Size(view.width * 3 / 2, view.height * 3 / 2));
  const TrackingResult odd = fresh.track(ibr_colour, ibr_depth, view, previous, cv::Mat(), odd_live,
                                         view.resized(odd_live.cols, odd_live.rows));
  EXPECT_STREQ(odd.failure, "live frame is not the IBR image's size times an integer");
}

TEST(SynthesisTracker, TracksALiveFrameTwiceTheIbrsSize) {
  const synthetic::Scene scene = texturedHeightField();
  const CameraIntrinsics view = synthetic::heightFieldIntrinsics({});
  const CameraIntrinsics live_view = view.resized(2 * view.width, 2 * view.height);
  const WorldToCamera previous = synthetic::capPose(2.6, 20, 200);
  const WorldToCamera current = synthetic::capPose(2.6, 21.5, 202);
  cv::Mat ibr_colour, ibr_depth, unused_depth;
  softwareIbr(scene, previous, view, ibr_colour, ibr_depth);
  const cv::Mat live = greyOfBgr(synthetic::renderMesh(scene.model.vertices, scene.model.triangles, scene.colour,
                                                       current, live_view, {1, 1, 1}, &unused_depth));
  SynthesisTracker tracker{TrackingOptions{}};
  const TrackingResult r = tracker.track(ibr_colour, ibr_depth, view, previous, cv::Mat(), live, live_view);
  ASSERT_TRUE(r.ok) << r.failure;
  EXPECT_LT(rotationErrorDeg(r.pose, current), 0.05);
  EXPECT_LT((r.pose.cameraCentre() - current.cameraCentre()).norm(), 0.005);
}

// The two steps the pipeline overlaps (the reference prepared while the last frame is
// composited) give what track() gives, and a reference is used for one frame only.
TEST(SynthesisTracker, APreparedReferenceTracksAsTrackDoesOnce) {
  const SyntheticStep step = syntheticStep();
  const CameraIntrinsics& view = step.view;
  const WorldToCamera& previous = step.previous;
  const cv::Mat &ibr_colour = step.ibr_colour, &ibr_depth = step.ibr_depth, &live = step.live;
  SynthesisTracker whole{TrackingOptions{}}, stepped{TrackingOptions{}};
  const TrackingResult expected = whole.track(ibr_colour, ibr_depth, view, previous, cv::Mat(), live, view);
  ASSERT_TRUE(expected.ok) << expected.failure;

  // The reference's images are the caller's again once it returns: spoil them.
  cv::Mat spoiled_colour = ibr_colour.clone(), spoiled_depth = ibr_depth.clone();
  stepped.prepareReference(spoiled_colour, spoiled_depth, view, previous, cv::Mat());
  spoiled_colour.setTo(0);
  spoiled_depth.setTo(0);
  const TrackingResult r = stepped.trackPrepared(live, view);
  ASSERT_TRUE(r.ok) << r.failure;
  EXPECT_EQ(r.corners, expected.corners);
  EXPECT_EQ(r.tracked, expected.tracked);
  EXPECT_EQ(r.inliers, expected.inliers);
  EXPECT_EQ(r.pose.rotation, expected.pose.rotation);
  EXPECT_EQ(r.pose.translation, expected.pose.translation);
  EXPECT_GT(stepped.lastTimes().reference_ms, 0);
  EXPECT_GT(stepped.lastTimes().live_ms, 0);

  const TrackingResult again = stepped.trackPrepared(live, view);
  EXPECT_FALSE(again.ok);
  EXPECT_STREQ(again.failure, "no reference prepared");

  // A reference that failed says why when the frame is tracked.
  const cv::Mat everything(ibr_colour.size(), CV_8UC1, cv::Scalar(255));
  stepped.prepareReference(ibr_colour, ibr_depth, view, previous, everything);
  const TrackingResult excluded = stepped.trackPrepared(live, view);
  EXPECT_FALSE(excluded.ok);
  EXPECT_STREQ(excluded.failure, "too few corners with depth in the IBR image");
}

TEST(SynthesisTracker, PredictsFromTheMotionBetweenTrackedFramesOnly) {
  const synthetic::Scene scene = texturedHeightField();
  const CameraIntrinsics view = synthetic::heightFieldIntrinsics({});
  auto truth = [](int k) { return synthetic::capPose(2.6, 20 + 1.0 * k, 30 + 2.0 * k); };
  auto live = [&](const WorldToCamera& pose) {
    cv::Mat unused;
    return greyOfBgr(synthetic::renderMesh(scene.model.vertices, scene.model.triangles, scene.colour, pose, view,
                                           {1, 1, 1}, &unused));
  };
  cv::Mat colour, depth;
  SynthesisTracker tracker{TrackingOptions{}};
  TrackingOptions still_options;
  still_options.constant_velocity = false;
  SynthesisTracker still{still_options};
  WorldToCamera pose = truth(0), still_pose = truth(0);
  for (int k = 0; k <= 4; ++k) {
    // Frame 0 is registered against the IBR at its own pose: a refinement, not a motion.
    softwareIbr(scene, pose, view, colour, depth);
    const TrackingResult r = tracker.track(colour, depth, view, pose, cv::Mat(), live(truth(k)), view);
    ASSERT_TRUE(r.ok) << "frame " << k << ": " << r.failure;
    const double previous_error = rotationErrorDeg(pose, truth(k));
    const double predicted_error = rotationErrorDeg(tracker.lastPrediction(), truth(k));
    if (k < 2) {
      // No motion between two tracked frames yet (frame 0 -> 1 follows a refinement).
      EXPECT_EQ(tracker.lastPrediction().rotation, pose.rotation) << "frame " << k;
      EXPECT_EQ(tracker.lastPrediction().translation, pose.translation) << "frame " << k;
    } else {
      EXPECT_GT(previous_error, 1.0) << "frame " << k;  // the camera moved ~2 degrees a frame
      EXPECT_LT(predicted_error, 0.25 * previous_error) << "frame " << k;
    }
    pose = r.pose;
    softwareIbr(scene, still_pose, view, colour, depth);
    const TrackingResult s = still.track(colour, depth, view, still_pose, cv::Mat(), live(truth(k)), view);
    ASSERT_TRUE(s.ok) << s.failure;
    EXPECT_EQ(still.lastPrediction().rotation, still_pose.rotation);
    still_pose = s.pose;
  }
  // A pose from elsewhere (a relocalization) starts again without a motion.
  const WorldToCamera external = synthetic::capPose(2.6, 24.3, 38.5);
  softwareIbr(scene, external, view, colour, depth);
  ASSERT_TRUE(tracker.track(colour, depth, view, external, cv::Mat(), live(truth(4)), view).ok);
  EXPECT_EQ(tracker.lastPrediction().rotation, external.rotation);
}

// ---- Relocalization on the synthetic scene (no GL: the keyframes' depth is the CPU z-buffer) ----

namespace {

// Keyframes of the bumpy surface (0.3 high, 2.6 away) on an arc, 8 degrees apart, under a
// coarse mesh: a flat square where the surface has its bumps, as a sparse mesh bridges the gaps
// between a temple's columns. Images show the true surface.
struct CoarseMeshScene {
  synthetic::Scene scene;
  CameraIntrinsics view;
  TexturedModel coarse;
  cv::Mat render(const WorldToCamera& pose) const {
    cv::Mat unused;
    return synthetic::renderMesh(scene.model.vertices, scene.model.triangles, scene.colour, pose, view, {1, 1, 1}, &unused);
  }
};

CoarseMeshScene coarseMeshScene() {
  CoarseMeshScene c;
  synthetic::HeightFieldOptions o;
  o.amplitude = 0.3f;
  o.render_images = false;
  c.scene = synthetic::makeHeightField(o);
  c.scene.colour = blotches;
  c.view = synthetic::heightFieldIntrinsics(o);
  c.coarse.vertices = {{-1, -1, 0}, {1, -1, 0}, {1, 1, 0}, {-1, 1, 0}};
  c.coarse.triangles = {{0, 1, 2}, {0, 2, 3}};
  for (int k = 0; k < 8; ++k) {
    Keyframe kf;
    kf.id = k;
    kf.intrinsics = c.view;
    kf.pose = synthetic::capPose(2.6, 25, 8.0 * k);
    kf.image = c.render(kf.pose);
    c.coarse.keyframes.push_back(kf);
  }
  return c;
}

}  // namespace

TEST(Relocalizer, PlacesKeyframeFeaturesWhereTheKeyframesAgreeNotOnACoarseMesh) {
  // Features lifted through the coarse mesh's depth are off the surface in a consistent way, and
  // so many of them pull a PnP pose towards the keyframe they came from (templeRing: 6.4 deg off
  // for a view 7.7 deg from its keyframe). Placed where neighbouring keyframes agree, they are not.
  const CoarseMeshScene c = coarseMeshScene();
  Relocalizer relocalizer{TrackingOptions{}};
  relocalizer.build(c.coarse);
  const Relocalizer::BuildStats& stats = relocalizer.buildStats();
  std::printf("coarse mesh: %zu keyframes; features triangulated %zu, at a confirmed mesh depth %zu, left out %zu\n",
              relocalizer.keyframeCount(), stats.triangulated, stats.mesh_confirmed, stats.unconfirmed);
  EXPECT_EQ(relocalizer.keyframeCount(), c.coarse.keyframes.size());
  EXPECT_GT(stats.triangulated, 4 * stats.mesh_confirmed);  // the flat square is off the bumps almost everywhere
  for (double azimuth : {4.0, 20.0, 36.0, 52.0}) {  // halfway between two keyframes
    const WorldToCamera truth = synthetic::capPose(2.6, 25, azimuth);
    const TrackingResult r = relocalizer.relocalize(greyOfBgr(c.render(truth)), c.view, cv::Mat());
    ASSERT_TRUE(r.ok) << "azimuth " << azimuth << ": " << r.failure;
    const double rotation = rotationErrorDeg(r.pose, truth), centre = (r.pose.cameraCentre() - truth.cameraCentre()).norm();
    std::printf("coarse mesh, view at azimuth %.0f: keyframe %d, %d inliers of %d matches, rms %.2f px; rotation error "
                "%.3f deg, centre %.4f\n", azimuth, r.keyframe, r.inliers, r.tracked, r.rms_px, rotation, centre);
    // Measured: 0.04-0.10 deg and 0.002-0.005; with every feature at the mesh's depth,
    // 0.33-0.63 deg and 0.015-0.030 (the keyframes are 4 deg away).
    EXPECT_LT(rotation, 0.2) << "azimuth " << azimuth;
    EXPECT_LT(centre, 0.01) << "azimuth " << azimuth;  // of 2.6
  }
}

TEST(Relocalizer, SpreadsTheLiveFeaturesOverTheImage) {
  // A strongly textured object in view (the object to diminish; eval's pasted box) must not take
  // the feature budget from the rest of the scene: on dino the box took ~200 of 1000 ORB features
  // and left the dinosaur a third of the matches it needed.
  const CoarseMeshScene c = coarseMeshScene();
  Relocalizer relocalizer{TrackingOptions{}};
  relocalizer.build(c.coarse);
  const WorldToCamera truth = synthetic::capPose(2.6, 25, 20);
  cv::Mat live = greyOfBgr(c.render(truth));
  const cv::Rect object(live.cols / 3, live.rows / 3, live.cols / 4, live.rows / 4);  // 1/16 of the frame
  cv::Mat noise = noiseImage(object.size(), 5);
  noise.copyTo(live(object));
  const TrackingResult r = relocalizer.relocalize(live, c.view, cv::Mat());
  const std::vector<cv::KeyPoint>& features = relocalizer.lastFeatures();
  ASSERT_FALSE(features.empty());
  size_t on_object = 0;
  for (const cv::KeyPoint& k : features) on_object += object.contains(cv::Point(int(k.pt.x), int(k.pt.y)));
  std::printf("live frame with a noise patch on 1/16 of it: %zu of %zu features on the patch; %s, %d inliers\n", on_object,
              features.size(), r.ok ? "relocalized" : r.failure, r.inliers);
  // The strongest 1000 of the whole image: 865 on the noise (measured). Dealt out over the 4 x 3
  // cells, the patch can have at most the share of the 4 cells it overlaps.
  EXPECT_LT(double(on_object), double(features.size()) / 3);
  ASSERT_TRUE(r.ok) << r.failure;
  EXPECT_LT(rotationErrorDeg(r.pose, truth), 0.3);
}

// ---- The real ViSP cube video ---------------------------------------------------------------

namespace {

class CubeTracking : public GpuTest {
 protected:
  void SetUp() override {
    const CubeModel& m = cubeModel();
    if (!m.why_not.empty()) GTEST_SKIP() << m.why_not;
    GpuTest::SetUp();
    std::printf("cube model: %zu keyframes, %zu vertices, %zu triangles, captured in %.1f s; capture trajectory vs "
                "its keyframes: RMS %.4f, worst %.3f deg / %.4f\n",
                m.model.keyframes.size(), m.model.vertices.size(), m.model.triangles.size(), m.build_seconds,
                m.alignment_residual, m.worst_keyframe_rotation_deg, m.worst_keyframe_centre);
  }
};

// The undistorted frames and the pinhole they are seen through.
struct UndistortedVideo {
  std::vector<cv::Mat> frames;
  CameraIntrinsics pinhole;
};

UndistortedVideo undistortedFrames(const CubeVideo& video) {
  const ImageUndistorter undistorter(video.intrinsics);
  UndistortedVideo out;
  out.pinhole = undistorter.outputIntrinsics();
  for (const cv::Mat& f : video.frames) {
    cv::Mat u;
    undistorter.undistort(f, u);
    out.frames.push_back(u);
  }
  return out;
}

struct SequenceRun {
  std::vector<WorldToCamera> poses;  // frame i's, for the frames before the first loss
  std::vector<TrackingResult> results;
  std::vector<double> track_ms, render_ms;
  std::vector<SynthesisTracker::StageTimes> stages;
  int corners_in_exclusion = 0;  // corners detected in the excluded region or its margin (must stay 0)
  int lost_at = -1;  // first frame the gate refused, -1 when none
  eval::TrajectoryError ate;
};

struct SequenceSettings {
  int ibr_width = 384, ibr_height = 288;    // the IBR view
  int live_width = 384, live_height = 288;  // live frames are resized to this
  cv::Rect occluder;                        // live pixels replaced by noise (in live coordinates)
  bool exclude_occluder = true;             // pass the occluder (at IBR scale) as `exclude`
};

// Tracks frames 0..79 by synthesis from `start`: the IBR is drawn at the last pose and the
// current frame is registered against it (frame 0 against the IBR at `start` itself).
SequenceRun trackSequence(const CubeModel& m, const UndistortedVideo& video, const WorldToCamera& start,
                          const SequenceSettings& s) {
  IbrRenderer renderer;
  renderer.setModel(m.model);
  renderer.setSettings(RenderSettings{});
  const CameraIntrinsics ibr_view = video.pinhole.resized(s.ibr_width, s.ibr_height);
  const CameraIntrinsics live_view = video.pinhole.resized(s.live_width, s.live_height);
  SynthesisTracker tracker{TrackingOptions{}};
  cv::Mat live, exclude;
  cv::Rect excluded_with_margin;  // where no corner may be found: the region grown by roi_margin_px
  if (!s.occluder.empty()) {
    exclude = cv::Mat::zeros(s.ibr_height, s.ibr_width, CV_8UC1);
    const double f = double(s.ibr_width) / s.live_width;
    const cv::Rect at_ibr(int(s.occluder.x * f), int(s.occluder.y * f), int(std::ceil(s.occluder.width * f)),
                          int(std::ceil(s.occluder.height * f)));
    exclude(at_ibr).setTo(255);
    const int margin = TrackingOptions{}.roi_margin_px;
    excluded_with_margin = cv::Rect(at_ibr.x - margin, at_ibr.y - margin, at_ibr.width + 2 * margin, at_ibr.height + 2 * margin);
  }
  const cv::Mat no_exclusion;
  IbrFrame ibr;
  SequenceRun run;
  WorldToCamera pose = start;
  std::vector<Eigen::Vector3d> estimated, reference;
  for (size_t i = 0; i < video.frames.size(); ++i) {
    if (live_view.width == video.pinhole.width) {
      video.frames[i].copyTo(live);
    } else {
      cv::resize(video.frames[i], live, cv::Size(s.live_width, s.live_height), 0, 0, cv::INTER_LINEAR);
    }
    if (!s.occluder.empty()) noiseImage(s.occluder.size(), 100 + i).copyTo(live(s.occluder));
    auto t0 = std::chrono::steady_clock::now();
    renderer.prefetch(pose, ibr_view);  // a no-op once the keyframes it needs are resident
    renderer.render(pose, ibr_view, ibr);
    auto t1 = std::chrono::steady_clock::now();
    const TrackingResult r = tracker.track(ibr.colour, ibr.depth, ibr_view, pose,
                                           s.exclude_occluder ? exclude : no_exclusion, live, live_view);
    auto t2 = std::chrono::steady_clock::now();
    run.render_ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
    run.track_ms.push_back(std::chrono::duration<double, std::milli>(t2 - t1).count());
    run.results.push_back(r);
    run.stages.push_back(tracker.lastTimes());
    if (s.exclude_occluder && !exclude.empty())
      for (const cv::Point2f& c : tracker.corners())
        if (excluded_with_margin.contains(cv::Point(int(std::lround(c.x)), int(std::lround(c.y))))) ++run.corners_in_exclusion;
    if (!r.ok) {
      run.lost_at = int(i);
      break;
    }
    pose = r.pose;
    run.poses.push_back(pose);
    estimated.push_back(pose.cameraCentre());
    reference.push_back(m.video.reference.at(int64_t(i)).cameraCentre());
  }
  run.ate = eval::absoluteTrajectoryError(estimated, reference);
  return run;
}

void printRun(const char* name, const SequenceRun& run) {
  std::vector<double> inliers, rms;
  for (const auto& r : run.results) {
    inliers.push_back(r.inliers);
    rms.push_back(r.rms_px);
  }
  const auto min_inliers = std::min_element(inliers.begin(), inliers.end());
  std::vector<double> prepare, corners, lk, pose;
  for (const auto& t : run.stages) {
    prepare.push_back(t.prepare_ms);
    corners.push_back(t.corners_ms);
    lk.push_back(t.lk_ms);
    pose.push_back(t.pose_ms);
  }
  std::printf("%s: %zu frames tracked%s, ATE %.4f (%.2f%% of the path %.3f, max %.4f), inliers median %.0f min %.0f, "
              "rms median %.2f px\n",
              name, run.poses.size(), run.lost_at >= 0 ? " (LOST)" : "", run.ate.ate_rmse, 100 * run.ate.relative,
              run.ate.path_length, run.ate.ate_max, median(inliers), min_inliers == inliers.end() ? 0.0 : *min_inliers,
              median(rms));
  std::printf("%s: median per frame: track %.2f ms (prepare %.2f, corners %.2f, LK %.2f, pose %.2f), IBR render %.2f ms\n",
              name, median(run.track_ms), median(prepare), median(corners), median(lk), median(pose),
              median(run.render_ms));
  if (run.lost_at >= 0)
    std::printf("%s: lost at frame %d: %s (corners %d tracked %d inliers %d ratio %.2f rms %.2f)\n", name, run.lost_at,
                run.results.back().failure, run.results.back().corners, run.results.back().tracked,
                run.results.back().inliers, run.results.back().inlier_ratio, run.results.back().rms_px);
}

// The relocalized pose of frame 0 (what the sequences start from).
WorldToCamera relocalizeFrame(const CubeModel& m, const UndistortedVideo& video, int frame) {
  Relocalizer relocalizer{TrackingOptions{}};
  relocalizer.build(m.model);
  const TrackingResult r = relocalizer.relocalize(video.frames[frame], video.pinhole, cv::Mat());
  EXPECT_TRUE(r.ok) << "frame " << frame << ": " << r.failure;
  return r.pose;
}

}  // namespace

TEST_F(CubeTracking, MeshDepthAgreesWithGlOnTheCapturedModel) {
  const CubeModel& m = cubeModel();
  IbrRenderer renderer;
  renderer.setModel(m.model);
  for (size_t k = 0; k < m.model.keyframes.size(); k += std::max<size_t>(1, m.model.keyframes.size() / 4)) {
    const Keyframe& kf = m.model.keyframes[k];
    const CameraIntrinsics pinhole = kf.intrinsics.withoutDistortion();
    const RenderedView gl = renderModelAtPose(renderer, kf.pose, pinhole, RenderSettings{});
    const DepthAgreement a = compareDepth(renderMeshDepth(m.model, kf.pose, pinhole), gl.depth);
    std::printf("mesh depth vs GL (cube keyframe %zu): %d px in both, %d in one, relative median %.2e p99 %.2e\n", k,
                a.both, a.only_one, a.median_relative, a.p99_relative);
    EXPECT_GT(a.both, pinhole.width * pinhole.height / 4);
    EXPECT_LE(a.only_one, a.both / 1000);  // rim pixels, where the two rasterisers' rules differ
    EXPECT_LT(a.median_relative, 1e-5);
    EXPECT_LT(a.p99_relative, 1e-4);
  }
}

TEST_F(CubeTracking, RelocalizesFramesAndRefusesUnrelatedContent) {
  const CubeModel& m = cubeModel();
  const UndistortedVideo video = undistortedFrames(m.video);
  Relocalizer relocalizer{TrackingOptions{}};
  const auto t0 = std::chrono::steady_clock::now();
  relocalizer.build(m.model);
  const double build_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(relocalizer.keyframeCount(), m.model.keyframes.size());
  std::printf("relocalizer: %zu keyframes in %.0f ms\n", relocalizer.keyframeCount(), build_ms);
  // Frames that became keyframes relocalize onto their own image (the keyframe pose exactly):
  // only the others say anything.
  std::set<int64_t> keyframe_frames;
  for (const Keyframe& kf : m.model.keyframes) keyframe_frames.insert(kf.timestamp_ns / kFrameIntervalNs);
  std::string listed;
  for (int64_t f : keyframe_frames) listed += " " + std::to_string(f);
  std::printf("keyframes at frames%s\n", listed.c_str());
  // COLMAP's reference carried into the model's frame by the keyframes (an independent check).
  std::vector<WorldToCamera> colmap_at_keyframes, keyframe_poses;
  for (const Keyframe& kf : m.model.keyframes) {
    colmap_at_keyframes.push_back(m.video.reference.at(kf.timestamp_ns / kFrameIntervalNs).inverse());
    keyframe_poses.push_back(kf.pose);
  }
  const eval::Similarity colmap_to_model = alignPoses(colmap_at_keyframes, keyframe_poses);
  int against_capture = 0, against_colmap = 0;
  for (int frame = 3; frame < 80; frame += 4) {
    if (keyframe_frames.count(frame)) continue;
    const auto t = std::chrono::steady_clock::now();
    const TrackingResult r = relocalizer.relocalize(video.frames[frame], video.pinhole, cv::Mat());
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count();
    ASSERT_TRUE(r.ok) << "frame " << frame << ": " << r.failure << " (inliers " << r.inliers << ")";
    ASSERT_GE(r.keyframe, 0);
    const WorldToCamera colmap = transformed(m.video.reference.at(frame).inverse(), colmap_to_model);
    const double colmap_rot = rotationErrorDeg(r.pose, colmap);
    const double colmap_centre = (r.pose.cameraCentre() - colmap.cameraCentre()).norm();
    std::printf("relocalized frame %2d: keyframe %2d, %3d inliers of %3d matches, rms %.2f px, %3.0f ms; vs COLMAP: "
                "rotation %.3f deg, centre %.4f", frame, r.keyframe, r.inliers, r.tracked, r.rms_px, ms, colmap_rot,
                colmap_centre);
    // Model units: the median depth of the first keyframe is 1, so 0.01 is 1% of the scene depth.
    EXPECT_LT(colmap_rot, 0.5) << "frame " << frame;
    EXPECT_LT(colmap_centre, 0.01) << "frame " << frame;
    ++against_colmap;
    const auto it = m.trajectory_in_model.find(frame);
    if (it == m.trajectory_in_model.end()) {
      std::printf("; not in the capture's trajectory\n");
      continue;
    }
    const double rot = rotationErrorDeg(r.pose, it->second);
    const double centre = (r.pose.cameraCentre() - it->second.cameraCentre()).norm();
    std::printf("; vs capture: rotation %.3f deg, centre %.4f\n", rot, centre);
    // The capture's trajectory predates its final adjustment: it is held to what it is worth,
    // its own worst disagreement with the adjusted keyframes, plus the bounds above.
    EXPECT_LT(rot, m.worst_keyframe_rotation_deg + 0.5) << "frame " << frame;
    EXPECT_LT(centre, m.worst_keyframe_centre + 0.01) << "frame " << frame;
    ++against_capture;
  }
  EXPECT_GE(against_capture, 8);
  EXPECT_GE(against_colmap, 12);

  // Unrelated content: another scene (ViSP mire-2: posters and a box, no table of comics) and noise.
  const cv::Mat mire = cv::imread(vispImage("mire-2/image.%04d.pgm", 250), cv::IMREAD_GRAYSCALE);
  if (!mire.empty()) {
    const TrackingResult r = relocalizer.relocalize(mire, video.pinhole.resized(mire.cols, mire.rows), cv::Mat());
    std::printf("mire-2 frame: %s (%d inliers of %d matches)\n", r.ok ? "ACCEPTED" : r.failure, r.inliers, r.tracked);
    EXPECT_FALSE(r.ok);
    EXPECT_STRNE(r.failure, "");
  }
  const TrackingResult noise = relocalizer.relocalize(noiseImage(video.frames[0].size(), 3), video.pinhole, cv::Mat());
  std::printf("noise frame: %s (%d inliers of %d matches)\n", noise.ok ? "ACCEPTED" : noise.failure, noise.inliers,
              noise.tracked);
  EXPECT_FALSE(noise.ok);
  EXPECT_STRNE(noise.failure, "");

  // Relocalization with the ROI excluded: a third of the frame masked out still relocalizes.
  cv::Mat exclude = cv::Mat::zeros(video.frames[30].size(), CV_8UC1);
  exclude(cv::Rect(130, 60, 130, 150)).setTo(255);
  const TrackingResult masked = relocalizer.relocalize(video.frames[30], video.pinhole, exclude);
  EXPECT_TRUE(masked.ok) << masked.failure;
}

// The points a relocalization matched, as a tracker's reference instead of the IBR's corners
// (DiminishOptions::track_matches_when_sparse: for models that cover too little of the frame):
// relocalized at frame 30, the next eight frames are tracked from frame 30 itself (rearm), and
// every pose agrees with COLMAP as the relocalizer's own do.
TEST_F(CubeTracking, TracksFromARelocalizationsMatches) {
  const CubeModel& m = cubeModel();
  const UndistortedVideo video = undistortedFrames(m.video);
  Relocalizer relocalizer{TrackingOptions{}};
  relocalizer.build(m.model);
  std::vector<WorldToCamera> colmap_at_keyframes, keyframe_poses;
  for (const Keyframe& kf : m.model.keyframes) {
    colmap_at_keyframes.push_back(m.video.reference.at(kf.timestamp_ns / kFrameIntervalNs).inverse());
    keyframe_poses.push_back(kf.pose);
  }
  const eval::Similarity colmap_to_model = alignPoses(colmap_at_keyframes, keyframe_poses);

  SynthesisTracker tracker{TrackingOptions{}};
  EXPECT_FALSE(tracker.rearm(WorldToCamera{})) << "nothing prepared yet";
  const TrackingResult found = relocalizer.relocalize(video.frames[30], video.pinhole, cv::Mat());
  ASSERT_TRUE(found.ok) << found.failure;
  std::vector<cv::Point2f> pixels;
  std::vector<cv::Point3f> points;
  relocalizer.matchesAt(found.pose, video.pinhole, 1.5, pixels, points);
  ASSERT_GE(points.size(), 30u);
  const cv::Size size(video.pinhole.width, video.pinhole.height);

  // Bad input: a frame not at the tracking size times an integer; fewer pixels than points.
  tracker.prepareFromPoints(video.frames[30](cv::Rect(0, 0, size.width - 1, size.height)), size, found.pose, pixels, points);
  EXPECT_FALSE(tracker.trackPrepared(video.frames[31], video.pinhole).ok);
  tracker.prepareFromPoints(video.frames[30], size, found.pose, std::vector<cv::Point2f>(pixels.begin(), pixels.end() - 1),
                            points);
  EXPECT_FALSE(tracker.trackPrepared(video.frames[31], video.pinhole).ok);
  EXPECT_FALSE(tracker.rearm(found.pose)) << "a failed reference is not tracked from again";

  tracker.prepareFromPoints(video.frames[30], size, found.pose, pixels, points);
  WorldToCamera pose = found.pose;
  int tracked = 0;
  for (int frame = 31; frame <= 38; ++frame) {
    if (frame > 31) {
      ASSERT_TRUE(tracker.rearm(pose));
    }
    const TrackingResult r = tracker.trackPrepared(video.frames[frame], video.pinhole);
    if (!r.ok) break;
    ++tracked;
    pose = r.pose;
    const WorldToCamera colmap = transformed(m.video.reference.at(frame).inverse(), colmap_to_model);
    const double rotation = rotationErrorDeg(r.pose, colmap), centre = (r.pose.cameraCentre() - colmap.cameraCentre()).norm();
    std::printf("frame %d from frame 30's %zu matches: %d tracked, %d inliers, rms %.2f px; vs COLMAP %.3f deg, centre %.4f\n",
                frame, points.size(), r.tracked, r.inliers, r.rms_px, rotation, centre);
    EXPECT_LT(rotation, 0.5) << "frame " << frame;
    EXPECT_LT(centre, 0.01) << "frame " << frame;
  }
  EXPECT_EQ(tracked, 8);
}

// Stored features (model format 4): a model written with its keyframes' features relocalizes from
// them exactly as from the images, without detecting or triangulating anything; features of
// another configuration are stale and recomputed.
TEST_F(CubeTracking, RelocalizesFromStoredFeaturesAsFromTheImages) {
  const CubeModel& m = cubeModel();
  const UndistortedVideo video = undistortedFrames(m.video);
  const TrackingOptions options;
  Relocalizer computed(options);
  computed.build(m.model);
  EXPECT_FALSE(computed.builtFromStoredFeatures());
  TexturedModel with_features = m.model;
  EXPECT_EQ(addRelocalizationFeatures(with_features, options), computed.keyframeCount());
  size_t stored = 0;
  for (const Keyframe& kf : with_features.keyframes) {
    if (kf.features.empty()) continue;
    ++stored;
    EXPECT_EQ(kf.features.kind, computed.featureKind());
    EXPECT_EQ(kf.features.pixels.size(), kf.features.points.size());
  }
  EXPECT_EQ(stored, computed.keyframeCount());
  // Through the model file: written, read back, used.
  const std::string path = testing::TempDir() + "/stored-features.t3dm";
  {
    ModelStore store = ModelStore::create(path, with_features.metadata, CreateOptions{true});
    for (const Keyframe& kf : with_features.keyframes) store.appendKeyframe(kf);
    store.writeGeometry(with_features.vertices, with_features.triangles);
  }
  TexturedModel loaded = ModelStore::open(path).load();
  for (Keyframe& kf : loaded.keyframes) kf.image.release();  // the stored features need no image
  Relocalizer from_store(options);
  from_store.build(loaded);
  EXPECT_TRUE(from_store.builtFromStoredFeatures());
  EXPECT_EQ(from_store.keyframeCount(), computed.keyframeCount());
  for (int frame : {5, 33, 61, 78}) {
    const TrackingResult a = computed.relocalize(video.frames[frame], video.pinhole, cv::Mat());
    const TrackingResult b = from_store.relocalize(video.frames[frame], video.pinhole, cv::Mat());
    ASSERT_TRUE(a.ok) << frame << ": " << a.failure;
    ASSERT_TRUE(b.ok) << frame << ": " << b.failure;
    EXPECT_LT(rotationErrorDeg(a.pose, b.pose), 0.05) << frame;
    EXPECT_LT((a.pose.cameraCentre() - b.pose.cameraCentre()).norm(), 1e-3) << frame;
  }
  // Another configuration: the stored features are not its kind, so they are computed again.
  TrackingOptions other = options;
  other.sift_features = 1500;
  Relocalizer stale(other);
  stale.build(with_features);
  EXPECT_FALSE(stale.builtFromStoredFeatures());
  EXPECT_GT(stale.keyframeCount(), 0u);
}

TEST_F(CubeTracking, TracksTheWholeSequenceBySynthesis) {
  const CubeModel& m = cubeModel();
  const UndistortedVideo video = undistortedFrames(m.video);
  const WorldToCamera start = relocalizeFrame(m, video, 0);
  const SequenceRun run = trackSequence(m, video, start, SequenceSettings{});
  printRun("cube 384x288", run);
  EXPECT_EQ(run.lost_at, -1) << "tracking was lost";
  ASSERT_EQ(run.poses.size(), video.frames.size());
  EXPECT_LT(run.ate.relative, 0.01);
  // For comparison, the capture's own trajectory (the frames it tracked) against the same reference.
  std::vector<Eigen::Vector3d> captured, reference;
  for (const TrackedPose& p : m.trajectory) {
    captured.push_back(p.pose.cameraCentre());
    reference.push_back(m.video.reference.at(p.frame_index).cameraCentre());
  }
  const eval::TrajectoryError capture_ate = eval::absoluteTrajectoryError(captured, reference);
  std::printf("capture's own trajectory: %zu frames, ATE %.4f (%.2f%% of the path %.3f)\n", captured.size(),
              capture_ate.ate_rmse, 100 * capture_ate.relative, capture_ate.path_length);

  // The same at 640x480 (frames upscaled, the IBR drawn at 640x480), and with a 768x576 live
  // frame tracked against a 384x288 IBR (an integer factor: tracked on a shrunk copy).
  SequenceSettings vga;
  vga.ibr_width = vga.live_width = 640;
  vga.ibr_height = vga.live_height = 480;
  const SequenceRun run_vga = trackSequence(m, video, start, vga);
  printRun("cube 640x480", run_vga);
  EXPECT_EQ(run_vga.lost_at, -1);
  EXPECT_LT(run_vga.ate.relative, 0.01);
  SequenceSettings doubled;
  doubled.live_width = 768;
  doubled.live_height = 576;
  const SequenceRun run_doubled = trackSequence(m, video, start, doubled);
  printRun("cube 768x576 live, 384x288 IBR", run_doubled);
  EXPECT_EQ(run_doubled.lost_at, -1);
  EXPECT_LT(run_doubled.ate.relative, 0.01);

  // The gate on real data: noise in place of a frame is refused, with a reason.
  IbrRenderer renderer;
  renderer.setModel(m.model);
  const RenderedView view = renderModelAtPose(renderer, run.poses[40], video.pinhole, RenderSettings{});
  cv::Mat bgra;
  cv::cvtColor(view.colour, bgra, cv::COLOR_BGR2BGRA);
  cv::Mat channels[4];
  cv::split(bgra, channels);
  channels[3] = view.coverage;
  cv::merge(channels, 4, bgra);
  SynthesisTracker tracker{TrackingOptions{}};
  const TrackingResult noise = tracker.track(bgra, view.depth, video.pinhole, run.poses[40], cv::Mat(),
                                             noiseImage(video.frames[41].size(), 11), video.pinhole);
  std::printf("cube noise frame: %s (corners %d tracked %d inliers %d)\n", noise.ok ? "ACCEPTED" : noise.failure,
              noise.corners, noise.tracked, noise.inliers);
  EXPECT_FALSE(noise.ok);
  EXPECT_STRNE(noise.failure, "");
  const TrackingResult real = tracker.track(bgra, view.depth, video.pinhole, run.poses[40], cv::Mat(),
                                            video.frames[41], video.pinhole);
  EXPECT_TRUE(real.ok) << real.failure;
}

TEST_F(CubeTracking, TracksPastAnOccluderExcludedAsTheRoi) {
  const CubeModel& m = cubeModel();
  const UndistortedVideo video = undistortedFrames(m.video);
  const WorldToCamera start = relocalizeFrame(m, video, 0);
  // A block of noise over the middle of the frame (about 1/6 of it, the cube's side of the table),
  // standing for an object that was not there at pre-observation.
  SequenceSettings occluded;
  occluded.occluder = cv::Rect(140, 70, 140, 110);
  const SequenceRun run = trackSequence(m, video, start, occluded);
  printRun("cube occluded, excluded", run);
  EXPECT_EQ(run.lost_at, -1) << "tracking was lost";
  EXPECT_LT(run.ate.relative, 0.015);
  EXPECT_EQ(run.corners_in_exclusion, 0) << "corners were detected inside the excluded region";
  // Without the exclusion the corners under the occluder fail LK or RANSAC (the paper's
  // fallback): printed for comparison, not required.
  occluded.exclude_occluder = false;
  printRun("cube occluded, not excluded", trackSequence(m, video, start, occluded));
}
