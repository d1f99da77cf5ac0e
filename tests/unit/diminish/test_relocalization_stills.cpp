// Relocalization from scratch far from the keyframes, on the Middlebury stills (templeRing: a
// plaster temple; dino: an untextured ceramic dinosaur; both on black, 640x480, calibrated views on
// a ring). Per set, blocks of 6 consecutive views are held out, the model is built offline from all
// the other views (buildFromPosedImages with the configuration's capture defaults, in the
// calibration's frame), and every held-out view is relocalized with no prior; the middle views of a
// block are three ring steps from the nearest keyframe. Each accepted pose is compared with the
// calibration: none may be wrong (the gate refuses rather than accepts a bad pose).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "algo/capture/offline_build.h"
#include "algo/diminish/mesh_depth.h"
#include "algo/diminish/relocalizer.h"
#include "config/settings.h"
#include "hal/camera/datasets/readers.h"
#include "tests/unit/support/shared_data.h"

using namespace diminish;
using diminish::test::sharedData;

namespace {

double rotationErrorDeg(const WorldToCamera& a, const WorldToCamera& b) {
  return rotationAngleBetween(a.rotation, b.rotation) * 180.0 / M_PI;
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, size_t(p * double(v.size() - 1) + 0.5))];
}

// Accepted poses must be this close to the calibration (the bounds).
constexpr double kMaxRotationDeg = 1.0;
constexpr double kMaxCentreFraction = 0.02;  // of the median scene depth in the true view

struct SetResult {
  int attempts = 0, accepted = 0, wrong = 0;
  std::vector<double> ms, rotation_deg, centre_fraction;  // per attempt / per accepted pose
};

// Holds out each block [begin, begin + 6), builds from the rest, relocalizes the block's views.
SetResult runSet(const std::string& name, const std::string& par, const std::vector<int>& blocks,
                 const TrackingOptions& options) {
  SetResult out;
  const auto dataset = hal::readMiddlebury(sharedData(par));
  if (!dataset) {
    out.attempts = -1;
    return out;
  }
  const Settings config = loadSettings("");
  std::vector<cv::Mat> images;
  for (const auto& v : dataset->views) images.push_back(cv::imread(v.image_path.string(), cv::IMREAD_COLOR));
  std::printf("%s: %zu views; block | view | result | inliers/matches | rms px | rot deg | centre/depth | ms\n",
              name.c_str(), images.size());
  for (int begin : blocks) {
    const int end = begin + 6;
    std::vector<PosedImage> training;
    for (int i = 0; i < int(images.size()); ++i) {
      if (i >= begin && i < end) continue;
      EXPECT_FALSE(images[size_t(i)].empty()) << dataset->views[size_t(i)].image_path;
      training.push_back({images[size_t(i)], *dataset->intrinsicsOf(size_t(i)), *dataset->views[size_t(i)].ground_truth, 0,
                          dataset->views[size_t(i)].name});
    }
    const auto b0 = std::chrono::steady_clock::now();
    const OfflineResult built = buildFromPosedImages(training, config.capture);
    EXPECT_TRUE(built.message.empty()) << built.message;
    if (!built.message.empty()) continue;
    Relocalizer relocalizer(options);
    const auto b1 = std::chrono::steady_clock::now();
    relocalizer.build(built.model);
    const auto b2 = std::chrono::steady_clock::now();
    std::printf("%s block %d-%d: offline build %.1f s (%zu vertices), relocalizer build %.1f s (%zu keyframes, %zu "
                "triangulated, %zu at mesh depth)\n",
                name.c_str(), begin, end - 1, std::chrono::duration<double>(b1 - b0).count(), built.model.vertices.size(),
                std::chrono::duration<double>(b2 - b1).count(), relocalizer.keyframeCount(),
                relocalizer.buildStats().triangulated, relocalizer.buildStats().mesh_confirmed);
    int block_accepted = 0;
    std::vector<double> block_ms;
    for (int i = begin; i < end; ++i) {
      const WorldToCamera& truth = *dataset->views[size_t(i)].ground_truth;
      const CameraIntrinsics& view = *dataset->intrinsicsOf(size_t(i));
      cv::Mat grey;
      cv::cvtColor(images[size_t(i)], grey, cv::COLOR_BGR2GRAY);
      // The median depth of the model's vertices in the true view: the scale of the centre error.
      std::vector<double> depths;
      for (const auto& v : built.model.vertices) {
        const double z = truth.apply(v.cast<double>()).z();
        if (z > 0) depths.push_back(z);
      }
      const double depth = percentile(depths, 0.5);
      const auto t = std::chrono::steady_clock::now();
      const TrackingResult r = relocalizer.relocalize(grey, view, cv::Mat());
      const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count();
      ++out.attempts;
      out.ms.push_back(ms);
      block_ms.push_back(ms);
      const double rot = rotationErrorDeg(r.pose, truth);
      const double centre = (r.pose.cameraCentre() - truth.cameraCentre()).norm() / depth;
      const bool right = rot <= kMaxRotationDeg && centre <= kMaxCentreFraction;
      if (r.ok) {
        ++out.accepted;
        ++block_accepted;
        out.rotation_deg.push_back(rot);
        out.centre_fraction.push_back(centre);
        if (!right) ++out.wrong;
      }
      std::printf("%s %2d-%2d | %2d | %-36s | %4d/%4d | %.2f | %7.3f | %.4f | %4.0f\n", name.c_str(), begin, end - 1, i,
                  r.ok ? (right ? "ok" : "ACCEPTED WRONG") : r.failure, r.inliers, r.tracked, r.rms_px, rot, centre, ms);
      EXPECT_FALSE(r.ok && !right) << name << " view " << i << ": accepted a wrong pose (" << rot << " deg, " << centre
                                   << " of the depth)";
    }
    std::printf("%s block %d-%d: %d of 6 relocalized, median %.0f ms\n", name.c_str(), begin, end - 1, block_accepted,
                percentile(block_ms, 0.5));
  }
  std::printf("%s: %d of %d relocalized (%.0f%%), %d wrong accepted; rotation error median %.3f max %.3f deg; centre "
              "median %.4f max %.4f of the depth; %.0f ms median, %.0f ms p95 per attempt\n",
              name.c_str(), out.accepted, out.attempts, out.attempts > 0 ? 100.0 * out.accepted / out.attempts : 0.0,
              out.wrong, percentile(out.rotation_deg, 0.5), percentile(out.rotation_deg, 1), percentile(out.centre_fraction, 0.5),
              percentile(out.centre_fraction, 1), percentile(out.ms, 0.5), percentile(out.ms, 0.95));
  return out;
}

