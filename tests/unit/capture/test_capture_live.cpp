// The live path on real moving-camera video (issue 3, "Measured on real data").
#include <cstdio>

#include <gtest/gtest.h>

#include "tests/unit/capture/capture_test_data.h"

using namespace diminish;
using namespace diminish::test;

namespace {

void printRun(const char* name, const LiveRun& run, const CaptureSession& session, const Sequence& seq) {
  for (const auto& p : run.progress)
    if (p.state_changed || p.frame_index % 20 == 0)
      std::printf("%s %3lld %-13s kf %2zu v %4zu tri %4zu trk %3zu in %3zu cand %3zu cov %.2f range %.1f med %.2f mean %.2f std %.2f flow %.1f %s [%s]\n",
                  name, (long long)p.frame_index, toString(p.state), p.keyframes, p.vertices, p.triangles,
                  p.tracked_points, p.inliers, p.candidates, p.coverage, p.view_range_deg, p.median_error_px,
                  p.mean_inlier_error_px, p.std_inlier_error_px, p.median_flow_px, p.message.c_str(), p.keyframe_refusal.c_str());
  const auto ate = trajectoryError(session.trajectory(), seq.reference_centres);
  std::printf("%s: bootstrap %lld, tracked %zu frames, median error all %.3f px, ATE %.4f (%.2f%% of %.3f), %s\n", name,
              (long long)session.bootstrapFrame(), session.trackedFrames(), session.medianErrorAllFrames(),
              ate.ate_rmse, 100 * ate.relative, ate.path_length, run.summary.message.c_str());
}

}  // namespace

// The checks every real moving-camera sequence must pass (issue 3).
void expectLiveTargets(const CaptureSession& session, const LiveRun& run, const Sequence& seq, double max_relative_ate) {
  EXPECT_GE(session.bootstrapFrame(), 0) << "never bootstrapped";
  EXPECT_LE(session.bootstrapFrame(), 40);
  // Keeps tracking: from the bootstrap to the end, at most 5% of the frames lost.
  const size_t after_bootstrap = seq.images.size() - size_t(std::max<int64_t>(0, session.bootstrapFrame()));
  EXPECT_LE(session.lostFrames(), after_bootstrap / 20);
  EXPECT_EQ(run.progress.back().state, CaptureState::Tracking);
  EXPECT_GE(run.summary.vertices, 150u);
  EXPECT_GE(run.summary.keyframes, 15u);
  EXPECT_LT(session.medianErrorAllFrames(), 1.5);
  const auto ate = trajectoryError(session.trajectory(), seq.reference_centres);
  EXPECT_GE(ate.pairs, after_bootstrap - after_bootstrap / 20);
  EXPECT_LT(ate.relative, max_relative_ate);
  // The model is consistent: one fan per vertex, triangles index existing vertices.
  const TexturedModel& model = session.model();
  EXPECT_EQ(model.fans.size(), model.vertices.size());
  for (const Triangle& t : model.triangles)
    for (uint32_t v : t) ASSERT_LT(v, model.vertices.size());
  EXPECT_EQ(model.metadata.scale_convention, "median-depth");
}

TEST(CaptureLive, VispCubeBootstrapsTracksAndMapsTheTable) {
  const Sequence seq = vispCubeMoving();
  if (seq.images.size() < 80) GTEST_SKIP() << "visp-cube-moving not in the shared data";
  CaptureSession session(seq.intrinsics, CaptureOptions{});
  const LiveRun run = runLive(session, seq);
  printRun("cube", run, session, seq);
  // The camera barely moves before frame 17: no bootstrap before it has.
  EXPECT_GE(session.bootstrapFrame(), 17);
  expectLiveTargets(session, run, seq, 0.03);
}

