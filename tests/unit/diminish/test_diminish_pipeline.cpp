// The whole diminish loop (algo/diminish/diminish_pipeline.h) on the real ViSP cube video: a
// model captured on frames 0..55, a textured 3D box pasted into frames 56..79 at a fixed place in
// the scene, and the fail-safes: a frame that cannot be tracked, a hand passing through, a scene
// that changed since the capture, diminishing switched off.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <string>
#include <memory>
#include <optional>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "algo/capture/capture_session.h"
#include "algo/capture/offline_build.h"
#include "algo/diminish/diminish_pipeline.h"
#include "algo/diminish/roi.h"
#include "algo/eval/box_placement.h"
#include "algo/eval/dr_metrics.h"
#include "algo/eval/occluder.h"
#include "config/settings.h"
#include "hal/camera/datasets/readers.h"
#include "tests/unit/diminish/test_tracking_data.h"
#include "tests/unit/render/gpu_test_support.h"
#include "tests/unit/support/model_cache.h"

using namespace diminish;
using namespace diminish::test;

namespace {

constexpr int kCaptureEnd = 56;  // frames 0..55 pre-observed, 56..79 diminished

struct HeldOut {
  std::shared_ptr<const TexturedModel> model;
  CameraIntrinsics camera;
  std::vector<cv::Mat> clean;                // frames 56..79 as recorded
  std::vector<std::optional<WorldToCamera>> clean_poses;  // tracked by the pipeline on the clean frames
  eval::BoxOccluder box;
  std::vector<cv::Mat> occluded, box_masks;  // the box pasted; its mask in the undistorted view
  std::string why_not;
};

ImageFrame frameOf(const cv::Mat& image, size_t i) {
  ImageFrame f;
  f.image = image;
  f.sequence = i;
  f.source_index = int64_t(kCaptureEnd + i);
  return f;
}

const HeldOut& heldOut() {
  static HeldOut h = [] {
    HeldOut h;
    const CubeVideo video = loadCubeVideo();
    if (!video.why_not.empty()) {
      h.why_not = video.why_not;
      return h;
    }
    if (const Result<void> current = gpuContext().makeCurrent(); !current) {
      h.why_not = current.error();
      return h;
    }
    h.camera = video.intrinsics;
    // Captured once per build of this test, saved with its relocalization features and loaded by
    // its other processes (model_cache.h).
    h.model = std::make_shared<const TexturedModel>(test::cachedModel(
        "cube-capture-56", DiminishOptions{}.tracking, [&] { return captureCubeFrames(video, kCaptureEnd); }));
    for (size_t i = kCaptureEnd; i < video.frames.size(); ++i) h.clean.push_back(video.frames[i]);
    // A clean pass gives the poses the box is pasted with, and the surface it stands on.
    DiminishPipeline clean(h.model, h.camera, DiminishOptions{}, RenderSettings{});
    cv::Mat out;
    std::optional<Roi> base;
    for (size_t i = 0; i < h.clean.size(); ++i) {
      const DiminishFrameResult r = clean.process(frameOf(h.clean[i], i), out);
      h.clean_poses.push_back(r.pose);
      if (r.pose && !base) base = clean.placeRoi({270, 200}, 35, 90);
    }
    if (!base) {
      h.why_not = "the clean pass placed no box";
      return h;
    }
    h.box = eval::boxFacing(h.clean_poses.front().value_or(WorldToCamera{}), base->base_centre, base->axis, 2 * base->radius,
                            1.4 * base->radius, base->height);
    const CameraIntrinsics view = h.camera.withoutDistortion();
    for (size_t i = 0; i < h.clean.size(); ++i) {
      cv::Mat occluded = h.clean[i].clone(), raw_mask, mask, scratch = cv::Mat::zeros(view.height, view.width, CV_8U);
      if (h.clean_poses[i]) {
        eval::renderOccluder(h.box, *h.clean_poses[i], h.camera, occluded, raw_mask);
        eval::renderOccluder(h.box, *h.clean_poses[i], view, scratch, mask);
      } else {
        mask = cv::Mat::zeros(view.height, view.width, CV_8U);
      }
      h.occluded.push_back(occluded);
      h.box_masks.push_back(mask);
    }
    return h;
  }();
  return h;
}

class DiminishLoop : public ::testing::Test {
 protected:
  void SetUp() override {
    const HeldOut& h = heldOut();
    if (!h.why_not.empty()) GTEST_SKIP() << h.why_not;
    const Result<void> current = gpuContext().makeCurrent();
    ASSERT_TRUE(current) << current.error();
    undistort_.emplace(h.camera);
  }
  cv::Mat undistorted(const cv::Mat& raw) {
    cv::Mat out, bgr;
    undistort_->undistort(raw, out);
    cv::cvtColor(out, bgr, cv::COLOR_GRAY2BGR);
    return bgr;
  }
  std::optional<ImageUndistorter> undistort_;
};

}  // namespace