const std::vector<int> kBlocks = {4, 20, 36};  // views 4-9, 20-25, 36-41 (0-based)

// The defaults, or for measuring a variant against them, overrides from the environment:
// RV_FEATURE=orb, RV_RETRIEVAL=thumb, RV_GUIDED=0, RV_SIFT / RV_ORB (features per image),
// RV_CONTRAST, RV_CAND, RV_NEIGH, RV_RADIUS, RV_MESH=0, RV_RIM, RV_FINAL (TrackingOptions).
TrackingOptions variant() {
  TrackingOptions o;
  const auto env = [](const char* n) { const char* v = std::getenv(n); return v ? std::string(v) : std::string(); };
  if (env("RV_FEATURE") == "orb") o.relocalization_feature = TrackingOptions::Feature::Orb;
  if (env("RV_RETRIEVAL") == "thumb") o.retrieval = TrackingOptions::Retrieval::Thumbnails;
  if (env("RV_GUIDED") == "0") o.relocalization_guided_search = false;
  if (!env("RV_SIFT").empty()) o.sift_features = std::stoi(env("RV_SIFT"));
  if (!env("RV_ORB").empty()) o.orb_features = std::stoi(env("RV_ORB"));
  if (!env("RV_CONTRAST").empty()) o.sift_contrast_threshold = std::stod(env("RV_CONTRAST"));
  if (!env("RV_CAND").empty()) o.retrieval_candidates = std::stoi(env("RV_CAND"));
  if (!env("RV_NEIGH").empty()) o.relocalization_neighbours = std::stoi(env("RV_NEIGH"));
  if (!env("RV_RADIUS").empty()) o.relocalization_guided_radius_px = std::stod(env("RV_RADIUS"));
  if (env("RV_MESH") == "0") o.relocalization_mesh_depth_points = false;
  if (!env("RV_RIM").empty()) o.relocalization_rim_margin = std::stod(env("RV_RIM"));
  if (!env("RV_FINAL").empty()) o.relocalization_final_px = std::stod(env("RV_FINAL"));
  return o;
}

}  // namespace

