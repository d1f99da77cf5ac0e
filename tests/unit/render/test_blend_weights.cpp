// Equations (1)-(4) against hand-computed values, and the per-fan top-k selection.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <set>

#include "algo/render/blend_weights.h"
#include "algo/render/fan_camera_selector.h"
#include "algo/render/synthetic_model.h"

using namespace diminish;

namespace {

const float kHalfSqrt2 = std::sqrt(2.0f) / 2;

SelectorCamera camera(const WorldToCamera& pose, int size = 200, double focal = 200) {
  return {pose, CameraIntrinsics::pinhole(size, size, focal, focal, (size - 1) / 2.0, (size - 1) / 2.0)};
}

}  // namespace

TEST(BlendWeights, EquationsMatchHandComputedValues) {
  const Eigen::Vector3f p(0, 0, 0), t_i(0, 0, 2), t_cur(0, 1, 1);
  // (1): cos 45 degrees between (0,0,1) and (0,1,1)/sqrt2.
  EXPECT_NEAR(angularWeight(p, t_i, t_cur), kHalfSqrt2, 1e-6);
  // (2): 1 - (2 - sqrt2) / 2 = sqrt2 / 2.
  EXPECT_NEAR(resolutionWeight(p, t_i, t_cur), kHalfSqrt2, 1e-6);
  // A closer camera scores above 1, a farther one below: 1 - (1 - 2)/1 = 2, 1 - (4 - 1)/4 = 0.25.
  EXPECT_NEAR(resolutionWeight(p, Eigen::Vector3f(0, 0, 1), Eigen::Vector3f(0, 0, 2)), 2.0f, 1e-6);
  EXPECT_NEAR(resolutionWeight(p, Eigen::Vector3f(0, 0, 4), Eigen::Vector3f(0, 1, 0)), 0.25f, 1e-6);
  // (3): axes at 45 degrees; opposite axes fall to v_min; equal axes cap at 1.
  const Eigen::Vector3f down(0, 0, -1), slanted = Eigen::Vector3f(0, -1, -1).normalized();
  EXPECT_NEAR(fieldOfViewWeight(down, slanted, 0.1f), kHalfSqrt2, 1e-6);
  EXPECT_NEAR(fieldOfViewWeight(down, -down, 0.1f), 0.1f, 1e-6);
  EXPECT_NEAR(fieldOfViewWeight(down, down, 0.1f), 1.0f, 1e-6);
  // (4): (1 * 0.7071 + 0.5 * 0.7071) * 2 * 0.7071 = 1.5.
  BlendWeightParams params;
  params.alpha = 1.0f, params.beta = 0.5f, params.gamma = 2.0f, params.v_min = 0.1f;
  EXPECT_NEAR(combinedWeight(kHalfSqrt2, kHalfSqrt2, kHalfSqrt2, params), 1.5f, 1e-5);
  const WeightCamera cam_i{t_i, down}, cam_cur{t_cur, slanted};
  EXPECT_NEAR(blendWeight(p, cam_i, cam_cur, params), 1.5f, 1e-5);
}