TEST_F(DiminishLoop, RemovesAPastedBoxAndRestoresTheSceneBehindIt) {
  const HeldOut& h = heldOut();
  DiminishPipeline pipeline(h.model, h.camera, DiminishOptions{}, RenderSettings{});
  pipeline.setRois({eval::boundingCylinder(h.box, 0.15)});
  eval::RestorationScorer output_score, input_score;
  cv::Mat out;
  size_t diminished = 0, untracked = 0;
  for (size_t i = 0; i < h.occluded.size(); ++i) {
    const DiminishFrameResult r = pipeline.process(frameOf(h.occluded[i], i), out);
    ASSERT_EQ(out.size(), cv::Size(h.camera.width, h.camera.height));
    if (!r.pose) ++untracked;
    if (r.diminished) ++diminished;
    if (cv::countNonZero(h.box_masks[i]) == 0) continue;
    const cv::Mat truth = undistorted(h.clean[i]);
    output_score.add(out, truth, h.box_masks[i]);
    input_score.add(undistorted(h.occluded[i]), truth, h.box_masks[i]);
  }
  const auto restored = output_score.result(), input = input_score.result();
  std::printf("cube 56..79: box PSNR %.2f dB (input %.2f dB), SSIM %.3f; %zu diminished, %zu untracked\n", restored.psnr_mask,
              input.psnr_mask, restored.ssim_mask, diminished, untracked);
  EXPECT_LE(untracked, 1u);  // at most the first frame, while relocalizing
  EXPECT_GE(diminished, h.occluded.size() - 1);
  EXPECT_GT(restored.psnr_mask, 20.0);
  EXPECT_GT(restored.psnr_mask, input.psnr_mask + 10.0);
  EXPECT_GT(restored.ssim_mask, 0.8);
}

TEST_F(DiminishLoop, PassesTheLiveFrameThroughWhileLostAndRecovers) {
  const HeldOut& h = heldOut();
  DiminishPipeline pipeline(h.model, h.camera, DiminishOptions{}, RenderSettings{});
  pipeline.setRois({eval::boundingCylinder(h.box, 0.15)});
  cv::Mat out, noise(h.camera.height, h.camera.width, CV_8U);
  cv::RNG rng(7);
  size_t after_noise_lost = 0;
  for (size_t i = 0; i < h.occluded.size(); ++i) {
    const bool unrelated = i >= 8 && i < 11;  // the camera turned away
    if (unrelated) rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
    const DiminishFrameResult r = pipeline.process(frameOf(unrelated ? noise : h.occluded[i], i), out);
    if (unrelated) {
      EXPECT_FALSE(r.diminished) << "frame " << i;
      EXPECT_EQ(r.state, DiminishState::Relocalizing);
      EXPECT_EQ(cv::norm(out, pipeline.undistorted(), cv::NORM_INF), 0) << "a lost frame must be the live frame";
      EXPECT_STRNE(r.tracking.failure, "");
    } else if (i >= 11 && !r.pose) {
      ++after_noise_lost;
    }
  }
  EXPECT_LE(after_noise_lost, 1u) << "relocalization should bring the pose back at once";
  EXPECT_EQ(pipeline.state(), DiminishState::Tracking);
}

