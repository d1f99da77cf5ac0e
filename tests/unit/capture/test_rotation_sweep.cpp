// A camera that only turns (issue 20, algo/capture/rotation_sweep.h), on the synthetic generator's
// scene (its own ray caster, real photographs as textures, exact poses): a 60-degree pan with some
// tilt is captured as a rotation-only model whose keyframe rotations are within 0.2 degrees of the
// truth, a pan that zooms 1.0 -> 1.3 keeps each keyframe's focal length within 1% of the truth, and
// an orbit (a camera that moves) is not taken for one.
#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "algo/capture/capture_session.h"
#include "algo/capture/rotation_sweep.h"
#include "tools/synth/synthetic_scene.h"

using namespace diminish;

namespace {

constexpr int kFrames = 60;

struct Sweep {
  CameraIntrinsics camera;
  std::vector<WorldToCamera> poses;
  std::vector<double> zoom;  // each frame's focal length / the camera's
  std::vector<cv::Mat> frames;
};

// From one centre, the view turns `pan_deg` about the vertical and `tilt_deg` up and down.
std::vector<WorldToCamera> panPath(int frames, double pan_deg = 60, double tilt_deg = 8) {
  const Eigen::Vector3d centre(0, -1.4, 0.9), ahead(0, 1.6, -0.6);
  std::vector<WorldToCamera> poses;
  for (int i = 0; i < frames; ++i) {
    const double s = double(i) / (frames - 1);
    const double pan = (-0.5 * pan_deg + pan_deg * s) * M_PI / 180, tilt = tilt_deg * std::sin(2 * M_PI * s) * M_PI / 180;
    const Eigen::Vector3d turned = Eigen::AngleAxisd(pan, Eigen::Vector3d::UnitZ()) *
                                   (Eigen::AngleAxisd(tilt, Eigen::Vector3d::UnitX()) * ahead);
    poses.push_back(synth::lookAt(centre, centre + turned));
  }
  return poses;
}

// `kFrames` views along panPath(pan_deg, tilt_deg), the focal length growing evenly by `zoom` over them.
Sweep* renderSweep(double pan_deg, double tilt_deg, double zoom) {
  const auto photos = synth::defaultPhotographs(DIMINISH_SHARED_DIR, DIMINISH_VISP_IMAGES_DIR);
  if (photos.empty()) return nullptr;
  auto* s = new Sweep;
  s->camera = CameraIntrinsics::pinhole(320, 240, 260, 260, 159.5, 119.5);
  s->poses = panPath(kFrames, pan_deg, tilt_deg);
  synth::RenderOptions render;
  render.supersampling = 1;
  render.noise_sigma = 2;
  const synth::Scene scene = synth::tabletopScene(photos);
  for (size_t i = 0; i < s->poses.size(); ++i) {
    s->zoom.push_back(1 + (zoom - 1) * double(i) / (kFrames - 1));
    s->frames.push_back(synth::renderView(scene, s->camera.zoomed(s->zoom.back()), s->poses[i], render));
  }
  return s;
}

const Sweep* sweep() {
  static const Sweep* made = renderSweep(60, 8, 1.0);
  return made;
}

double angleDeg(const Eigen::Matrix3d& r) { return std::acos(std::clamp((r.trace() - 1) / 2, -1.0, 1.0)) * 180 / M_PI; }

std::vector<CaptureProgress> feedAll(CaptureSession& session, const std::vector<cv::Mat>& frames) {
  std::vector<CaptureProgress> progress;
  for (size_t i = 0; i < frames.size(); ++i) {
    ImageFrame f;
    f.image = frames[i];
    f.sequence = i;
    f.source_index = int64_t(i);
    f.timestamp_ns = int64_t(i) * 33'333'333;
    progress.push_back(session.feed(f));
  }
  return progress;
}

}  // namespace

TEST(RotationSweep, FitRotationRecoversARotationFromRaysWithOutliers) {
  const Eigen::Matrix3d truth = (Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized())).toRotationMatrix();
  std::vector<Eigen::Vector3d> from, to;
  for (int i = 0; i < 100; ++i) {
    const Eigen::Vector3d a = Eigen::Vector3d(std::sin(i), std::cos(1.3 * i), 2 + std::sin(0.7 * i)).normalized();
    from.push_back(a);
    to.push_back(i % 4 == 0 ? Eigen::Vector3d(std::cos(i), 1, 0.5).normalized() : Eigen::Vector3d(truth * a));
  }
  std::vector<char> inliers;
  const Eigen::Matrix3d fit = fitRotationRansac(from, to, 1e-3, inliers);
  EXPECT_LT(angleDeg(fit.transpose() * truth), 1e-6);
  EXPECT_EQ(std::count(inliers.begin(), inliers.end(), 1), 75);
}

