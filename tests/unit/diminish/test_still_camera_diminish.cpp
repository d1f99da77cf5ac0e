// Diminishing with the models of cameras that do not move (issue 20). A still camera's: captured on
// the ViSP cube's still part (frames 0-11), a textured patch pasted into the held-out still frames
// 12-16 and removed, with the camera as it was and knocked a few pixels aside; under a lighting
// change, the colour ratios; with the ROI drawn as an ellipse on the picture, also when the camera
// is knocked after it was drawn. A camera that only turns: a 60-degree pan of the synthetic
// generator's scene captured as a rotation-only model, a patch removed from views between its
// keyframes; and a pan that zooms 1.0 -> 1.3, its zoom followed while diminishing.
#include <algorithm>
#include <optional>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "algo/capture/capture_session.h"
#include "algo/capture/still_camera.h"
#include "algo/diminish/diminish_pipeline.h"
#include "algo/diminish/roi.h"
#include "algo/eval/dr_metrics.h"
#include "algo/eval/occluder.h"
#include "tests/unit/diminish/test_tracking_data.h"
#include "tests/unit/render/gpu_test_support.h"
#include "tools/synth/synthetic_scene.h"

using namespace diminish;
using namespace diminish::test;

namespace {

constexpr int kCaptureEnd = 12, kHeldEnd = 17;
const cv::Rect kPatch(170, 110, 60, 56);  // in the recorded frame

// The ellipse an installer would draw around the patch: the one through its corners, 4 px wider.
std::vector<cv::Point2f> ellipseAroundPatch() {
  const cv::Point2f centre(kPatch.x + kPatch.width / 2.0f, kPatch.y + kPatch.height / 2.0f);
  const cv::Size2f radii(float(kPatch.width / std::sqrt(2.0) + 4), float(kPatch.height / std::sqrt(2.0) + 4));
  return ellipseOutline(centre, radii, 0);
}

struct Scores {
  eval::RestorationScore diminished, telea;
  size_t lost = 0, diminished_frames = 0;
};

class StillCameraDiminish : public ::testing::Test {
 protected:
  void SetUp() override {
    video_ = loadCubeVideo();
    if (!video_.why_not.empty()) GTEST_SKIP() << video_.why_not;
    const Result<void> current = gpuContext().makeCurrent();
    if (!current) GTEST_SKIP() << current.error();
    CaptureSession session(video_.intrinsics, CaptureOptions{});
    for (int i = 0; i < kCaptureEnd; ++i) {
      ImageFrame f;
      f.image = video_.frames[size_t(i)];
      f.sequence = uint64_t(i);
      f.timestamp_ns = i * kFrameIntervalNs;
      session.feed(f);
    }
    ASSERT_EQ(session.noModelReason(), "");
    session.finish();
    ASSERT_EQ(session.model().metadata.camera_motion, "still");
    model_ = std::make_shared<const TexturedModel>(session.model());
    undistort_.emplace(video_.intrinsics);
  }

  struct Held {
    cv::Point2d shift = {};      // frames moved by this many pixels: a knocked camera
    double gain = 1;             // each lit with it (1: unchanged)
    bool ellipse = false;        // the ROI drawn as an ellipse around the patch, not a cylinder at its foot
    bool knock_after_roi = false;  // the first frame (the ROI's) as mounted, the rest knocked, the patch with the scene
  };