TEST_F(DiminishLoop, AHandPassingThroughDoesNotBreakTracking) {
  const HeldOut& h = heldOut();
  DiminishPipeline pipeline(h.model, h.camera, DiminishOptions{}, RenderSettings{});
  pipeline.setRois({eval::boundingCylinder(h.box, 0.15)});
  cv::Mat out;
  size_t lost = 0;
  for (size_t i = 0; i < h.occluded.size(); ++i) {
    cv::Mat frame = h.occluded[i].clone();
    if (i >= 6 && i < 14) {  // a dark "hand" sweeps across the left of the image, outside the ROI
      const int x = int(20 + 15 * (i - 6));
      cv::ellipse(frame, {x, 150}, {45, 90}, 20, 0, 360, cv::Scalar(40), cv::FILLED);
    }
    const DiminishFrameResult r = pipeline.process(frameOf(frame, i), out);
    if (i > 0 && !r.pose) ++lost;
  }
  EXPECT_EQ(lost, 0u);
}

namespace {
// The held-out cube frames with the ring around the ROI turned upside down in frames [6, 16)
// (something moved around the object since the capture); each frame's state.
std::vector<DiminishState> statesAroundAChange(const HeldOut& h, const DiminishOptions& options) {
  DiminishPipeline pipeline(h.model, h.camera, options, RenderSettings{});
  const Roi roi = eval::boundingCylinder(h.box, 0.15);
  pipeline.setRois({roi});
  const CameraIntrinsics view = h.camera.withoutDistortion();
  cv::Mat out;
  std::vector<DiminishState> states;
  for (size_t i = 0; i < h.clean.size(); ++i) {
    cv::Mat frame = h.clean[i].clone();
    const bool changed = i >= 6 && i < 16;  // something moved around the object since the capture
    if (changed && h.clean_poses[i]) {
      cv::Mat ring = cv::Mat::zeros(view.height, view.width, CV_8U);
      rasterizeRoi(roi, *h.clean_poses[i], view, ring);
      cv::dilate(ring, ring, cv::getStructuringElement(cv::MORPH_RECT, {81, 81}));
      cv::Mat flipped;
      cv::flip(frame, flipped, -1);
      flipped.copyTo(frame, ring);
    }
    const DiminishFrameResult r = pipeline.process(frameOf(frame, i), out);
    states.push_back(r.state);
    if (r.state == DiminishState::StaleModel) {
      EXPECT_FALSE(r.diminished);
      EXPECT_EQ(cv::norm(out, pipeline.undistorted(), cv::NORM_INF), 0);
    }
  }
  return states;
}

void expectTheChangeNoticedAndGone(const std::vector<DiminishState>& states, const DiminishOptions& options) {
  const auto stale_at = std::find(states.begin(), states.end(), DiminishState::StaleModel);
  ASSERT_NE(stale_at, states.end()) << "the changed scene was never noticed";
  EXPECT_LE(stale_at - states.begin(), 6 + options.stale_frames + 1);
  EXPECT_EQ(states.back(), DiminishState::Tracking) << "the model matches again once the change is gone";
  EXPECT_EQ(std::count(states.begin(), states.begin() + 6, DiminishState::StaleModel), 0);
}
}  // namespace

TEST_F(DiminishLoop, AStaleModelFallsBackToTheLiveFrameAndRecovers) {
  DiminishOptions options;
  options.stale_frames = 4;
  expectTheChangeNoticedAndGone(statesAroundAChange(heldOut(), options), options);
}