TEST(RelocalizationStills, TempleRingFromScratchFarFromKeyframes) {
  const SetResult r = runSet("templeRing", "templeRing", kBlocks, variant());
  if (r.attempts < 0) GTEST_SKIP() << "templeRing not in the shared data (" << sharedData("templeRing") << ")";
  EXPECT_EQ(r.wrong, 0);
  // Measured: 18 of 18 (ORB with thumbnail retrieval, as before: 13, with 2 wrong accepted).
  EXPECT_GE(r.accepted, r.attempts - 1);
}

TEST(RelocalizationStills, DinoFromScratchFarFromKeyframes) {
  const SetResult r = runSet("dino", "dino/dino_par.txt", kBlocks, variant());
  if (r.attempts < 0) GTEST_SKIP() << "dino not in the shared data (" << sharedData("dino") << ")";
  EXPECT_EQ(r.wrong, 0);
  // Measured: 15-16 of 18 (80% is the target for this untextured object); views 38-40
  // (a side no neighbouring keyframe sees enough of) find 11-23 matches.
  EXPECT_GE(r.accepted, (r.attempts * 4 + 4) / 5);
}

// A remembered frame is the way to views the model's keyframes cannot reach, not a preference:
// where the model alone finds a pose, that pose is taken, so an error in the remembered frame
// (an accepted pose a fraction of a degree off) does not pass on to the next frame, and along a
// video the errors of one link after another do not pile up (KITTI-07 under light drifted from
// 0.53 to 1.08 degrees in eleven frames when every frame preferred the last one found). Here
// templeRing's view 21, found, is remembered at a pose 2 degrees wrong; view 22, one ring step
// on, must still come out right.
TEST(RelocalizationStills, AWrongRememberedFrameDoesNotLeadAFrameTheModelFinds) {
  const auto dataset = hal::readMiddlebury(sharedData("templeRing"));
  if (!dataset) GTEST_SKIP() << "templeRing not in the shared data (" << sharedData("templeRing") << ")";
  std::vector<cv::Mat> images;
  for (const auto& v : dataset->views) images.push_back(cv::imread(v.image_path.string(), cv::IMREAD_COLOR));
  std::vector<PosedImage> training;
  for (int i = 0; i < int(images.size()); ++i)
    if (i < 20 || i > 25)
      training.push_back({images[size_t(i)], *dataset->intrinsicsOf(size_t(i)), *dataset->views[size_t(i)].ground_truth, 0,
                          dataset->views[size_t(i)].name});
  const OfflineResult built = buildFromPosedImages(training, loadSettings("").capture);
  ASSERT_TRUE(built.message.empty()) << built.message;
  Relocalizer relocalizer{TrackingOptions{}};
  relocalizer.build(built.model);

  const auto grey = [&](int i) {
    cv::Mat g;
    cv::cvtColor(images[size_t(i)], g, cv::COLOR_BGR2GRAY);
    return g;
  };
  const CameraIntrinsics& view = *dataset->intrinsicsOf(21);
  const TrackingResult found_21 = relocalizer.relocalize(grey(21), view, cv::Mat());
  ASSERT_TRUE(found_21.ok) << found_21.failure;
  // Turned 2 degrees about its own centre: the remembered points sit where the wrong camera's
  // rays meet the model, all consistent with that wrong pose.
  const Eigen::Matrix3d turn = Eigen::AngleAxisd(2.0 * M_PI / 180, Eigen::Vector3d::UnitY()).toRotationMatrix();
  const WorldToCamera wrong = WorldToCamera::fromRt(turn * found_21.pose.rotation, turn * found_21.pose.translation);
  relocalizer.rememberRegisteredFrame(wrong, renderMeshDepth(built.model, wrong, view), view, cv::Mat());

  const WorldToCamera& truth = *dataset->views[22].ground_truth;
  const TrackingResult found_22 = relocalizer.relocalize(grey(22), *dataset->intrinsicsOf(22), cv::Mat());
  ASSERT_TRUE(found_22.ok) << found_22.failure;
  EXPECT_LE(rotationErrorDeg(found_22.pose, truth), kMaxRotationDeg) << "view 22 followed the wrong remembered view 21";
}
