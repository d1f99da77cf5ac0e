// Section 5 through the GPU renderer: the ratios PhotometricRegistration measures are drawn by
// IbrRenderer::setColourRatios into the next frame's IBR, so the loop only converges when both
// agree on what a ratio is (R, G, B against B, G, R images) and how it spreads over a triangle.
// Then region blending (4.2) with the corrected IBR removes an object without a colour seam.
#include <cstdio>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "algo/diminish/compositor.h"
#include "algo/diminish/photometric_registration.h"
#include "algo/diminish/roi.h"
#include "algo/render/ibr_renderer.h"
#include "algo/render/synthetic_model.h"
#include "tests/unit/render/gpu_test_support.h"

using namespace diminish;

namespace {

class PhotometricGpuTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const Result<void> current = test::gpuContext().makeCurrent();
    ASSERT_TRUE(current) << current.error();
  }
};

// live = IBR x gain (gain R, G, B), then an object the model never saw painted over the ROI.
cv::Mat liveWithObject(const cv::Mat& ibr_bgra, const ColourRatio& gain, const cv::Mat& roi_mask, cv::Mat* without_object) {
  cv::Mat live;
  cv::cvtColor(ibr_bgra, live, cv::COLOR_BGRA2BGR);
  cv::multiply(live, cv::Scalar(gain[2], gain[1], gain[0]), live);
  if (without_object) live.copyTo(*without_object);
  live.setTo(cv::Scalar(40, 230, 250), roi_mask);
  return live;
}

}  // namespace

TEST_F(PhotometricGpuTest, RatiosDrawnByTheRendererConvergeToTheLiveGain) {
  synthetic::HeightFieldOptions options;
  options.grid = 20;
  options.cameras = 16;
  options.seed = 3;
  const synthetic::Scene scene = synthetic::makeHeightField(options);
  IbrRenderer renderer;
  renderer.setModel(scene.model);
  const CameraIntrinsics view = CameraIntrinsics::pinhole(640, 480, 640, 640, 319.5, 239.5);
  const WorldToCamera pose = synthetic::capPose(2.4, 12, 33);
  renderer.setSettings(RenderSettings{});
  renderer.prefetch(pose, view);
  IbrFrame frame;
  renderer.render(pose, view, frame);
  ASSERT_EQ(frame.colour.size(), cv::Size(640, 480));

  Roi object;
  object.base_centre = {0.1, 0.1, -0.15};
  object.radius = 0.2;
  object.height = 0.4;
  RoiCompositor compositor;
  compositor.buildMask({object}, pose, frame.intrinsics);
  ASSERT_FALSE(compositor.empty());
  const ColourRatio gain(0.7f, 0.9f, 1.2f);
  cv::Mat truth;  // what the camera would see without the object
  const cv::Mat live = liveWithObject(frame.colour, gain, compositor.mask(), &truth);
  const RoiCompositor::Residual before = compositor.surroundResidual(live, frame.colour);

  PhotometricRegistration registration;
  registration.setModel(scene.model);
  for (int i = 0; i < 15; ++i) {
    renderer.setColourRatios(registration.ratios());
    renderer.render(pose, view, frame);
    registration.update(live, frame.colour, frame.depth, compositor.mask(), pose, frame.intrinsics);
  }
  renderer.setColourRatios(registration.ratios());
  renderer.render(pose, view, frame);
  const RoiCompositor::Residual after = compositor.surroundResidual(live, frame.colour);

  double measured_error = 0, roi_error = 0;
  size_t in_roi = 0;
  for (size_t v = 0; v < scene.model.vertices.size(); ++v) {
    const double error = (registration.ratios()[v] - gain).cwiseAbs().maxCoeff();
    if (registration.measuredChannels()[v] == 7) measured_error = std::max(measured_error, error);
    const Eigen::Vector3d c = pose.apply(scene.model.vertices[v].cast<double>());
    const Eigen::Vector2d px = frame.intrinsics.project(c);
    const int x = int(std::lround(px.x())), y = int(std::lround(px.y()));
    if (c.z() > 0 && x >= 0 && y >= 0 && x < 640 && y < 480 && compositor.mask().at<uint8_t>(y, x)) {
      ++in_roi;
      roi_error = std::max(roi_error, error);
    }
  }
  cv::Mat out, difference;
  compositor.composite(live, frame.colour, out);
  cv::absdiff(out, truth, difference);
  const double restored = cv::mean(difference, compositor.mask())[0] + cv::mean(difference, compositor.mask())[1] +
                          cv::mean(difference, compositor.mask())[2];
  std::printf("GPU loop: %zu measured, worst |ratio - gain| measured %.4f, in the ROI (%zu vertices) %.4f; ring residual "
              "%.2f -> %.2f grey levels (outliers %.3f -> %.3f); restored ROI off the truth by %.2f (sum of channel means)\n",
              registration.stats().measured, measured_error, in_roi, roi_error, before.mean_abs, after.mean_abs,
              before.outlier_fraction, after.outlier_fraction, restored);
  EXPECT_GT(registration.stats().measured, 150u);
  EXPECT_GE(in_roi, 4u);
  EXPECT_LT(measured_error, 0.02);
  EXPECT_LT(roi_error, 0.03);
  EXPECT_GT(before.mean_abs, 8.0);
  EXPECT_LT(after.mean_abs, 1.5);
  EXPECT_LT(restored, 6.0);
}