// The bound is learned from the first frames: with no floor, the cube's own residual around the
// ROI (0.05-0.1 in the first frames, up to 0.25 after the change) is not a stale model, while the
// change (0.9) still is. A fixed bound of stale_fraction = 0 would call every frame stale.
TEST_F(DiminishLoop, TheStaleBoundIsLearnedFromTheFirstFramesDiminished) {
  DiminishOptions options;
  options.stale_frames = 4;
  options.stale_fraction = 0;
  options.stale_margin = 0.3;
  expectTheChangeNoticedAndGone(statesAroundAChange(heldOut(), options), options);
}

TEST_F(DiminishLoop, SwitchedOffItOnlyUndistorts) {
  const HeldOut& h = heldOut();
  DiminishPipeline pipeline(h.model, h.camera, DiminishOptions{}, RenderSettings{});
  pipeline.setRois({eval::boundingCylinder(h.box, 0.15)});
  pipeline.setEnabled(false);
  cv::Mat out;
  const DiminishFrameResult r = pipeline.process(frameOf(h.occluded[3], 3), out);
  EXPECT_EQ(r.state, DiminishState::Off);
  EXPECT_FALSE(r.diminished);
  EXPECT_EQ(cv::norm(out, undistorted(h.occluded[3]), cv::NORM_INF), 0);
  pipeline.setEnabled(true);
  for (size_t i = 4; i < 8; ++i) pipeline.process(frameOf(h.occluded[i], i), out);
  EXPECT_EQ(pipeline.state(), DiminishState::Tracking);
}

TEST_F(DiminishLoop, RefusesBadInput) {
  const HeldOut& h = heldOut();
  DiminishPipeline pipeline(h.model, h.camera, DiminishOptions{}, RenderSettings{});
  cv::Mat out, small(100, 100, CV_8U, cv::Scalar(0));
  EXPECT_THROW(pipeline.process(frameOf(small, 0), out), std::invalid_argument);
  Roi bad;
  bad.radius = -1;
  EXPECT_THROW(pipeline.setRois({bad}), std::invalid_argument);
  EXPECT_THROW(DiminishPipeline(std::make_shared<const TexturedModel>(), h.camera, DiminishOptions{}, RenderSettings{}),
               std::invalid_argument);
  EXPECT_THROW(DiminishPipeline(nullptr, h.camera, DiminishOptions{}, RenderSettings{}), std::invalid_argument);
  RenderSettings lagging;
  lagging.readback_pbo = true;
  EXPECT_THROW(DiminishPipeline(h.model, h.camera, DiminishOptions{}, lagging), std::invalid_argument);
}