  // Frames 12-16 as `held` says, a patch pasted and removed.
  Scores run(const Held& held) {
    const cv::Point2d shift = held.shift;
    const double gain = held.gain;
    DiminishPipeline pipeline(model_, video_.intrinsics, DiminishOptions{}, RenderSettings{});
    const cv::Mat texture = eval::makeOccluderTexture(64, 5);
    cv::Mat patch;
    cv::cvtColor(texture(cv::Rect(0, 0, kPatch.width, kPatch.height)), patch, cv::COLOR_BGR2GRAY);
    Scores s;
    eval::RestorationScorer out_score, telea_score;
    cv::Mat out;
    for (int i = kCaptureEnd; i < kHeldEnd; ++i) {
      const bool knocked = !held.knock_after_roi || i > kCaptureEnd;
      const cv::Point2d moved = knocked ? shift : cv::Point2d();
      cv::Mat clean;
      cv::warpAffine(video_.frames[size_t(i)], clean, cv::Matx23d(1, 0, moved.x, 0, 1, moved.y),
                     video_.frames[size_t(i)].size(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
      clean.convertTo(clean, -1, gain);
      // The patch stays where it was in the picture, unless it is in the scene and the camera was knocked later.
      const cv::Rect at = held.knock_after_roi ? kPatch + cv::Point(cvRound(moved.x), cvRound(moved.y)) : kPatch;
      cv::Mat occluded = clean.clone(), raw_mask = cv::Mat::zeros(clean.size(), CV_8U);
      patch.copyTo(occluded(at));
      raw_mask(at).setTo(255);
      ImageFrame f;
      f.image = occluded;
      f.sequence = uint64_t(i);
      f.source_index = i;
      const DiminishFrameResult r = pipeline.process(f, out);
      if (!r.pose) ++s.lost;
      if (r.diminished) ++s.diminished_frames;
      if (pipeline.rois().empty() && r.pose) {
        // The ROI as an installer places it: a click at the patch's foot on the preview, or an
        // ellipse drawn around it.
        const cv::Point2f foot(kPatch.x + kPatch.width / 2.0f, kPatch.y + kPatch.height + 4.0f);
        const std::optional<Roi> roi = held.ellipse ? pipeline.placeRegion(ellipseAroundPatch())
                                                    : pipeline.placeRoi(foot, kPatch.width / 2.0 + 8, kPatch.height + 14);
        if (held.ellipse) {
          EXPECT_TRUE(roi && roi->isRegion());
        }
        if (roi) pipeline.setRois({*roi});
        continue;  // this frame was drawn before the ROI existed
      }
      cv::Mat truth, truth_bgr, mask, occluded_view, occluded_bgr, telea;
      undistort_->undistort(clean, truth);
      cv::cvtColor(truth, truth_bgr, cv::COLOR_GRAY2BGR);
      undistort_->undistort(raw_mask, mask);
      cv::threshold(mask, mask, 127, 255, cv::THRESH_BINARY);
      undistort_->undistort(occluded, occluded_view);
      cv::cvtColor(occluded_view, occluded_bgr, cv::COLOR_GRAY2BGR);
      eval::inpaintBaseline(occluded_bgr, mask, eval::InpaintMethod::Telea, telea);
      // What the ROI covers: all of the patch (a region that stayed in the picture would miss the knocked one).
      cv::Mat missed;
      cv::subtract(mask, pipeline.mask(), missed);
      EXPECT_EQ(cv::countNonZero(missed), 0) << "frame " << i << ": the ROI misses part of the patch";
      out_score.add(out, truth_bgr, mask);
      telea_score.add(telea, truth_bgr, mask);
    }
    s.diminished = out_score.result();
    s.telea = telea_score.result();
    std::printf("still camera, %s, shift (%.0f, %.0f) px%s, gain %.2f: diminished %.2f dB, Telea %.2f dB, lost %zu, diminished %zu\n",
                held.ellipse ? "ellipse" : "cylinder", shift.x, shift.y, held.knock_after_roi ? " after the ROI" : "", gain,
                s.diminished.psnr_mask, s.telea.psnr_mask, s.lost, s.diminished_frames);
    return s;
  }

  CubeVideo video_;
  std::shared_ptr<const TexturedModel> model_;
  std::optional<ImageUndistorter> undistort_;
};

}  // namespace

TEST_F(StillCameraDiminish, RemovesAPatchFarBetterThanInpainting) {
  const Scores s = run({});
  EXPECT_EQ(s.lost, 0u);
  EXPECT_EQ(s.diminished_frames, size_t(kHeldEnd - kCaptureEnd - 1));  // all but the frame the ROI was placed on
  EXPECT_GT(s.diminished.psnr_mask, s.telea.psnr_mask + 6);
}

TEST_F(StillCameraDiminish, AKnockedCameraIsFollowedAsThePlanesHomography) {
  const Scores s = run({.shift = {4, 3}});
  EXPECT_EQ(s.lost, 0u);
  EXPECT_GT(s.diminished.psnr_mask, s.telea.psnr_mask + 6);
}

TEST_F(StillCameraDiminish, TheColourRatiosFollowALightingChange) {
  const Scores lit = run({.gain = 0.8});
  EXPECT_EQ(lit.lost, 0u);
  EXPECT_GT(lit.diminished.psnr_mask, lit.telea.psnr_mask + 6);
}

TEST_F(StillCameraDiminish, AnEllipseDrawnOnThePictureRemovesThePatch) {
  const Scores s = run({.ellipse = true});
  EXPECT_EQ(s.lost, 0u);
  EXPECT_EQ(s.diminished_frames, size_t(kHeldEnd - kCaptureEnd - 1));
  EXPECT_GT(s.diminished.psnr_mask, s.telea.psnr_mask + 6);
}

// The region is kept on the scene, not in the picture: knocked 10 pixels after it was drawn, it
// still covers the patch (the check in run) and the patch is still removed.
TEST_F(StillCameraDiminish, AnEllipseStaysOnTheSceneWhenTheCameraIsKnockedAfterwards) {
  const Scores s = run({.shift = {8, 6}, .ellipse = true, .knock_after_roi = true});
  EXPECT_EQ(s.lost, 0u);
  EXPECT_GT(s.diminished.psnr_mask, s.telea.psnr_mask + 6);
}

// The stale-model check as in the moving case: the still frames looped, an ellipse drawn on the
// picture, and for ten frames the scene around it changed (turned upside down within 40 px of
// it, as DiminishLoop.AStaleModelFallsBackToTheLiveFrameAndRecovers does): noticed within
// stale_frames, the live frame passed through meanwhile, diminishing again once it is back.
TEST_F(StillCameraDiminish, AChangedSceneAroundTheRegionIsAStaleModel) {
  DiminishOptions options;
  options.stale_frames = 4;
  DiminishPipeline pipeline(model_, video_.intrinsics, options, RenderSettings{});
  cv::Mat out;
  std::vector<DiminishState> states;
  constexpr int kFrames = 30, kChangeBegin = 10, kChangeEnd = 20;
  for (int i = 0; i < kFrames; ++i) {
    cv::Mat frame = video_.frames[size_t(i % kHeldEnd)].clone();
    if (i >= kChangeBegin && i < kChangeEnd && !pipeline.rois().empty()) {
      cv::Mat ring = cv::Mat::zeros(frame.size(), CV_8U), flipped;
      const cv::Rect around(kPatch.x - 40, kPatch.y - 40, kPatch.width + 80, kPatch.height + 80);
      ring(around & cv::Rect(0, 0, frame.cols, frame.rows)).setTo(255);
      cv::flip(frame, flipped, -1);
      flipped.copyTo(frame, ring);
    }
    ImageFrame f;
    f.image = frame;
    f.sequence = uint64_t(i);
    f.source_index = i;
    const DiminishFrameResult r = pipeline.process(f, out);
    ASSERT_TRUE(r.pose) << "frame " << i;
    if (pipeline.rois().empty()) {
      const auto roi = pipeline.placeRegion(ellipseAroundPatch());
      ASSERT_TRUE(roi);
      pipeline.setRois({*roi});
      continue;
    }
    states.push_back(r.state);
    if (r.state == DiminishState::StaleModel) {
      EXPECT_EQ(cv::norm(out, pipeline.undistorted(), cv::NORM_INF), 0) << "frame " << i;
    }
  }
  // states[k] is frame k + 1.
  const auto stale_at = std::find(states.begin(), states.end(), DiminishState::StaleModel);
  ASSERT_NE(stale_at, states.end()) << "the changed scene was never noticed";
  const int first_stale = int(stale_at - states.begin()) + 1;
  std::printf("still camera, scene changed around the ellipse at frame %d: stale from frame %d\n", kChangeBegin, first_stale);
  EXPECT_GE(first_stale, kChangeBegin);
  EXPECT_LE(first_stale, kChangeBegin + options.stale_frames + 1);
  EXPECT_EQ(states.back(), DiminishState::Tracking) << "the model matches again once the change is gone";
}

namespace {

// From one centre, the view turns about the vertical by `pan` degrees and up by `tilt`.
WorldToCamera panPose(double pan_deg, double tilt_deg) {
  const Eigen::Vector3d centre(0, -1.4, 0.9), ahead(0, 1.6, -0.6);
  const Eigen::Vector3d turned = Eigen::AngleAxisd(pan_deg * M_PI / 180, Eigen::Vector3d::UnitZ()) *
                                 (Eigen::AngleAxisd(tilt_deg * M_PI / 180, Eigen::Vector3d::UnitX()) * ahead);
  return synth::lookAt(centre, centre + turned);
}

}  // namespace

// The synthetic generator's scene seen from one centre at 320x240, and its rotation-only models.
class RotationOnlyDiminish : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto photos = synth::defaultPhotographs(DIMINISH_SHARED_DIR, DIMINISH_VISP_IMAGES_DIR);
    if (photos.empty()) GTEST_SKIP() << "no photographs to texture the synthetic scene";
    if (const Result<void> current = gpuContext().makeCurrent(); !current) GTEST_SKIP() << current.error();
    scene_ = synth::tabletopScene(photos);
    render_.supersampling = 1;
    render_.noise_sigma = 2;
  }

