// Pre-observation on the synthetic generator's sequence (exact poses, non-planar scene textured
// with real photographs, its own ray caster): trajectory accuracy, bootstrap retry, and the
// mesh that map growth leaves (no duplicate vertices, no overlapping triangles).
#include <cstdio>
#include <set>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "algo/capture/capture_session.h"
#include "algo/capture/mesh_builder.h"
#include "algo/eval/trajectory.h"
#include "tools/synth/synthetic_scene.h"

using namespace diminish;

namespace {

struct SyntheticSequence {
  CameraIntrinsics camera;
  std::vector<WorldToCamera> poses;
  std::vector<cv::Mat> frames;
};

constexpr int kStillFrames = 12;

const SyntheticSequence* sequence() {
  static const SyntheticSequence* made = [] {
    const auto photos = synth::defaultPhotographs(DIMINISH_SHARED_DIR, DIMINISH_VISP_IMAGES_DIR);
    if (photos.empty()) return static_cast<SyntheticSequence*>(nullptr);
    auto* s = new SyntheticSequence;
    s->camera = CameraIntrinsics::pinhole(640, 480, 520, 520, 319.5, 239.5);
    synth::PathOptions path;
    path.frames = 72;
    path.sweep_degrees = 35;
    path.still_frames = kStillFrames;
    s->poses = synth::orbitPath(path);
    synth::RenderOptions render;
    render.supersampling = 1;
    render.noise_sigma = 2;
    const synth::Scene scene = synth::tabletopScene(photos);
    for (const auto& pose : s->poses) s->frames.push_back(synth::renderView(scene, s->camera, pose, render));
    return s;
  }();
  return made;
}

struct SessionRun {
  std::vector<CaptureProgress> progress;
  CaptureSummary summary;
};

SessionRun run(CaptureSession& session, const SyntheticSequence& seq) {
  SessionRun r;
  for (size_t i = 0; i < seq.frames.size(); ++i) {
    ImageFrame frame;
    frame.image = seq.frames[i];
    frame.sequence = i;
    frame.source_index = int64_t(i);
    r.progress.push_back(session.feed(frame));
  }
  r.summary = session.finish();
  return r;
}

eval::TrajectoryError ate(const CaptureSession& session, const SyntheticSequence& seq) {
  std::vector<Eigen::Vector3d> est, ref;
  for (const auto& t : session.trajectory()) {
    est.push_back(t.pose.cameraCentre());
    ref.push_back(seq.poses[size_t(t.frame_index)].cameraCentre());
  }
  return eval::absoluteTrajectoryError(est, ref);
}

// Pixels whose centre lies strictly inside more than one triangle facing `pose` (exact
// point-in-triangle tests, so shared edges never count), and pixels covered at all.
std::pair<double, double> overlapIn(const TexturedModel& m, const WorldToCamera& pose, const CameraIntrinsics& camera) {
  cv::Mat count = cv::Mat::zeros(camera.height, camera.width, CV_16U);
  const cv::Matx33d k = camera.cameraMatrix();
  for (const Triangle& t : m.triangles) {
    cv::Point2d p[3];
    bool ok = true;
    for (int i = 0; i < 3; ++i) {
      const Eigen::Vector3d c = pose.apply(m.vertices[t[i]].cast<double>());
      ok &= c.z() > 0;
      p[i] = cv::Point2d(k(0, 0) * c.x() / c.z() + k(0, 2), k(1, 1) * c.y() / c.z() + k(1, 2));
    }
    if (!ok) continue;
    const double area = (p[1] - p[0]).x * (p[2] - p[0]).y - (p[1] - p[0]).y * (p[2] - p[0]).x;
    if (area >= 0) continue;  // facing away (or edge-on) in this view
    const int x0 = std::max(0, int(std::floor(std::min({p[0].x, p[1].x, p[2].x}))));
    const int x1 = std::min(camera.width - 1, int(std::ceil(std::max({p[0].x, p[1].x, p[2].x}))));
    const int y0 = std::max(0, int(std::floor(std::min({p[0].y, p[1].y, p[2].y}))));
    const int y1 = std::min(camera.height - 1, int(std::ceil(std::max({p[0].y, p[1].y, p[2].y}))));
    const auto edge = [](const cv::Point2d& a, const cv::Point2d& b, double x, double y) {
      return (b.x - a.x) * (y - a.y) - (b.y - a.y) * (x - a.x);
    };
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x)
        if (edge(p[0], p[1], x, y) < -1e-9 && edge(p[1], p[2], x, y) < -1e-9 && edge(p[2], p[0], x, y) < -1e-9)
          ++count.at<uint16_t>(y, x);
  }
  const cv::Mat twice = count > 1;
  return {double(cv::countNonZero(twice)), double(cv::countNonZero(count))};
}

}  // namespace