TEST(BlendWeights, UseCameraCentresNotWorldToCameraTranslations) {
  const WorldToCamera pose = synthetic::lookAt({1.0, -2.0, 3.0}, {0.2, 0.1, 0.0});
  const WeightCamera w = WeightCamera::fromPose(pose);
  EXPECT_LT((w.centre - Eigen::Vector3f(1, -2, 3)).norm(), 1e-5);
  EXPECT_LT((w.axis - Eigen::Vector3f(-0.8f, 2.1f, -3.0f).normalized()).norm(), 1e-5);
  // The translation of this world-to-camera pose is nowhere near the centre.
  EXPECT_GT((pose.translation.cast<float>() - w.centre).norm(), 1.0f);

  // A wide-angle current camera aimed well past the vertices at the origin. Camera 1 is it rolled
  // half a turn about its optical axis: the same centre and axis, the best camera there is.
  // Camera 0 is it carried 45 degrees around the world z axis: its world-to-camera translation
  // equals the current one. Weighing translations instead of centres therefore picks camera 0
  // (checked below), so this test fails if the selector used them.
  const Eigen::Vector3d eye(0.6, 0.0, 2.0);
  const WorldToCamera current = synthetic::lookAt(eye, {-2.0, 0.8, 0.0});
  const Eigen::Matrix3d roll = Eigen::Vector3d(-1, -1, 1).asDiagonal();
  const Eigen::Matrix3d orbit = Eigen::AngleAxisd(M_PI / 4, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const WorldToCamera near_pose = WorldToCamera::fromRt(roll * current.rotation, -roll * current.rotation * eye);
  const WorldToCamera far_pose =
      WorldToCamera::fromRt(current.rotation * orbit.transpose(), -current.rotation * orbit.transpose() * (orbit * eye));
  ASSERT_LT((far_pose.translation - current.translation).norm(), 1e-9);
  ASSERT_LT((near_pose.cameraCentre() - eye).norm(), 1e-9);
  const std::vector<Eigen::Vector3f> vertices = {{0, 0, 0}, {0.1f, 0, 0}, {0, 0.1f, 0}};
  const std::vector<Triangle> triangles = {{0, 1, 2}};
  FanCameraSelector selector(vertices, buildTriangleFans(triangles, 3),
                             {camera(far_pose, 200, 50), camera(near_pose, 200, 50)});
  FanCameraTable table;
  SelectionConfig config;
  config.k = 1;
  selector.select(current, camera(current, 200, 50).intrinsics, config, nullptr, table);
  for (int f = 0; f < 3; ++f) EXPECT_EQ(table.cameraAt(f, 0), 1) << "fan " << f;

  const auto as_translation = [](const WorldToCamera& pose) {
    return WeightCamera{pose.translation.cast<float>(), pose.opticalAxis().cast<float>()};
  };
  const BlendWeightParams params;
  const Eigen::Vector3f p = vertices[0];
  EXPECT_GT(blendWeight(p, as_translation(far_pose), as_translation(current), params),
            blendWeight(p, as_translation(near_pose), as_translation(current), params))
      << "the scenario no longer tells centres from translations";
  EXPECT_GT(blendWeight(p, WeightCamera::fromPose(near_pose), WeightCamera::fromPose(current), params),
            blendWeight(p, WeightCamera::fromPose(far_pose), WeightCamera::fromPose(current), params));
}

TEST(BlendWeights, RelativeWeightsFavourTheCurrentPlaceShareTiesAndFadeAtTheCutOff) {
  const BlendWeightParams params;  // alpha = beta = gamma = 1: a camera at the current place weighs 2
  float out[3];
  // Shortfalls 1e-4 (the floor: a camera at the current place), 0.02, 0.03; the best left out 0.05:
  // (1 - 0.002) / 1e-4 = 9980, (1 - 0.4) / 0.02 = 30, (1 - 0.6) / 0.03 = 13.3.
  const float ring[3] = {2.0f, 1.96f, 1.94f};
  relativeBlendWeights(ring, 3, 1.9f, params, out);
  EXPECT_NEAR(out[0], 9980.0f / (9980.0f + 30.0f + 40.0f / 3), 1e-5);
  EXPECT_GT(out[0], 0.99f);
  EXPECT_NEAR(out[1] / out[2], 30.0f / (40.0f / 3), 1e-3);
  // The paper's weights for the same cameras are nearly flat.
  BlendWeightParams paper = params;
  paper.weighting = Weighting::Paper;
  fanBlendWeights(ring, 3, 1.9f, paper, out);
  EXPECT_NEAR(out[0], 2.0f / 5.9f, 1e-6);
  // Equally good cameras share equally.
  const float pair[2] = {1.96f, 1.96f};
  relativeBlendWeights(pair, 2, 1.9f, params, out);
  EXPECT_FLOAT_EQ(out[0], 0.5f);
  EXPECT_FLOAT_EQ(out[1], 0.5f);
  // A camera whose weight falls to the best one left out fades to zero (no jump when they swap).
  const float fading[2] = {1.96f, 1.9001f};
  relativeBlendWeights(fading, 2, 1.9f, params, out);
  EXPECT_LT(out[1], 1e-3f);  // (1 - 0.04995 / 0.05) / 0.05 = 0.02 against 30
  const float tied[2] = {1.96f, 1.9f};
  relativeBlendWeights(tied, 2, 1.9f, params, out);
  EXPECT_EQ(out[1], 0.0f);
  EXPECT_FLOAT_EQ(out[0], 1.0f);
  // No camera left out: 1 / shortfall, 50 : 33.3.
  const float two[2] = {1.96f, 1.94f};
  relativeBlendWeights(two, 2, 0.0f, params, out);
  EXPECT_NEAR(out[0], 0.6f, 1e-4);
  EXPECT_NEAR(out[1], 0.4f, 1e-4);
  // Every chosen camera ties with the one left out: the paper's renormalised weights.
  const float all_tied[2] = {1.9f, 1.9f};
  relativeBlendWeights(all_tied, 2, 1.9f, params, out);
  EXPECT_FLOAT_EQ(out[0], 0.5f);
  // gamma scales every weight (4) and the best possible alike: it changes nothing.
  BlendWeightParams scaled = params;
  scaled.gamma = 3.0f;
  const float ring3[3] = {6.0f, 5.88f, 5.82f};
  float again[3];
  relativeBlendWeights(ring, 3, 1.9f, params, out);
  relativeBlendWeights(ring3, 3, 5.7f, scaled, again);
  for (int j = 0; j < 3; ++j) EXPECT_NEAR(again[j], out[j], 1e-4);
}

TEST(FanCameraSelector, TopKRenormalisedAndBlindCamerasGetZero) {
  // One triangle on z = 0 near the origin, cameras above it.
  const std::vector<Eigen::Vector3f> vertices = {{-0.2f, -0.2f, 0}, {0.2f, -0.2f, 0}, {0, 0.25f, 0}};
  const std::vector<Triangle> triangles = {{0, 1, 2}};
  const WorldToCamera current = synthetic::lookAt({0.1, 0.0, 2.0}, {0, 0, 0});
  std::vector<SelectorCamera> cameras = {
      camera(synthetic::lookAt({0.0, 0.0, 2.0}, {0, 0, 4.0})),   // 0: looks away: behind it
      camera(synthetic::lookAt({0.3, 0.1, 2.1}, {0, 0, 0})),     // 1: sees all
      camera(synthetic::lookAt({-0.5, 0.2, 1.9}, {0, 0, 0})),    // 2: sees all
      camera(synthetic::lookAt({0.0, 0.0, 2.0}, {3.0, 0, 0}), 100),  // 3: looks past them: outside its image
      camera(synthetic::lookAt({1.5, -1.0, 1.2}, {0, 0, 0})),    // 4: sees all, weaker
  };
  FanCameraSelector selector(vertices, buildTriangleFans(triangles, 3), cameras);
  FanCameraTable table;
  SelectionConfig config;
  config.k = 2;
  config.exhaustive = true;
  const WeightCamera cur = WeightCamera::fromPose(current);
  // The paper's weighting renormalises (4) over the chosen two; the relative one measures them
  // against the best camera left out (the third of the three that see the fan).
  for (Weighting weighting : {Weighting::Paper, Weighting::Relative}) {
    config.weights.weighting = weighting;
    selector.select(current, cameras[1].intrinsics, config, nullptr, table);
    for (int f = 0; f < 3; ++f) {
      SCOPED_TRACE(weightingName(weighting) + " weights, fan " + std::to_string(f));
      std::vector<std::pair<float, int>> expected;
      for (int i : {1, 2, 4})
        expected.emplace_back(blendWeight(vertices[f], WeightCamera::fromPose(cameras[i].pose), cur, config.weights), i);
      std::sort(expected.rbegin(), expected.rend());
      const float top[2] = {expected[0].first, expected[1].first};
      float blend[2];
      relativeBlendWeights(top, 2, expected[2].first, config.weights, blend);
      for (int j = 0; j < 2; ++j) {
        EXPECT_EQ(table.cameraAt(f, j), expected[j].second) << "slot " << j;
        const float want = weighting == Weighting::Paper ? top[j] / (top[0] + top[1]) : blend[j];
        EXPECT_NEAR(table.weightAt(f, j), want, 1e-5) << "slot " << j;
      }
      EXPECT_NEAR(table.weightAt(f, 0) + table.weightAt(f, 1), 1.0f, 1e-6);
    }
  }
  config.weights.weighting = Weighting::Paper;
  // Cameras the selection may not use (not resident) drop out; the rest renormalise; they are
  // reported as wanted.
  std::vector<uint8_t> usable = {1, 0, 1, 1, 1};
  selector.select(current, cameras[1].intrinsics, config, &usable, table);
  for (int f = 0; f < 3; ++f) {
    for (int j = 0; j < 2; ++j) EXPECT_NE(table.cameraAt(f, j), 1);
    EXPECT_NEAR(table.weightAt(f, 0) + table.weightAt(f, 1), 1.0f, 1e-6);
  }
  EXPECT_GT(selector.stats().needed_missing, 0);
  EXPECT_EQ(selector.wanted().front(), 1);
  // An occluded vertex (visibility test) gets weight zero from that camera; a fan with a single
  // camera left gives it all the weight.
  selector.setOccludedVertices(2, {1, 0, 0});
  selector.setOccludedVertices(4, {1, 0, 0});
  usable = {1, 1, 1, 1, 1};
  selector.select(current, cameras[1].intrinsics, config, &usable, table);
  EXPECT_EQ(table.cameraAt(0, 0), 1);
  EXPECT_FLOAT_EQ(table.weightAt(0, 0), 1.0f);
  EXPECT_EQ(table.cameraAt(0, 1), -1);
  EXPECT_EQ(table.weightAt(0, 1), 0.0f);
  EXPECT_NE(table.cameraAt(1, 1), -1);
}

TEST(FanCameraSelector, RejectsBadInput) {
  const std::vector<Eigen::Vector3f> vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  const std::vector<Triangle> triangles = {{0, 1, 2}};
  EXPECT_THROW(FanCameraSelector(vertices, {}, {}), std::invalid_argument);
  FanCameraSelector selector(vertices, buildTriangleFans(triangles, 3), {camera(synthetic::lookAt({0, 0, 2}, {0, 0, 0}))});
  FanCameraTable table;
  SelectionConfig config;
  config.k = 4;
  EXPECT_THROW(selector.select(WorldToCamera{}, camera(WorldToCamera{}).intrinsics, config, nullptr, table), std::invalid_argument);
  EXPECT_THROW(selector.setOccludedVertices(0, {1}), std::invalid_argument);
}

// The tree search picks the exhaustive search's top-k set (at least 99.9% of the fans in view:
// float rounding may swap near-ties), for M = 100, 423 and 2000 cameras on a cap over a 400-fan
// surface, views all over the cap, and it weighs far fewer cameras.
TEST(FanCameraSelector, TreeSearchMatchesExhaustiveTopK) {
  for (int m : {100, 423, 2000}) {
    synthetic::HeightFieldOptions options;
    options.cameras = m;
    options.render_images = false;
    options.seed = 7;
    const synthetic::Scene scene = synthetic::makeHeightField(options);
    std::vector<SelectorCamera> cameras;
    for (const Keyframe& kf : scene.model.keyframes) cameras.push_back({kf.pose, kf.intrinsics});
    FanCameraSelector selector(scene.model.vertices, scene.model.fans, cameras);
    const CameraIntrinsics view = synthetic::heightFieldIntrinsics(options);
    int fans = 0, exact = 0;
    double weighed = 0;
    for (int v = 0; v < 24; ++v) {
      const WorldToCamera pose = synthetic::capPose(1.8 + 0.1 * (v % 8), 5.0 + 1.5 * v, 15.0 * v);
      FanCameraTable culled, full;
      SelectionConfig config;
      config.k = 3;
      selector.select(pose, view, config, nullptr, culled);
      weighed += selector.stats().weights_per_fan;
      config.exhaustive = true;
      selector.select(pose, view, config, nullptr, full);
      for (int f = 0; f < culled.fans; ++f) {
        std::set<int> a, b;
        for (int j = 0; j < 3; ++j) {
          if (culled.cameraAt(f, j) >= 0) a.insert(culled.cameraAt(f, j));
          if (full.cameraAt(f, j) >= 0) b.insert(full.cameraAt(f, j));
        }
        if (b.empty()) continue;  // fan out of view
        ++fans;
        exact += a == b;
      }
    }
    ASSERT_GT(fans, 1000);
    EXPECT_GE(static_cast<double>(exact) / fans, 0.999) << "M = " << m << ": " << exact << " of " << fans;
    if (m >= 423) EXPECT_LT(weighed / 24, (m >= 2000 ? 0.2 : 0.4) * m) << "M = " << m << ": cameras weighed per fan";
  }
}

// The renderer's live setting: a search budget of N/8 fans per frame, along a smooth path (about
// 1 cm and 0.3 degrees per frame). The set of k cameras must be the exhaustive one for >= 99% of
// the fans in view, at M = 423 and 2000.
TEST(FanCameraSelector, BudgetedSearchAlongAPathIsExactForNearlyAllFans) {
  for (int m : {423, 2000}) {
    synthetic::HeightFieldOptions options;
    options.cameras = m;
    options.render_images = false;
    options.seed = 3;
    const synthetic::Scene scene = synthetic::makeHeightField(options);
    std::vector<SelectorCamera> cameras;
    for (const Keyframe& kf : scene.model.keyframes) cameras.push_back({kf.pose, kf.intrinsics});
    FanCameraSelector live(scene.model.vertices, scene.model.fans, cameras);
    FanCameraSelector exhaustive(scene.model.vertices, scene.model.fans, cameras);
    const CameraIntrinsics view = synthetic::heightFieldIntrinsics(options);
    SelectionConfig budgeted, full;
    budgeted.search_budget = live.fanCount() / 8;
    full.exhaustive = true;
    int fans = 0, exact = 0;
    for (int frame = 0; frame < 120; ++frame) {
      const WorldToCamera pose = synthetic::capPose(2.2 + 0.2 * std::sin(frame * 0.02), 20 + 10 * std::sin(frame * 0.013), frame * 0.5);
      FanCameraTable a, b;
      live.select(pose, view, budgeted, nullptr, a);
      if (frame < 10 || frame % 5) continue;  // let the lists settle; compare every 5th frame
      exhaustive.select(pose, view, full, nullptr, b);
      const CameraSetAgreement agreement = compareCameraSets(a, b);
      fans += agreement.fans;
      exact += agreement.same;
    }
    ASSERT_GT(fans, 5000);
    EXPECT_GE(static_cast<double>(exact) / fans, 0.99) << "M = " << m << ": " << exact << " of " << fans;
  }
}