  // 60 frames panning from `from_deg` over `pan_deg` (8 degrees of tilt up and down) while the
  // focal length grows evenly by `zoom`, captured with `options`; null (a failure) unless they
  // make a rotation-only model. Its world is the first frame's camera.
  std::shared_ptr<const TexturedModel> captureSweep(double from_deg, double pan_deg, double zoom, const CaptureOptions& options) {
    CaptureSession session(camera_, options);
    constexpr int kFrames = 60;
    for (int i = 0; i < kFrames; ++i) {
      const double s = double(i) / (kFrames - 1);
      ImageFrame f;
      f.image = synth::renderView(scene_, camera_.zoomed(1 + (zoom - 1) * s),
                                  panPose(from_deg + pan_deg * s, 8 * std::sin(2 * M_PI * s)), render_);
      f.sequence = uint64_t(i);
      f.timestamp_ns = i * kFrameIntervalNs;
      session.feed(f);
    }
    EXPECT_EQ(session.noModelReason(), "");
    if (!session.noModelReason().empty()) return nullptr;
    session.finish();
    EXPECT_EQ(session.model().metadata.camera_motion, "rotation");
    if (session.model().metadata.camera_motion != "rotation") return nullptr;
    return std::make_shared<const TexturedModel>(session.model());
  }