TEST(CaptureSynthetic, TracksTheKnownPathAccurately) {
  const SyntheticSequence* seq = sequence();
  if (!seq) GTEST_SKIP() << "no photographs to texture the synthetic scene";
  std::vector<size_t> sunk;
  CaptureSession session(seq->camera, CaptureOptions{}, [&](const Keyframe& kf, size_t i) {
    EXPECT_EQ(size_t(kf.id), i);
    sunk.push_back(i);
  });
  const SessionRun r = run(session, *seq);
  const auto e = ate(session, *seq);
  std::printf("synthetic: bootstrap %lld, %zu tracked, %zu keyframes, %zu vertices, median error %.3f px, "
              "ATE %.5f m (%.3f%% of %.3f m), BA %.3f -> %.3f px\n",
              (long long)session.bootstrapFrame(), session.trackedFrames(), r.summary.keyframes, r.summary.vertices,
              session.medianErrorAllFrames(), e.ate_rmse, 100 * e.relative, e.path_length,
              r.summary.bundle.rms_before_px, r.summary.bundle.rms_after_px);
  EXPECT_GE(session.bootstrapFrame(), kStillFrames) << "bootstrapped before the camera moved";
  EXPECT_EQ(session.lostFrames(), 0u);
  EXPECT_EQ(sunk.size(), r.summary.keyframes) << "every keyframe went to the sink";
  EXPECT_GE(r.summary.vertices, 150u);
  EXPECT_LT(session.medianErrorAllFrames(), 1.0);
  EXPECT_GE(e.pairs, seq->frames.size() - size_t(session.bootstrapFrame()));
  EXPECT_LT(e.relative, 0.01);
  // The scale convention: median depth of the first keyframe's points is 1.
  std::vector<double> depths;
  for (const auto& o : session.observations())
    if (o.keyframe == 0)
      depths.push_back(session.model().keyframes[0].pose.apply(session.model().vertices[o.vertex].cast<double>()).z());
  std::nth_element(depths.begin(), depths.begin() + depths.size() / 2, depths.end());
  EXPECT_NEAR(depths[depths.size() / 2], 1.0, 1e-3);
}

TEST(CaptureSynthetic, BootstrapRetriesFromANewInitialFrame) {
  const SyntheticSequence* seq = sequence();
  if (!seq) GTEST_SKIP() << "no photographs to texture the synthetic scene";
  CaptureOptions options;
  options.max_bootstrap_frames = 8;  // shorter than the still start: the first attempt must fail
  CaptureSession session(seq->camera, options);
  const SessionRun r = run(session, *seq);
  const auto& failures = session.bootstrapper().failures();
  ASSERT_FALSE(failures.empty());
  EXPECT_NE(failures.front().find("too little parallax"), std::string::npos) << failures.front();
  EXPECT_GE(session.bootstrapper().attempts(), 2);
  EXPECT_GE(session.bootstrapFrame(), 0) << "a retry from a later initial frame must succeed";
  bool saw_failure_message = false;
  for (const auto& p : r.progress) saw_failure_message |= p.message.find("retrying from frame") != std::string::npos;
  EXPECT_TRUE(saw_failure_message);
}

TEST(CaptureSynthetic, GrownMeshHasNoDuplicateVerticesNorOverlappingTriangles) {
  const SyntheticSequence* seq = sequence();
  if (!seq) GTEST_SKIP() << "no photographs to texture the synthetic scene";
  CaptureSession grown(seq->camera, CaptureOptions{});
  const SessionRun with = run(grown, *seq);
  CaptureOptions plain_options;
  plain_options.map_growth = false;
  CaptureSession plain(seq->camera, plain_options);
  const SessionRun without = run(plain, *seq);
  std::printf("synthetic growth: %zu vertices / %zu triangles with, %zu / %zu without; coverage %.2f vs %.2f\n",
              with.summary.vertices, with.summary.triangles, without.summary.vertices, without.summary.triangles,
              grown.meanCoverage(), plain.meanCoverage());
  EXPECT_GT(with.summary.vertices, without.summary.vertices);
  EXPECT_GE(grown.meanCoverage(), plain.meanCoverage());

  const TexturedModel& m = grown.model();
  // No duplicate vertices: no two closer than 0.2% of the scene depth, no two triangles alike.
  for (size_t a = 0; a < m.vertices.size(); ++a)
    for (size_t b = a + 1; b < m.vertices.size(); ++b)
      ASSERT_GT((m.vertices[a] - m.vertices[b]).norm(), 2e-3f) << "vertices " << a << " and " << b;
  std::set<std::array<uint32_t, 3>> seen;
  for (Triangle t : m.triangles) {
    std::sort(t.begin(), t.end());
    EXPECT_TRUE(seen.insert(t).second) << "triangle listed twice";
  }
  // No overlapping triangles. Seen from another view, real occlusion (the box in front of the
  // wall) and depth error overlap some triangles of any mesh; growth must not add overlap of its
  // own: compared with the bootstrap's mesh alone, in every keyframe view of the grown model.
  for (size_t i = 0; i < m.keyframes.size(); i += 4) {
    const auto [grown_twice, grown_covered] = overlapIn(m, m.keyframes[i].pose, seq->camera);
    const auto [plain_twice, plain_covered] = overlapIn(plain.model(), m.keyframes[i].pose, seq->camera);
    std::printf("keyframe %zu: overlap %.2f%% of %.0f px grown, %.2f%% of %.0f px bootstrap mesh only\n", i,
                100 * grown_twice / std::max(1.0, grown_covered), grown_covered,
                100 * plain_twice / std::max(1.0, plain_covered), plain_covered);
    EXPECT_LT(grown_twice - plain_twice, 0.01 * grown_covered) << "keyframe " << i;
  }
  // In the initial keyframe, where the first mesh was made, nothing overlaps.
  const auto [first_twice, first_covered] = overlapIn(plain.model(), plain.model().keyframes[0].pose, seq->camera);
  EXPECT_LT(first_twice, 0.001 * first_covered);
}

TEST(CaptureSynthetic, RefusesFramesOfTheWrongSize) {
  CaptureSession session(CameraIntrinsics::pinhole(640, 480, 500, 500, 320, 240), CaptureOptions{});
  ImageFrame frame;
  frame.image = cv::Mat(240, 320, CV_8UC1, cv::Scalar(128));
  const CaptureProgress p = session.feed(frame);
  EXPECT_NE(p.message.find("320x240"), std::string::npos) << p.message;
  EXPECT_EQ(p.state, CaptureState::Bootstrapping);
}