// The local adjustment runs on a worker and is taken up a fixed number of frames after its
// keyframe, never "when it is done": the model is the same whether the frames come back to back
// (the worker is still at it at take-up, which waits) or 25 ms apart (it is long done).
TEST(CaptureLive, TheLocalAdjustmentOnAWorkerGivesTheSameModelWhateverTheFrameRate) {
  const Sequence seq = vispCubeMoving();
  if (seq.images.size() < 80) GTEST_SKIP() << "visp-cube-moving not in the shared data";
  CaptureOptions options;
  ASSERT_GT(options.local_ba_lag_frames, 0);
  CaptureSession back_to_back(seq.intrinsics, options), paced(seq.intrinsics, options);
  // Not finished: the final adjustment runs on two threads, whose sums may differ in the last bit.
  runLive(back_to_back, seq, 56, false);
  runLive(paced, seq, 56, false, std::chrono::milliseconds(25));
  EXPECT_GT(back_to_back.localAdjustments(), 5u);
  EXPECT_EQ(back_to_back.localAdjustments(), paced.localAdjustments());
  const TexturedModel &a = back_to_back.model(), &b = paced.model();
  ASSERT_EQ(a.keyframes.size(), b.keyframes.size());
  ASSERT_EQ(a.vertices.size(), b.vertices.size());
  ASSERT_EQ(a.triangles.size(), b.triangles.size());
  for (size_t i = 0; i < a.vertices.size(); ++i) ASSERT_EQ(a.vertices[i], b.vertices[i]) << "vertex " << i;
  for (size_t i = 0; i < a.keyframes.size(); ++i) {
    EXPECT_EQ(a.keyframes[i].pose.rotation, b.keyframes[i].pose.rotation) << "keyframe " << i;
    EXPECT_EQ(a.keyframes[i].pose.translation, b.keyframes[i].pose.translation) << "keyframe " << i;
  }
  // In line (lag 0) the adjustment moves the same keyframe before its map growth instead: a
  // different model, which shows that the comparison above sees the adjustment's timing.
  options.local_ba_lag_frames = 0;
  CaptureSession in_line(seq.intrinsics, options);
  runLive(in_line, seq, 56, false);
  EXPECT_EQ(in_line.localAdjustments(), 0u);
  bool differs = in_line.model().vertices.size() != a.vertices.size();
  for (size_t i = 0; !differs && i < a.vertices.size(); ++i) differs = in_line.model().vertices[i] != a.vertices[i];
  EXPECT_TRUE(differs);
}

TEST(CaptureLive, Kitti07FastForwardMotionAndTurns) {
  const Sequence seq = kitti07();
  if (seq.images.size() < 160) GTEST_SKIP() << "kitti07 not in the shared data";
  CaptureSession session(seq.intrinsics, CaptureOptions{});
  const LiveRun run = runLive(session, seq);
  printRun("kitti", run, session, seq);
  expectLiveTargets(session, run, seq, 0.01);
}

TEST(CaptureLive, StillCameraBootstrapsNothingAndEndsAsAStillCameraModel) {
  const Sequence seq = mbtCube();
  if (seq.images.size() < 200) GTEST_SKIP() << "visp-images-data mbt/cube not installed";
  std::vector<size_t> sunk;
  CaptureSession session(seq.intrinsics, CaptureOptions{}, [&](const Keyframe&, size_t i) { sunk.push_back(i); });
  const LiveRun run = runLive(session, seq, -1, false);
  for (const auto& p : run.progress) ASSERT_EQ(p.state, CaptureState::Bootstrapping) << "frame " << p.frame_index;
  EXPECT_TRUE(sunk.empty());
  EXPECT_TRUE(session.model().keyframes.empty()) << "no structure from motion without parallax";
  const auto& failures = session.bootstrapper().failures();
  ASSERT_GE(failures.size(), 3u) << "it must keep retrying from new initial frames";
  for (const auto& m : failures) EXPECT_NE(m.find("too little parallax"), std::string::npos) << m;
  // The camera never moved: still from the first frame to the last.
  EXPECT_EQ(run.progress.back().camera_motion, "still");
  EXPECT_EQ(run.progress.back().still_frames, int(seq.images.size()));
  ASSERT_EQ(session.noModelReason(), "");
  const CaptureSummary summary = session.finish();
  const TexturedModel& model = session.model();
  EXPECT_EQ(model.metadata.camera_motion, "still");
  ASSERT_EQ(model.keyframes.size(), 1u);
  EXPECT_EQ(summary.keyframes, 1u);
  EXPECT_LT((model.keyframes[0].pose.rotation - Eigen::Matrix3d::Identity()).norm(), 1e-12);
  EXPECT_EQ(model.keyframes[0].image.size(), cv::Size(seq.intrinsics.width, seq.intrinsics.height));
  EXPECT_EQ(model.fans.size(), model.vertices.size());
}

TEST(CaptureLive, MapGrowthCoversMoreOfKitti) {
  const Sequence seq = kitti07();
  if (seq.images.size() < 160) GTEST_SKIP() << "kitti07 not in the shared data";
  CaptureOptions no_growth;
  no_growth.map_growth = false;
  CaptureSession session(seq.intrinsics, no_growth);
  const LiveRun run = runLive(session, seq, 60);
  printRun("kitti-no-growth", run, session, seq);
  // Without growth the car drives out of its first view: tracking cannot last.
  EXPECT_LT(session.model().vertices.size(), 400u);
  EXPECT_NE(run.progress.back().state, CaptureState::Tracking);
}