  const CameraIntrinsics camera_ = CameraIntrinsics::pinhole(320, 240, 260, 260, 159.5, 119.5);
  synth::Scene scene_;
  synth::RenderOptions render_;
};

TEST_F(RotationOnlyDiminish, RemovesAPatchFromViewsBetweenTheKeyframes) {
  const CameraIntrinsics& camera = camera_;
  const synth::Scene& scene = scene_;
  const synth::RenderOptions& render = render_;
  const auto model = captureSweep(-30, 60, 1.0, CaptureOptions{});
  ASSERT_TRUE(model);
  const WorldToCamera first = panPose(-30, 0);

  DiminishPipeline pipeline(model, camera, DiminishOptions{}, RenderSettings{});
  const cv::Mat texture = eval::makeOccluderTexture(64, 9);
  const cv::Size patch_size(56, 50);
  eval::RestorationScorer out_score, telea_score;
  size_t lost = 0, scored = 0;
  double worst_error_deg = 0;
  cv::Mat out;
  // Views between keyframes (every 6 degrees from -30), the first near the start of the sweep so
  // that relocalization has a keyframe next to it. The patch is something in the scene: pasted
  // where one direction from the centre (the image centre at the first view) is seen.
  const double pans[] = {-27, -24, -21, -17, -14, -11, -8};
  const auto truthAt = [](double pan) { return panPose(pan, 8 * std::sin(2 * M_PI * (pan + 30) / 60)); };
  const Eigen::Matrix3d first_view = truthAt(pans[0]).rotation;
  const Eigen::Vector3d anchor = first_view.transpose() * camera.unproject({160, 110}).normalized();
  // The installer's order: the ROI is placed on the first view (tracked, nothing in front yet),
  // then the thing to diminish is there while the camera turns.
  {
    ImageFrame f;
    f.image = synth::renderView(scene, camera, truthAt(pans[0]), render);
    ASSERT_TRUE(pipeline.process(f, out).pose) << "the first view was not relocalized";
    const Eigen::Vector2d centre = camera.project(first_view * anchor);
    const cv::Point2f foot(float(centre.x()), float(centre.y() + patch_size.height / 2.0 + 4));
    const std::optional<Roi> roi = pipeline.placeRoi(foot, patch_size.width / 2.0 + 10, patch_size.height + 16);
    ASSERT_TRUE(roi);
    pipeline.setRois({*roi});
  }
  for (size_t j = 0; j < std::size(pans); ++j) {
    const WorldToCamera truth = truthAt(pans[j]);
    const Eigen::Vector2d centre = camera.project(truth.rotation * anchor);
    const cv::Rect patch(int(std::lround(centre.x() - patch_size.width / 2.0)), int(std::lround(centre.y() - patch_size.height / 2.0)),
                         patch_size.width, patch_size.height);
    ASSERT_EQ(patch & cv::Rect(0, 0, camera.width, camera.height), patch) << "pan " << pans[j];
    const cv::Mat clean = synth::renderView(scene, camera, truth, render);
    cv::Mat occluded = clean.clone();
    texture(cv::Rect(cv::Point(0, 0), patch_size)).copyTo(occluded(patch));
    ImageFrame f;
    f.image = occluded;
    f.sequence = uint64_t(j + 1);
    f.source_index = int64_t(j);
    const DiminishFrameResult r = pipeline.process(f, out);
    if (!r.pose) {
      ++lost;
      continue;
    }
    // The rotation against the truth (both relative to the first captured frame).
    const Eigen::Matrix3d relative = truth.rotation * first.rotation.transpose();
    const double error = std::acos(std::clamp(((r.pose->rotation.transpose() * relative).trace() - 1) / 2, -1.0, 1.0)) * 180 / M_PI;
    EXPECT_LE(error, 0.2) << "pan " << pans[j];
    worst_error_deg = std::max(worst_error_deg, error);
    cv::Mat mask = cv::Mat::zeros(clean.size(), CV_8U), telea;
    mask(patch).setTo(255);
    eval::inpaintBaseline(occluded, mask, eval::InpaintMethod::Telea, telea);
    out_score.add(out, clean, mask);
    telea_score.add(telea, clean, mask);
    ++scored;
  }
  const auto restored = out_score.result(), telea = telea_score.result();
  std::printf("rotation only: %zu keyframes; patch PSNR %.2f dB, Telea %.2f dB over %zu views, %zu lost; rotation within %.3f deg\n",
              model->keyframes.size(), restored.psnr_mask, telea.psnr_mask, scored, lost, worst_error_deg);
  EXPECT_EQ(lost, 0u);
  EXPECT_EQ(scored, std::size(pans));
  EXPECT_GT(restored.psnr_mask, telea.psnr_mask + 6);
}