// The next frame's tracking reference prepared on the worker while this frame is composited
// (the default) against preparing it in line; with the IBR drawn at half size the reference is
// made from that image directly. Frames 8-10 are noise (lost, then relocalized) and diminishing is
// switched off and on at 14-15, so that every path that starts, uses or drops a reference runs:
// every other frame must be tracked (a reference missing or left over from an earlier frame
// fails the frame or sends it to relocalization), to the in-line poses. Not to the bit: the
// second of two pipelines on the same frames differs from the first in the last digits from the
// first relocalization on, whatever their options (measured: two in-line pipelines differ by the
// same 0.025 degrees at most as these two do).
TEST_F(DiminishLoop, TheTrackingReferenceOnAWorkerTracksAsInLine) {
  const HeldOut& h = heldOut();
  cv::Mat noise(h.camera.height, h.camera.width, CV_8U);
  cv::RNG(11).fill(noise, cv::RNG::UNIFORM, 0, 256);
  for (const int scale : {1, 2}) {
    DiminishOptions in_line, background;
    in_line.background_tracking_reference = false;
    in_line.render_downscale = background.render_downscale = scale;
    in_line.tracking_downscale = background.tracking_downscale = scale;
    DiminishPipeline a(h.model, h.camera, in_line, RenderSettings{}), b(h.model, h.camera, background, RenderSettings{});
    for (DiminishPipeline* p : {&a, &b}) p->setRois({eval::boundingCylinder(h.box, 0.15)});
    cv::Mat out_a, out_b;
    double worst_deg = 0, worst_centre = 0, worst_mean_grey = 0;
    for (size_t i = 0; i < h.occluded.size(); ++i) {
      if (i == 14)
        for (DiminishPipeline* p : {&a, &b}) p->setEnabled(false);
      if (i == 15)
        for (DiminishPipeline* p : {&a, &b}) p->setEnabled(true);
      const bool noisy = i >= 8 && i < 11, fresh = i == 0 || i == 11 || i == 15;  // no pose to track from
      const DiminishFrameResult ra = a.process(frameOf(noisy ? noise : h.occluded[i], i), out_a);
      const DiminishFrameResult rb = b.process(frameOf(noisy ? noise : h.occluded[i], i), out_b);
      const std::string at = "scale " + std::to_string(scale) + " frame " + std::to_string(i);
      EXPECT_EQ(ra.state, rb.state) << at;
      if (noisy || i == 14) {
        EXPECT_FALSE(rb.pose) << at;
        continue;
      }
      ASSERT_TRUE(ra.pose && rb.pose) << at << ": " << ra.tracking.failure << " / " << rb.tracking.failure;
      if (!fresh) {
        EXPECT_FALSE(rb.relocalized) << at << ": not tracked (" << rb.tracking.failure << ")";
        EXPECT_FALSE(ra.relocalized) << at << ": not tracked (" << ra.tracking.failure << ")";
      }
      worst_deg = std::max(worst_deg, rotationAngleBetween(ra.pose->rotation, rb.pose->rotation) * 180 / M_PI);
      worst_centre = std::max(worst_centre, (ra.pose->cameraCentre() - rb.pose->cameraCentre()).norm());
      cv::Mat difference;
      cv::absdiff(out_a, out_b, difference);
      worst_mean_grey = std::max(worst_mean_grey, cv::mean(difference, h.box_masks[i])[0]);
      EXPECT_EQ(ra.diminished, rb.diminished) << at;
    }
    std::printf("scale %d: worker against in line: at most %.5f deg, %.6f apart, %.3f grey levels inside the box\n", scale,
                worst_deg, worst_centre, worst_mean_grey);
    EXPECT_LT(worst_deg, 0.05) << "scale " << scale;
    EXPECT_LT(worst_centre, 0.001) << "scale " << scale;  // the scene is about 0.5 across
    EXPECT_LT(worst_mean_grey, 1.0) << "scale " << scale;
  }
}

