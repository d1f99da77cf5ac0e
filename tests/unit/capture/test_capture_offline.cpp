// Offline build from posed images (issue 3): templeRing from 2/3 of its views, checked on the
// held-out third by matching; dino (little texture) is reported.
#include <cstdio>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "algo/capture/offline_build.h"
#include "hal/camera/datasets/readers.h"
#include "tests/unit/capture/capture_test_data.h"

using namespace diminish;

namespace {

struct Split {
  std::vector<PosedImage> training, held_out;
};

// Every third view (index % 3 == 2) is held out.
bool loadSplit(const std::string& folder, Split& split) {
  const auto dataset = hal::readMiddlebury(folder);
  if (!dataset) return false;
  for (size_t i = 0; i < dataset->views.size(); ++i) {
    PosedImage view;
    view.image = cv::imread(dataset->views[i].image_path.string(), cv::IMREAD_COLOR);
    view.intrinsics = *dataset->intrinsicsOf(i);
    view.pose = *dataset->views[i].ground_truth;
    view.name = dataset->views[i].name;
    (i % 3 == 2 ? split.held_out : split.training).push_back(std::move(view));
  }
  return true;
}

double median(std::vector<double> v) {
  if (v.empty()) return 1e9;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

struct HeldOut {
  double median_px = 0;
  size_t found = 0;
};

HeldOut evaluate(const OfflineResult& built, const Split& split) {
  std::vector<double> all;
  for (const auto& view : split.held_out) {
    const auto e = heldOutReprojectionErrors(built, split.training, view, OfflineOptions{});
    all.insert(all.end(), e.begin(), e.end());
  }
  return {median(all), all.size()};
}

}  // namespace

TEST(CaptureOffline, TempleRingHeldOutViews) {
  Split split;
  if (!loadSplit(test::sharedData("templeRing"), split)) GTEST_SKIP() << "templeRing not in the shared data";
  ASSERT_EQ(split.training.size() + split.held_out.size(), 47u);
  const OfflineResult built = buildFromPosedImages(split.training, CaptureOptions{});
  ASSERT_TRUE(built.message.empty()) << built.message;
  const HeldOut held = evaluate(built, split);
  std::printf("templeRing: %zu views, %zu vertices, %zu triangles, %zu matches, BA RMS %.3f -> %.3f px, "
              "held-out median %.3f px over %zu points\n",
              built.model.keyframes.size(), built.model.vertices.size(), built.model.triangles.size(), built.matches,
              built.bundle.rms_before_px, built.bundle.rms_after_px, held.median_px, held.found);
  EXPECT_EQ(built.model.keyframes.size(), split.training.size());
  EXPECT_GT(built.model.vertices.size(), 1000u);
  EXPECT_GT(built.model.triangles.size(), 1000u);
  EXPECT_GT(held.found, 500u);
  EXPECT_LT(held.median_px, 1.5);
  EXPECT_EQ(built.model.fans.size(), built.model.vertices.size());
}

TEST(CaptureOffline, DinoIsReported) {
  Split split;
  if (!loadSplit(test::sharedData("dino"), split)) GTEST_SKIP() << "dino not in the shared data";
  const OfflineResult built = buildFromPosedImages(split.training, CaptureOptions{});
  const HeldOut held = evaluate(built, split);
  std::printf("dino: %zu views, %zu vertices, %zu triangles, held-out median %.3f px over %zu points (%s)\n",
              built.model.keyframes.size(), built.model.vertices.size(), built.model.triangles.size(), held.median_px,
              held.found, built.message.c_str());
  // Little texture: fewer points, but those found must still be where the calibration says.
  if (held.found >= 20) {
    EXPECT_LT(held.median_px, 2.0);
  }
}

TEST(CaptureOffline, RefusesTooFewViews) {
  const OfflineResult built = buildFromPosedImages({}, CaptureOptions{});
  EXPECT_NE(built.message.find("at least 2"), std::string::npos);
}