TEST_F(RotationOnlyDiminish, FollowsAZoomAndRemovesThePatch) {
  const CameraIntrinsics& camera = camera_;
  const synth::Scene& scene = scene_;
  const synth::RenderOptions& render = render_;
  // Captured panning 30 degrees while zooming in 1.0 -> 1.3 (capture.zoom_lens).
  CaptureOptions zoom_lens;
  zoom_lens.zoom_lens = true;
  const auto model = captureSweep(-15, 30, 1.3, zoom_lens);
  ASSERT_TRUE(model);
  const WorldToCamera first = panPose(-15, 0);

  // Diminished as a video: the camera pans 24 degrees back and zooms 1.0 -> 1.24 again, 2% a frame.
  DiminishPipeline pipeline(model, camera, DiminishOptions{}, RenderSettings{});
  const cv::Mat texture = eval::makeOccluderTexture(64, 9);
  const cv::Size patch_size(50, 44);
  eval::RestorationScorer out_score, telea_score;
  size_t lost = 0, scored = 0;
  double worst_error_deg = 0, worst_zoom_error = 0;
  cv::Mat out;
  constexpr int kViews = 13;
  const auto truthAt = [](int j) { return panPose(-13 + 2 * j, 3); };
  const auto zoomAt = [](int j) { return 1 + 0.02 * j; };
  const Eigen::Vector3d anchor = truthAt(0).rotation.transpose() * camera.unproject({110, 170}).normalized();
  {  // The ROI, placed on the first view with nothing in front yet.
    ImageFrame f;
    f.image = synth::renderView(scene, camera.zoomed(zoomAt(0)), truthAt(0), render);
    ASSERT_TRUE(pipeline.process(f, out).pose) << "the first view was not relocalized";
    const cv::Point2f foot(110, float(170 + patch_size.height / 2.0 + 4));
    const std::optional<Roi> roi = pipeline.placeRoi(foot, patch_size.width / 2.0 + 12, patch_size.height + 18);
    ASSERT_TRUE(roi);
    pipeline.setRois({*roi});
  }
  for (int j = 1; j < kViews; ++j) {
    const WorldToCamera truth = truthAt(j);
    const CameraIntrinsics zoomed = camera.zoomed(zoomAt(j));
    const Eigen::Vector2d centre = zoomed.project(truth.rotation * anchor);
    // The patch grows with the zoom, as a thing in the scene does.
    const cv::Size size(int(std::lround(patch_size.width * zoomAt(j))), int(std::lround(patch_size.height * zoomAt(j))));
    const cv::Rect patch(int(std::lround(centre.x() - size.width / 2.0)), int(std::lround(centre.y() - size.height / 2.0)),
                         size.width, size.height);
    ASSERT_EQ(patch & cv::Rect(0, 0, camera.width, camera.height), patch) << "view " << j;
    const cv::Mat clean = synth::renderView(scene, zoomed, truth, render);
    cv::Mat occluded = clean.clone();
    texture(cv::Rect(cv::Point(0, 0), size)).copyTo(occluded(patch));
    ImageFrame f;
    f.image = occluded;
    f.sequence = uint64_t(j);
    f.source_index = j;
    const DiminishFrameResult r = pipeline.process(f, out);
    if (!r.pose) {
      ++lost;
      continue;
    }
    const Eigen::Matrix3d relative = truth.rotation * first.rotation.transpose();
    const double error = std::acos(std::clamp(((r.pose->rotation.transpose() * relative).trace() - 1) / 2, -1.0, 1.0)) * 180 / M_PI;
    const double zoom_error = std::abs(r.focal_scale / zoomAt(j) - 1);
    EXPECT_LE(error, 0.2) << "view " << j;
    EXPECT_LE(zoom_error, 0.01) << "view " << j << ": focal scale " << r.focal_scale << ", truth " << zoomAt(j);
    EXPECT_EQ(pipeline.view().fx, camera.fx * r.focal_scale);
    worst_error_deg = std::max(worst_error_deg, error);
    worst_zoom_error = std::max(worst_zoom_error, zoom_error);
    cv::Mat mask = cv::Mat::zeros(clean.size(), CV_8U), telea;
    mask(patch).setTo(255);
    eval::inpaintBaseline(occluded, mask, eval::InpaintMethod::Telea, telea);
    out_score.add(out, clean, mask);
    telea_score.add(telea, clean, mask);
    ++scored;
  }
  const auto restored = out_score.result(), telea = telea_score.result();
  std::printf("pan and zoom: %zu keyframes; patch PSNR %.2f dB, Telea %.2f dB over %zu views, %zu lost; rotation within "
              "%.3f deg, zoom within %.2f%%\n",
              model->keyframes.size(), restored.psnr_mask, telea.psnr_mask, scored, lost, worst_error_deg,
              100 * worst_zoom_error);
  EXPECT_EQ(lost, 0u);
  EXPECT_GT(restored.psnr_mask, telea.psnr_mask + 6);
}