// background_relocalization: a frame without a pose is handed to the worker and passes through,
// as every frame does while the worker runs; the first frame after it draws the IBR at the pose
// found (still passing through) and the next one tracks from there, to the clean pass's pose.
// A relocalization the worker had not finished when diminishing was switched off is dropped, not
// taken up later. Ordered by waitRelocalization(), not by time.
TEST_F(DiminishLoop, RelocalizesOnAWorkerWhileTheFramesPassThrough) {
  const HeldOut& h = heldOut();
  DiminishOptions options;
  options.background_relocalization = true;
  DiminishPipeline pipeline(h.model, h.camera, options, RenderSettings{});
  pipeline.setRois({eval::boundingCylinder(h.box, 0.15)});
  cv::Mat out, noise(h.camera.height, h.camera.width, CV_8U);
  cv::RNG(5).fill(noise, cv::RNG::UNIFORM, 0, 256);
  const auto passed_through = [&](const DiminishFrameResult& r, const std::string& at) {
    EXPECT_FALSE(r.pose) << at;
    EXPECT_FALSE(r.diminished) << at;
    EXPECT_EQ(r.state, DiminishState::Relocalizing) << at;
    EXPECT_EQ(cv::norm(out, pipeline.undistorted(), cv::NORM_INF), 0) << at << ": not the live frame";
  };
  const auto close_to_clean = [&](const DiminishFrameResult& r, size_t i) {
    ASSERT_TRUE(r.pose && h.clean_poses[i]) << "frame " << i << ": " << r.tracking.failure;
    EXPECT_LT(rotationAngleBetween(r.pose->rotation, h.clean_poses[i]->rotation) * 180 / M_PI, 0.5) << "frame " << i;
    EXPECT_LT((r.pose->cameraCentre() - h.clean_poses[i]->cameraCentre()).norm(), 0.01) << "frame " << i;
  };

  // No pose: frame 0 starts a relocalization; frame 1, taken at once, passes through whether or
  // not the worker is done with frame 0.
  DiminishFrameResult r = pipeline.process(frameOf(h.occluded[0], 0), out);
  EXPECT_TRUE(r.relocalization_pending);
  EXPECT_FALSE(r.relocalized);
  passed_through(r, "frame 0");
  r = pipeline.process(frameOf(h.occluded[1], 1), out);
  passed_through(r, "frame 1");
  pipeline.waitRelocalization();
  size_t i = 2;
  if (!r.relocalized) {  // frame 1 found the worker still at frame 0: frame 2 takes its pose up
    r = pipeline.process(frameOf(h.occluded[i], i), out);
    EXPECT_TRUE(r.relocalized) << r.tracking.failure;
    EXPECT_FALSE(r.relocalization_pending);
    passed_through(r, "frame 2");
    ++i;
  }
  r = pipeline.process(frameOf(h.occluded[i], i), out);  // tracked from the IBR at frame 0's pose
  EXPECT_FALSE(r.relocalized);
  EXPECT_TRUE(r.diminished) << "frame " << i << ": " << r.tracking.failure;
  EXPECT_EQ(r.state, DiminishState::Tracking);
  close_to_clean(r, i);

  // Lost (the camera turned away): the noise frame goes to the worker, which finds nothing; the
  // next frame starts another, which finds frame 9's pose; frame 10 takes it up, 11 tracks.
  r = pipeline.process(frameOf(noise, 8), out);
  EXPECT_TRUE(r.relocalization_pending);
  passed_through(r, "noise");
  pipeline.waitRelocalization();
  r = pipeline.process(frameOf(h.occluded[9], 9), out);
  EXPECT_FALSE(r.relocalized) << "a pose found in noise";
  EXPECT_STRNE(r.tracking.failure, "") << "the failed relocalization's reason";
  EXPECT_TRUE(r.relocalization_pending) << "frame 9 went to the worker";
  passed_through(r, "frame 9");
  pipeline.waitRelocalization();
  r = pipeline.process(frameOf(h.occluded[10], 10), out);
  EXPECT_TRUE(r.relocalized) << r.tracking.failure;
  EXPECT_GT(r.times.relocalization_background, 0);
  passed_through(r, "frame 10");
  r = pipeline.process(frameOf(h.occluded[11], 11), out);
  EXPECT_TRUE(r.diminished) << r.tracking.failure;
  close_to_clean(r, 11);

  // Switched off while the worker relocalizes a frame it would find: switched on again, the next
  // frame starts afresh instead of taking up the pose found for a frame from before; reset() the same.
  pipeline.reset();
  r = pipeline.process(frameOf(h.occluded[12], 12), out);
  EXPECT_TRUE(r.relocalization_pending);
  pipeline.setEnabled(false);
  pipeline.setEnabled(true);
  r = pipeline.process(frameOf(h.occluded[13], 13), out);
  EXPECT_FALSE(r.relocalized);
  EXPECT_TRUE(r.relocalization_pending);
  pipeline.reset();  // waits for it and drops it likewise
  r = pipeline.process(frameOf(h.occluded[14], 14), out);
  EXPECT_FALSE(r.relocalized);
  EXPECT_TRUE(r.relocalization_pending);
  pipeline.waitRelocalization();
  r = pipeline.process(frameOf(h.occluded[15], 15), out);
  EXPECT_TRUE(r.relocalized);
  r = pipeline.process(frameOf(h.occluded[16], 16), out);
  EXPECT_TRUE(r.diminished) << r.tracking.failure;
  close_to_clean(r, 16);
}