TEST(RotationSweep, APanTiltSweepBecomesARotationOnlyModel) {
  const Sweep* s = sweep();
  if (!s) GTEST_SKIP() << "no photographs to texture the synthetic scene";
  CaptureSession session(s->camera, CaptureOptions{});
  const std::vector<CaptureProgress> progress = feedAll(session, s->frames);
  EXPECT_EQ(session.model().keyframes.size(), 0u) << "no parallax: nothing to bootstrap";
  EXPECT_EQ(progress.back().camera_motion, "rotation") << progress.back().message;
  EXPECT_GT(progress.back().rotation_sweep_deg, 50);
  ASSERT_EQ(session.noModelReason(), "");
  const CaptureSummary summary = session.finish();
  const TexturedModel& model = session.model();
  std::printf("pan: %s\n", summary.message.c_str());
  EXPECT_EQ(model.metadata.camera_motion, "rotation");
  ASSERT_GE(model.keyframes.size(), 8u);  // a keyframe every 6 degrees of 60
  // Each keyframe's rotation against the first, as the truth has it.
  const size_t first = 0;
  const Eigen::Matrix3d truth_first = s->poses[first].rotation;
  double worst = 0;
  for (const Keyframe& kf : model.keyframes) {
    const size_t frame = size_t(kf.timestamp_ns / 33'333'333);
    const Eigen::Matrix3d truth = s->poses[frame].rotation * truth_first.transpose();
    EXPECT_EQ(kf.pose.translation.norm(), 0.0);
    worst = std::max(worst, angleDeg(kf.pose.rotation.transpose() * truth));
  }
  std::printf("pan: worst keyframe rotation error %.3f deg over %zu keyframes\n", worst, model.keyframes.size());
  EXPECT_LE(worst, 0.2);
  // The sphere covers every keyframe's view, and only around the centre.
  for (const Eigen::Vector3f& v : model.vertices) EXPECT_NEAR(v.norm(), 1.0f, 1e-5f);
  EXPECT_EQ(model.fans.size(), model.vertices.size());
  const CameraIntrinsics view = s->camera.withoutDistortion();
  for (const Keyframe& kf : model.keyframes) {
    size_t in_view = 0;
    for (const Eigen::Vector3f& v : model.vertices) {
      const Eigen::Vector3d c = kf.pose.rotation * v.cast<double>();
      if (c.z() <= 0) continue;
      const Eigen::Vector2d p = view.project(c);
      in_view += p.x() >= 0 && p.y() >= 0 && p.x() < view.width && p.y() < view.height;
    }
    EXPECT_GE(in_view, 100u) << "keyframe " << kf.id;
  }
}

TEST(RotationSweep, FitPixelRotationZoomRecoversTheZoomAndTakesAFixedLensAsFixed) {
  const CameraIntrinsics camera = CameraIntrinsics::pinhole(320, 240, 260, 260, 159.5, 119.5);
  const Eigen::Matrix3d truth = Eigen::AngleAxisd(0.05, Eigen::Vector3d(0.2, 1, 0.1).normalized()).toRotationMatrix();
  for (const double zoom : {1.0, 1.0015, 0.92, 1.12}) {
    std::vector<cv::Point2f> first, second;
    for (int i = 0; i < 200; ++i) {
      const cv::Point2f p(float(20 + (i * 37) % 280), float(15 + (i * 53) % 210));
      const Eigen::Vector2d seen = camera.zoomed(zoom).project(truth * camera.unproject({p.x, p.y}));
      first.push_back(p);
      // One in five is an outlier (an object moving on its own).
      second.emplace_back(float(seen.x() + (i % 5 == 0 ? 9 : 0)), float(seen.y()));
    }
    std::vector<double> off;
    std::vector<char> inliers;
    const RotationZoom fit = fitPixelRotationZoom(camera, first, second, 3, off, inliers, true);
    // 0.15% moves the corners 0.3 px: below the 1 px at which a zoom is believed.
    const double expected = zoom == 1.0015 ? 1.0 : zoom;
    EXPECT_NEAR(fit.focal_scale, expected, 1e-6) << zoom;
    EXPECT_LT(angleDeg(fit.rotation.transpose() * truth), zoom == 1.0015 ? 0.05 : 1e-4) << zoom;
    EXPECT_EQ(std::count(inliers.begin(), inliers.end(), 1), 160) << zoom;
    // Without fit_zoom (a fixed lens, the default capture) the zoom is never fitted.
    EXPECT_EQ(fitPixelRotationZoom(camera, first, second, 3, off, inliers, false).focal_scale, 1.0) << zoom;
  }
}

// A pan-tilt-zoom head: capture.zoom_lens.
CaptureOptions zoomLens() {
  CaptureOptions options;
  options.zoom_lens = true;
  return options;
}