TEST(SyntheticStillCamera, AKnockIsTrackedWithin0_2Degrees) {
  const auto photos = synth::defaultPhotographs(DIMINISH_SHARED_DIR, DIMINISH_VISP_IMAGES_DIR);
  if (photos.empty()) GTEST_SKIP() << "no photographs to texture the synthetic scene";
  if (const Result<void> current = gpuContext().makeCurrent(); !current) GTEST_SKIP() << current.error();
  const CameraIntrinsics camera = CameraIntrinsics::pinhole(320, 240, 260, 260, 159.5, 119.5);
  const synth::Scene scene = synth::tabletopScene(photos);
  synth::RenderOptions render;
  render.supersampling = 1;
  render.noise_sigma = 2;
  CaptureSession session(camera, CaptureOptions{});
  const WorldToCamera mounted = panPose(-10, 0);
  for (int i = 0; i < 12; ++i) {
    render.seed = unsigned(i + 1);  // fresh sensor noise in every frame
    ImageFrame f;
    f.image = synth::renderView(scene, camera, mounted, render);
    f.sequence = uint64_t(i);
    f.timestamp_ns = i * kFrameIntervalNs;
    session.feed(f);
  }
  ASSERT_EQ(session.noModelReason(), "");
  session.finish();
  ASSERT_EQ(session.model().metadata.camera_motion, "still");
  DiminishPipeline pipeline(std::make_shared<const TexturedModel>(session.model()), camera, DiminishOptions{},
                            RenderSettings{});
  const Eigen::Vector3d centre = session.model().keyframes.front().pose.cameraCentre();
  cv::Mat out;
  // As mounted, then knocked: turned by up to a degree (a few pixels) and left there.
  const std::pair<double, double> knocks[] = {{0, 0}, {0, 0}, {0.4, 0.2}, {0.8, 0.5}, {0.8, 0.5}, {1.0, -0.3}};
  for (size_t j = 0; j < std::size(knocks); ++j) {
    const WorldToCamera truth = panPose(-10 + knocks[j].first, knocks[j].second);
    render.seed = unsigned(100 + j);
    ImageFrame f;
    f.image = synth::renderView(scene, camera, truth, render);
    f.sequence = uint64_t(j);
    const DiminishFrameResult r = pipeline.process(f, out);
    ASSERT_TRUE(r.pose) << "knock " << j;
    const Eigen::Matrix3d relative = truth.rotation * mounted.rotation.transpose();
    const double error =
        std::acos(std::clamp(((r.pose->rotation.transpose() * relative).trace() - 1) / 2, -1.0, 1.0)) * 180 / M_PI;
    const double knock = std::acos(std::clamp((relative.trace() - 1) / 2, -1.0, 1.0)) * 180 / M_PI;
    // The knock as status reports it: about f * tan(knock) pixels.
    const double shift = stillViewShiftPx(*r.pose, pipeline.view());
    std::printf("still camera knocked %.2f deg: tracked within %.3f deg, picture moved %.2f px\n", knock, error, shift);
    EXPECT_LE(error, 0.2) << "knock " << j;
    // Tracked (not relocalized) as a rotation about the model's one centre.
    if (!r.relocalized) {
      EXPECT_LT((r.pose->cameraCentre() - centre).norm(), 1e-9) << "knock " << j;
    }
    EXPECT_NEAR(shift, camera.fx * std::tan(knock * M_PI / 180), 1.0) << "knock " << j;
  }
}