TEST_F(DiminishLoop, KeepsItsModelAlive) {
  const HeldOut& h = heldOut();
  auto model = std::make_shared<const TexturedModel>(*h.model);
  const std::weak_ptr<const TexturedModel> watch = model;
  {
    DiminishPipeline pipeline(std::move(model), h.camera, DiminishOptions{}, RenderSettings{});
    ASSERT_FALSE(watch.expired()) << "the pipeline let go of the model it renders";
    cv::Mat out;
    for (size_t i = 0; i < 3; ++i) pipeline.process(frameOf(h.clean[i], i), out);
    EXPECT_EQ(out.size(), cv::Size(h.camera.width, h.camera.height));
  }
  EXPECT_TRUE(watch.expired()) << "the model outlived the pipeline that alone held it";
}

// Stills far from the keyframes (Middlebury dino, views 36-41 held out, the model built offline
// from the other 42): view 38 is three ring steps from the nearest keyframe and finds too few
// matches in the model alone, but one step from view 37, which the loop has just relocalized. A
// relocalized frame joins the next relocalization as one more keyframe at the model's depth.
TEST(DiminishStills, ARelocalizedViewLeadsToTheNextOne) {
  const std::string par = std::string(DIMINISH_SHARED_DIR) + "/data/dino/dino_par.txt";
  const auto dataset = hal::readMiddlebury(par);
  if (!dataset) GTEST_SKIP() << "dino not in the shared data (" << par << ")";
  if (const Result<void> current = gpuContext().makeCurrent(); !current) GTEST_SKIP() << current.error();
  std::vector<cv::Mat> images;
  for (const auto& v : dataset->views) images.push_back(cv::imread(v.image_path.string(), cv::IMREAD_COLOR));
  std::vector<PosedImage> training;
  for (int i = 0; i < int(images.size()); ++i)
    if (i < 36 || i > 41)
      training.push_back({images[size_t(i)], *dataset->intrinsicsOf(size_t(i)), *dataset->views[size_t(i)].ground_truth, 0,
                          dataset->views[size_t(i)].name});
  const OfflineResult built = buildFromPosedImages(training, loadSettings("").capture);
  ASSERT_TRUE(built.message.empty()) << built.message;
  const auto model = std::make_shared<const TexturedModel>(built.model);
  const WorldToCamera& truth = *dataset->views[38].ground_truth;
  std::vector<double> depths;
  for (const auto& v : model->vertices)
    if (const double z = truth.apply(v.cast<double>()).z(); z > 0) depths.push_back(z);
  std::nth_element(depths.begin(), depths.begin() + std::ptrdiff_t(depths.size() / 2), depths.end());
  const double depth = depths[depths.size() / 2];

  for (const bool remember : {false, true}) {
    DiminishOptions options;
    options.remember_relocalized_frames = remember;
    DiminishPipeline pipeline(model, *dataset->intrinsicsOf(36), options, RenderSettings{});
    cv::Mat out;
    std::optional<WorldToCamera> view_37, view_38;
    for (int i = 36; i <= 38; ++i) {
      ImageFrame frame;
      frame.image = images[size_t(i)];
      frame.sequence = uint64_t(i);
      frame.source_index = i;
      const DiminishFrameResult r = pipeline.process(frame, out);
      if (i == 37) view_37 = r.pose;
      if (i == 38) view_38 = r.pose;
    }
    ASSERT_TRUE(view_37) << "view 37, two steps from keyframe 35, is found from the model alone";
    if (!remember) {
      // Measured: 11-20 matches to the model, refused. If this starts to pass, the model alone
      // finds view 38 and this test no longer shows the registered frame's part.
      EXPECT_FALSE(view_38) << "view 38 was found from the model alone";
      continue;
    }
    ASSERT_TRUE(view_38) << "view 38 not found through view 37";
    const double rotation_deg = rotationAngleBetween(view_38->rotation, truth.rotation) * 180 / M_PI;
    const double centre = (view_38->cameraCentre() - truth.cameraCentre()).norm() / depth;
    EXPECT_LE(rotation_deg, 1.0);
    EXPECT_LE(centre, 0.02);
  }
}

