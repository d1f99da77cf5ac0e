// Diminishing with a still camera's model (issue 20): captured on the ViSP cube's still part
// (frames 0-11), a textured patch pasted into the held-out still frames 12-16 and removed, with the
// camera as it was and knocked a few pixels aside; under a lighting change, the colour ratios.
#include <optional>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "algo/capture/capture_session.h"
#include "algo/diminish/diminish_pipeline.h"
#include "algo/eval/dr_metrics.h"
#include "algo/eval/occluder.h"
#include "tests/unit/diminish/test_tracking_data.h"
#include "tests/unit/render/gpu_test_support.h"

using namespace diminish;
using namespace diminish::test;

namespace {

constexpr int kCaptureEnd = 12, kHeldEnd = 17;
const cv::Rect kPatch(170, 110, 60, 56);  // in the recorded frame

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

  // Frames 12-16 moved by `shift` pixels (a knocked camera), each lit with `gain` (1: unchanged),
  // a patch pasted and removed.
  Scores run(cv::Point2d shift, double gain) {
    DiminishPipeline pipeline(model_, video_.intrinsics, DiminishOptions{}, RenderSettings{});
    const cv::Mat texture = eval::makeOccluderTexture(64, 5);
    cv::Mat patch;
    cv::cvtColor(texture(cv::Rect(0, 0, kPatch.width, kPatch.height)), patch, cv::COLOR_BGR2GRAY);
    Scores s;
    eval::RestorationScorer out_score, telea_score;
    cv::Mat out;
    for (int i = kCaptureEnd; i < kHeldEnd; ++i) {
      cv::Mat clean;
      cv::warpAffine(video_.frames[size_t(i)], clean, cv::Matx23d(1, 0, shift.x, 0, 1, shift.y),
                     video_.frames[size_t(i)].size(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
      clean.convertTo(clean, -1, gain);
      cv::Mat occluded = clean.clone(), raw_mask = cv::Mat::zeros(clean.size(), CV_8U);
      patch.copyTo(occluded(kPatch));
      raw_mask(kPatch).setTo(255);
      ImageFrame f;
      f.image = occluded;
      f.sequence = uint64_t(i);
      f.source_index = i;
      const DiminishFrameResult r = pipeline.process(f, out);
      if (!r.pose) ++s.lost;
      if (r.diminished) ++s.diminished_frames;
      if (pipeline.rois().empty() && r.pose) {
        // The ROI as an installer places it: a click at the patch's foot on the preview.
        const cv::Point2f foot(kPatch.x + kPatch.width / 2.0f, kPatch.y + kPatch.height + 4.0f);
        const std::optional<CylinderRoi> roi = pipeline.placeRoi(foot, kPatch.width / 2.0 + 8, kPatch.height + 14);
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
      out_score.add(out, truth_bgr, mask);
      telea_score.add(telea, truth_bgr, mask);
    }
    s.diminished = out_score.result();
    s.telea = telea_score.result();
    std::printf("still camera, shift (%.0f, %.0f) px, gain %.2f: diminished %.2f dB, Telea %.2f dB, lost %zu, diminished %zu\n",
                shift.x, shift.y, gain, s.diminished.psnr_mask, s.telea.psnr_mask, s.lost, s.diminished_frames);
    return s;
  }

  CubeVideo video_;
  std::shared_ptr<const TexturedModel> model_;
  std::optional<ImageUndistorter> undistort_;
};

}  // namespace

TEST_F(StillCameraDiminish, RemovesAPatchFarBetterThanInpainting) {
  const Scores s = run({0, 0}, 1.0);
  EXPECT_EQ(s.lost, 0u);
  EXPECT_EQ(s.diminished_frames, size_t(kHeldEnd - kCaptureEnd - 1));  // all but the frame the ROI was placed on
  EXPECT_GT(s.diminished.psnr_mask, s.telea.psnr_mask + 6);
}

TEST_F(StillCameraDiminish, AKnockedCameraIsFollowedAsThePlanesHomography) {
  const Scores s = run({4, 3}, 1.0);
  EXPECT_EQ(s.lost, 0u);
  EXPECT_GT(s.diminished.psnr_mask, s.telea.psnr_mask + 6);
}

TEST_F(StillCameraDiminish, TheColourRatiosFollowALightingChange) {
  const Scores lit = run({0, 0}, 0.8);
  EXPECT_EQ(lit.lost, 0u);
  EXPECT_GT(lit.diminished.psnr_mask, lit.telea.psnr_mask + 6);
}