TEST(RotationSweep, APanThatZoomsKeepsEachKeyframesFocalLength) {
  static const Sweep* s = renderSweep(30, 8, 1.3);
  if (!s) GTEST_SKIP() << "no photographs to texture the synthetic scene";
  CaptureSession session(s->camera, zoomLens());
  const std::vector<CaptureProgress> progress = feedAll(session, s->frames);
  EXPECT_EQ(session.model().keyframes.size(), 0u) << "a zoom is no parallax: nothing to bootstrap";
  EXPECT_EQ(progress.back().camera_motion, "rotation") << progress.back().message;
  EXPECT_NE(progress.back().message.find("zoomed 1.00-1.2"), std::string::npos) << progress.back().message;
  const CaptureSummary summary = session.finish();
  std::printf("pan and zoom: %s\n", summary.message.c_str());
  const TexturedModel& model = session.model();
  EXPECT_EQ(model.metadata.camera_motion, "rotation");
  ASSERT_GE(model.keyframes.size(), 4u);
  double worst_deg = 0, worst_zoom = 0;
  for (const Keyframe& kf : model.keyframes) {
    const size_t frame = size_t(kf.timestamp_ns / 33'333'333);
    const Eigen::Matrix3d truth = s->poses[frame].rotation * s->poses[0].rotation.transpose();
    worst_deg = std::max(worst_deg, angleDeg(kf.pose.rotation.transpose() * truth));
    worst_zoom = std::max(worst_zoom, std::abs(kf.intrinsics.fx / (s->camera.fx * s->zoom[frame]) - 1));
    EXPECT_EQ(kf.intrinsics.fx, kf.intrinsics.fy);
    EXPECT_EQ(kf.intrinsics.cx, s->camera.cx);
  }
  std::printf("pan and zoom: worst keyframe rotation error %.3f deg, focal length error %.2f%% over %zu keyframes\n",
              worst_deg, 100 * worst_zoom, model.keyframes.size());
  EXPECT_LE(worst_deg, 0.2);
  EXPECT_LE(worst_zoom, 0.01);
  EXPECT_GT(model.keyframes.back().intrinsics.fx / model.keyframes.front().intrinsics.fx, 1.25);
}

TEST(RotationSweep, AZoomAloneIsARotationOnlyModelNotParallax) {
  static const Sweep* s = renderSweep(0, 0, 1.3);
  if (!s) GTEST_SKIP() << "no photographs to texture the synthetic scene";
  CaptureSession session(s->camera, zoomLens());
  const std::vector<CaptureProgress> progress = feedAll(session, s->frames);
  EXPECT_EQ(session.model().keyframes.size(), 0u) << progress.back().message;
  EXPECT_EQ(progress.back().camera_motion, "rotation") << progress.back().message;
  EXPECT_LT(progress.back().rotation_sweep_deg, 0.5);
  ASSERT_EQ(session.noModelReason(), "");
  const CaptureSummary summary = session.finish();
  std::printf("zoom alone: %s\n", summary.message.c_str());
  // A keyframe every 10% of zoom: 1.0, 1.1, 1.21 (the last frames, at 1.3, see only what 1.21 saw).
  EXPECT_GE(session.model().keyframes.size(), 3u);
  EXPECT_GT(session.model().keyframes.back().intrinsics.fx / session.model().keyframes.front().intrinsics.fx, 1.2);
}

TEST(RotationSweep, AnOrbitIsNotARotation) {
  const auto photos = synth::defaultPhotographs(DIMINISH_SHARED_DIR, DIMINISH_VISP_IMAGES_DIR);
  if (photos.empty()) GTEST_SKIP() << "no photographs to texture the synthetic scene";
  const CameraIntrinsics camera = CameraIntrinsics::pinhole(320, 240, 260, 260, 159.5, 119.5);
  synth::PathOptions path;
  path.frames = 30;
  path.sweep_degrees = 30;
  synth::RenderOptions render;
  render.supersampling = 1;
  const synth::Scene scene = synth::tabletopScene(photos);
  std::vector<cv::Mat> frames;
  for (const auto& pose : synth::orbitPath(path)) frames.push_back(synth::renderView(scene, camera, pose, render));
  RotationSweepTracker tracker(camera, CaptureOptions{});
  CaptureOptions options;
  LkPyramid pyramids[2];
  cv::Mat grey;
  for (size_t i = 0; i < frames.size(); ++i) {
    cv::cvtColor(frames[i], grey, cv::COLOR_BGR2GRAY);
    pyramids[i % 2].build(grey, options);
    tracker.feed(frames[i], grey, pyramids[i % 2], i == 0 ? LkPyramid{} : pyramids[(i + 1) % 2], int64_t(i));
  }
  EXPECT_TRUE(tracker.broken());
  EXPECT_FALSE(tracker.isSweep());
  std::printf("orbit: %s\n", tracker.notSweepReason().c_str());
  EXPECT_NE(tracker.notSweepReason().find("rotation"), std::string::npos) << tracker.notSweepReason();
}
