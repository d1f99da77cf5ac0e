#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "algo/core/camera_intrinsics.h"

using diminish::CameraIntrinsics;

namespace {

CameraIntrinsics distortedCamera() {
  auto c = CameraIntrinsics::pinhole(640, 480, 520.0, 515.0, 318.5, 242.25);
  c.distortion = {-0.28, 0.09, 0.0012, -0.0007, -0.012, 0, 0, 0};
  return c;
}

}  // namespace

TEST(CameraIntrinsics, ProjectMatchesOpenCV) {
  const CameraIntrinsics cam = distortedCamera();
  std::vector<cv::Point3d> points{{0.1, -0.2, 1.5}, {-0.5, 0.4, 2.0}, {0.0, 0.0, 3.0}, {0.6, 0.45, 1.0}};
  std::vector<cv::Point2d> expected;
  cv::projectPoints(points, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), cam.cameraMatrix(),
                    cam.distortionCoefficients(), expected);
  for (size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector2d p = cam.project({points[i].x, points[i].y, points[i].z});
    EXPECT_NEAR(p.x(), expected[i].x, 1e-9);
    EXPECT_NEAR(p.y(), expected[i].y, 1e-9);
  }
}

TEST(CameraIntrinsics, ProjectUnprojectRoundTripAcrossTheImage) {
  const CameraIntrinsics cam = distortedCamera();
  double worst = 0;
  for (int v = 0; v < cam.height; v += 40)
    for (int u = 0; u < cam.width; u += 40) {
      const Eigen::Vector2d pixel(u, v);
      const Eigen::Vector3d ray = cam.unproject(pixel);
      EXPECT_DOUBLE_EQ(ray.z(), 1.0);
      const Eigen::Vector2d back = cam.project(ray * 2.7);  // any depth on the ray
      worst = std::max(worst, (back - pixel).norm());
    }
  EXPECT_LT(worst, 1e-3);
}

TEST(CameraIntrinsics, PinholeUnprojectIsExactInverse) {
  const auto cam = CameraIntrinsics::pinhole(320, 240, 300, 310, 160, 120);
  const Eigen::Vector3d p(0.3, -0.1, 4.0);
  const Eigen::Vector3d ray = cam.unproject(cam.project(p));
  EXPECT_NEAR(ray.x(), p.x() / p.z(), 1e-12);
  EXPECT_NEAR(ray.y(), p.y() / p.z(), 1e-12);
}

TEST(CameraIntrinsics, UndistortPixelsGivesPinholeProjection) {
  const CameraIntrinsics cam = distortedCamera();
  const CameraIntrinsics ideal = cam.withoutDistortion();
  const Eigen::Vector3d p(-0.4, 0.3, 1.2);
  const Eigen::Vector2d distorted = cam.project(p);
  const auto undistorted = cam.undistortPixels({cv::Point2f(distorted.x(), distorted.y())});
  const Eigen::Vector2d expected = ideal.project(p);
  EXPECT_NEAR(undistorted[0].x, expected.x(), 1e-2);
  EXPECT_NEAR(undistorted[0].y, expected.y(), 1e-2);
}

TEST(CameraIntrinsics, UndistortImageStraightensProjectedLine) {
  // Draw the distorted image of a straight 3D line, undistort the image, and check that the
  // bright pixels then lie on one straight line.
  const CameraIntrinsics cam = distortedCamera();
  cv::Mat img(cam.height, cam.width, CV_8UC1, cv::Scalar(0));
  for (double s = -1.0; s <= 1.0; s += 0.0005) {
    const Eigen::Vector2d px = cam.project({s * 0.65, 0.32, 1.0});
    if (px.x() >= 0 && px.y() >= 0 && px.x() < cam.width - 1 && px.y() < cam.height - 1)
      img.at<uint8_t>(cvRound(px.y()), cvRound(px.x())) = 255;
  }
  diminish::ImageUndistorter undistorter(cam);
  cv::Mat out;
  undistorter.undistort(img, out);
  std::vector<cv::Point> lit;
  cv::findNonZero(out > 60, lit);
  ASSERT_GT(lit.size(), 200u);
  cv::Vec4f line;
  cv::fitLine(lit, line, cv::DIST_L2, 0, 0.01, 0.01);
  double worst = 0;
  for (const cv::Point& p : lit) {
    const double d = std::abs((p.x - line[2]) * line[1] - (p.y - line[3]) * line[0]);
    worst = std::max(worst, d);
  }
  EXPECT_LT(worst, 2.0);
  // The undistorted line is where the ideal pinhole puts it: y = fy * 0.32 + cy.
  EXPECT_NEAR(line[3] + (cam.cx - line[2]) * line[1] / line[0], cam.fy * 0.32 + cam.cy, 1.5);
  // The distorted input was visibly curved, so the test would notice an undistort that did nothing.
  std::vector<cv::Point> raw;
  cv::findNonZero(img, raw);
  cv::fitLine(raw, line, cv::DIST_L2, 0, 0.01, 0.01);
  double raw_worst = 0;
  for (const cv::Point& p : raw)
    raw_worst = std::max(raw_worst, double(std::abs((p.x - line[2]) * line[1] - (p.y - line[3]) * line[0])));
  EXPECT_GT(raw_worst, 10.0);
}

TEST(CameraIntrinsics, ResizedKeepsRaysOfPixelCentres) {
  const auto cam = CameraIntrinsics::pinhole(640, 480, 500, 500, 319.5, 239.5);
  const CameraIntrinsics half = cam.resized(320, 240);
  EXPECT_DOUBLE_EQ(half.fx, 250);
  EXPECT_DOUBLE_EQ(half.cx, 159.5);
  const Eigen::Vector3d p(0.2, 0.1, 2.0);
  const Eigen::Vector2d full = cam.project(p), small = half.project(p);
  EXPECT_NEAR((full.x() + 0.5) / 2 - 0.5, small.x(), 1e-9);
}

TEST(CameraIntrinsics, ValidationNamesTheProblem) {
  EXPECT_EQ(distortedCamera().validationError(), "");
  auto bad = distortedCamera();
  bad.fx = -1;
  EXPECT_NE(bad.validationError().find("focal"), std::string::npos);
  bad = distortedCamera();
  bad.distortion[1] = std::nan("");
  EXPECT_NE(bad.validationError().find("distortion"), std::string::npos);
  bad = distortedCamera();
  bad.width = 0;
  EXPECT_NE(bad.validationError().find("size"), std::string::npos);
}