// Live on a model that covers little of the frame: KITTI-07's street, captured on frames 60-159,
// drawn at the held-out frames 48-59 covers a tenth of the image, too little for tracking by
// synthesis (3-12 corners of the 30 it needs). Live, a relocalization runs on a worker and its
// pose is for a frame already gone; the next frame must track from there, so without another
// way to track, every frame fails, starts a relocalization and passes through: the model is never
// diminished. The points the relocalization matched, tracked from the frame it saw, carry the
// pose instead. Each relocalization here finishes before the next frame (waitRelocalization):
// the case most favourable to the pipeline without them.
TEST(DiminishLive, ASparseModelIsTrackedFromTheRelocalizationsMatches) {
  std::vector<std::filesystem::path> files;
  const std::filesystem::path dir = std::string(DIMINISH_SHARED_DIR) + "/data/kitti07/image_0";
  if (std::filesystem::is_directory(dir))
    for (const auto& entry : std::filesystem::directory_iterator(dir))
      if (entry.path().extension() == ".png") files.push_back(entry.path());
  std::sort(files.begin(), files.end());
  if (files.size() < 160) GTEST_SKIP() << "kitti07 not in the shared data (" << dir << ")";
  if (const Result<void> current = gpuContext().makeCurrent(); !current) GTEST_SKIP() << current.error();
  const CameraIntrinsics camera = CameraIntrinsics::pinhole(1226, 370, 707.0912, 707.0912, 601.8873, 183.1104);
  const auto frame = [&](int i) {
    ImageFrame f;
    f.image = cv::imread(files[size_t(i)].string(), cv::IMREAD_UNCHANGED);
    f.sequence = uint64_t(i);
    f.source_index = i;
    return f;
  };
  CaptureSession session(camera, loadSettings("").capture);
  for (int i = 60; i < 160; ++i) session.feed(frame(i));
  session.finish();
  ASSERT_GT(session.model().keyframes.size(), 10u);
  const auto model = std::make_shared<const TexturedModel>(session.model());
  Relocalizer inline_relocalizer{TrackingOptions{}};  // each frame's own pose, to compare with
  inline_relocalizer.build(*model);

  for (const bool matches : {false, true}) {
    DiminishOptions options;
    options.background_relocalization = true;
    options.track_matches_when_sparse = matches;
    DiminishPipeline pipeline(model, camera, options, RenderSettings{});
    cv::Mat out;
    int posed = 0, by_matches = 0, relocalized = 0;
    for (int i = 48; i < 60; ++i) {
      const ImageFrame f = frame(i);
      const DiminishFrameResult r = pipeline.process(f, out);
      pipeline.waitRelocalization();
      relocalized += r.relocalized;
      if (!r.pose) continue;
      ++posed;
      by_matches += r.tracked_matches;
      const TrackingResult own = inline_relocalizer.relocalize(f.image, camera, cv::Mat());  // KITTI is grey
      ASSERT_TRUE(own.ok) << "frame " << i << ": " << own.failure;
      EXPECT_LE(rotationAngleBetween(r.pose->rotation, own.pose.rotation) * 180 / M_PI, 1.0) << "frame " << i;
      EXPECT_LE((r.pose->cameraCentre() - own.pose.cameraCentre()).norm(), 0.05) << "frame " << i << " (median depth 1)";
    }
    std::printf("track_matches_when_sparse %d: %d of 12 frames posed, %d by matches, %d relocalizations taken up\n",
                int(matches), posed, by_matches, relocalized);
    if (!matches) {
      // If this starts to fail, tracking by synthesis holds on this model and the test no longer
      // shows what the matches are for.
      EXPECT_EQ(posed, 0) << "frames posed without the matches";
      continue;
    }
    EXPECT_GE(by_matches, 8) << "frames tracked by the relocalization's matches";
    EXPECT_EQ(by_matches, posed);
  }
}
