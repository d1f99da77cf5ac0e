#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "tools/synth/synthetic_scene.h"

using namespace diminish;

namespace {

// Procedural textures, so the test does not depend on photographs being installed.
std::vector<cv::Mat> testTextures() {
  std::vector<cv::Mat> textures;
  cv::RNG rng(5);
  for (int i = 0; i < 4; ++i) {
    cv::Mat t(256, 256, CV_8UC3);
    rng.fill(t, cv::RNG::UNIFORM, 0, 255);
    cv::GaussianBlur(t, t, cv::Size(), 6);
    cv::normalize(t, t, 0, 255, cv::NORM_MINMAX);
    textures.push_back(t);
  }
  return textures;
}

double psnr(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask) {
  cv::Mat diff;
  cv::absdiff(a, b, diff);
  diff.convertTo(diff, CV_64FC3);
  diff = diff.mul(diff);
  const double mse = cv::mean(diff, mask)[0] / 3 + cv::mean(diff, mask)[1] / 3 + cv::mean(diff, mask)[2] / 3;
  return 10 * std::log10(255.0 * 255.0 / std::max(mse, 1e-12));
}

}  // namespace

TEST(SyntheticScene, LookAtFollowsOpenCVAxes) {
  const WorldToCamera pose = synth::lookAt({0, -2, 1}, {0, 0, 1});
  EXPECT_LT((pose.apply({0, 0, 1}) - Eigen::Vector3d(0, 0, 2)).norm(), 1e-12);  // target straight ahead
  EXPECT_GT(pose.apply({0.5, 0, 1}).x(), 0);  // world +x is image right
  EXPECT_LT(pose.apply({0, 0, 1.5}).y(), 0);  // world up is image up (y down)
}

TEST(SyntheticScene, SurfacePointsLookTheSameFromTwoViews) {
  // Photo-consistency: a point on the scene, projected with the known poses, has the same colour in
  // both renders. A wrong pose convention or ray direction in the generator would break it.
  const synth::Scene scene = synth::tabletopScene(testTextures());
  const auto camera = CameraIntrinsics::pinhole(320, 240, 260, 260, 159.5, 119.5);
  const auto path = synth::orbitPath({.frames = 10, .sweep_degrees = 20});
  const cv::Mat a = synth::renderView(scene, camera, path.front());
  const cv::Mat b = synth::renderView(scene, camera, path.back());
  int compared = 0;
  double total_error = 0, control_error = 0;
  const auto sample = [](const cv::Mat& img, const Eigen::Vector2d& q) {
    cv::Mat patch;
    cv::getRectSubPix(img, cv::Size(1, 1), cv::Point2f(q.x(), q.y()), patch, CV_32F);
    return cv::Vec3d(patch.at<cv::Vec3f>(0, 0));
  };
  for (double s = 0.3; s <= 0.7; s += 0.05)
    for (double t = 0.1; t <= 0.45; t += 0.05) {  // floor in front of the box (y < 0)
      const auto& floor = scene.quads[0];
      const Eigen::Vector3d p = floor.origin + s * floor.u_edge + t * floor.v_edge;
      const Eigen::Vector2d pa = camera.project(path.front().apply(p)), pb = camera.project(path.back().apply(p));
      const auto inside = [&](const Eigen::Vector2d& q) { return q.x() > 2 && q.y() > 2 && q.x() < 317 && q.y() < 237; };
      if (!inside(pa) || !inside(pb)) continue;
      total_error += cv::norm(sample(a, pa) - sample(b, pb));
      // Control: the same point 3 cm away in the second view must look different.
      const Eigen::Vector2d pc = camera.project(path.back().apply(p + Eigen::Vector3d(0.03, 0.0, 0)));
      control_error += cv::norm(sample(a, pa) - sample(b, pc));
      ++compared;
    }
  ASSERT_GT(compared, 20);
  EXPECT_LT(total_error / compared, 6.0);
  EXPECT_GT(control_error, 3 * total_error);
  // ...while the two images themselves differ (the camera really moved).
  EXPECT_GT(cv::norm(a, b, cv::NORM_L1) / a.total(), 10.0);
}

TEST(SyntheticScene, DistortedRenderUndistortsToThePinholeRender) {
  const synth::Scene scene = synth::tabletopScene(testTextures());
  auto camera = CameraIntrinsics::pinhole(320, 240, 260, 260, 159.5, 119.5);
  const WorldToCamera pose = synth::orbitPath({.frames = 1}).front();
  const cv::Mat pinhole = synth::renderView(scene, camera, pose);
  camera.distortion[0] = -0.25;
  const cv::Mat distorted = synth::renderView(scene, camera, pose);
  cv::Mat undistorted;
  ImageUndistorter(camera).undistort(distorted, undistorted);
  cv::Mat centre(pinhole.size(), CV_8UC1, cv::Scalar(0));
  cv::rectangle(centre, cv::Rect(40, 30, 240, 180), cv::Scalar(255), cv::FILLED);
  EXPECT_GT(psnr(pinhole, undistorted, centre), 25.0);
  EXPECT_LT(psnr(pinhole, distorted, centre), psnr(pinhole, undistorted, centre) - 5.0);  // distortion was visible
}
