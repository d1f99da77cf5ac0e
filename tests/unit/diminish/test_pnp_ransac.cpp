// EPnP and its RANSAC (algo/core/pnp_ransac.h) against exact synthetic projections, against
// OpenCV's EPnP on noisy ones, and with outliers; degenerate input is refused.
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>

#include "algo/core/pnp_ransac.h"

using namespace diminish;

namespace {

const cv::Matx33d kCamera(500, 0, 320, 0, 510, 240, 0, 0, 1);

WorldToCamera somePose(std::mt19937& rng) {
  std::uniform_real_distribution<double> angle(-0.6, 0.6), shift(-0.5, 0.5);
  WorldToCamera p;
  p.rotation = (Eigen::AngleAxisd(angle(rng), Eigen::Vector3d::UnitX()) * Eigen::AngleAxisd(angle(rng), Eigen::Vector3d::UnitY()) *
                Eigen::AngleAxisd(angle(rng), Eigen::Vector3d::UnitZ()))
                   .toRotationMatrix();
  // The points are around the origin, 4 units in front of the camera.
  p.translation = Eigen::Vector3d(shift(rng), shift(rng), 4.0);
  return p;
}

cv::Point2f project(const WorldToCamera& pose, const cv::Point3f& x) {
  const Eigen::Vector3d c = pose.apply(Eigen::Vector3d(x.x, x.y, x.z));
  return {float(kCamera(0, 0) * c.x() / c.z() + kCamera(0, 2)), float(kCamera(1, 1) * c.y() / c.z() + kCamera(1, 2))};
}

std::vector<cv::Point2f> projectAll(const WorldToCamera& pose, const std::vector<cv::Point3f>& object) {
  std::vector<cv::Point2f> image;
  for (const auto& x : object) image.push_back(project(pose, x));
  return image;
}

double degreesBetween(const WorldToCamera& a, const WorldToCamera& b) {
  return Eigen::AngleAxisd(a.rotation * b.rotation.transpose()).angle() * 180 / M_PI;
}

std::vector<cv::Point3f> points(std::mt19937& rng, size_t n, bool planar) {
  std::uniform_real_distribution<float> u(-1, 1);
  std::vector<cv::Point3f> out;
  for (size_t i = 0; i < n; ++i) out.emplace_back(u(rng), u(rng), planar ? 0.f : u(rng));
  return out;
}

}  // namespace

TEST(Epnp, RecoversThePoseFromExactProjections) {
  std::mt19937 rng(7);
  Epnp epnp;
  for (bool planar : {false, true}) {
    for (size_t n : {5u, 6u, 20u, 300u}) {
      const WorldToCamera truth = somePose(rng);
      const std::vector<cv::Point3f> object = points(rng, n, planar);
      const std::vector<cv::Point2f> image = projectAll(truth, object);
      WorldToCamera found;
      ASSERT_TRUE(epnp.solve(object, image, kCamera, found)) << n << (planar ? " planar" : "");
      EXPECT_LT(degreesBetween(found, truth), 1e-3) << n << (planar ? " planar" : "");
      EXPECT_LT((found.translation - truth.translation).norm(), 1e-4) << n << (planar ? " planar" : "");
    }
  }
}

TEST(Epnp, AgreesWithOpenCvsOnNoisyProjections) {
  std::mt19937 rng(11);
  std::normal_distribution<float> noise(0, 0.7f);
  Epnp epnp;
  double ours_error = 0, their_error = 0;
  for (int trial = 0; trial < 20; ++trial) {
    const WorldToCamera truth = somePose(rng);
    const std::vector<cv::Point3f> object = points(rng, 100, false);
    std::vector<cv::Point2f> image;
    for (const auto& x : object) image.push_back(project(truth, x) + cv::Point2f(noise(rng), noise(rng)));
    WorldToCamera ours;
    ASSERT_TRUE(epnp.solve(object, image, kCamera, ours));
    cv::Mat rvec, tvec, r;
    ASSERT_TRUE(cv::solvePnP(object, image, kCamera, cv::noArray(), rvec, tvec, false, cv::SOLVEPNP_EPNP));
    cv::Rodrigues(rvec, r);
    WorldToCamera theirs;
    cv::cv2eigen(r, theirs.rotation);
    cv::cv2eigen(tvec, theirs.translation);
    EXPECT_LT(degreesBetween(ours, truth), 0.5) << trial;
    EXPECT_LT(degreesBetween(ours, theirs), 0.2) << trial;  // measured up to 0.08
    ours_error += degreesBetween(ours, truth);
    their_error += degreesBetween(theirs, truth);
  }
  // As accurate: the same algebra, differing in which of the three initialisations wins where
  // they are close (and OpenCV solves on normalised coordinates). Measured 0.080 / 0.079 deg.
  std::printf("EPnP on 100 points, 0.7 px noise: mean rotation error %.4f deg (OpenCV's %.4f)\n", ours_error / 20, their_error / 20);
  EXPECT_LT(ours_error, 1.25 * their_error);
}

TEST(PnpRansac, FindsThePoseAndItsInliersAmongOutliers) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> anywhere(0, 640);
  std::normal_distribution<float> noise(0, 0.3f);
  PnpRansac ransac;
  PnpRansacOptions options;
  options.max_iterations = 200;
  options.reprojection_px = 3;
  for (int trial = 0; trial < 10; ++trial) {
    const WorldToCamera truth = somePose(rng);
    const std::vector<cv::Point3f> object = points(rng, 200, trial % 2 == 1);
    std::vector<cv::Point2f> image;
    std::vector<bool> outlier;
    for (size_t i = 0; i < object.size(); ++i) {
      outlier.push_back(i % 5 < 2);  // 40%
      image.push_back(outlier.back() ? cv::Point2f(anywhere(rng), anywhere(rng)) : project(truth, object[i]) + cv::Point2f(noise(rng), noise(rng)));
    }
    WorldToCamera found;
    std::vector<int> inliers;
    ASSERT_TRUE(ransac.solve(object, image, kCamera, options, nullptr, found, inliers)) << trial;
    EXPECT_LT(degreesBetween(found, truth), 0.3) << trial;
    size_t true_inliers = 0, wrong = 0;
    for (int i : inliers) (outlier[size_t(i)] ? wrong : true_inliers) += 1;
    EXPECT_GE(true_inliers, 115u) << trial;  // of 120
    EXPECT_LE(wrong, 3u) << trial;           // an outlier can land within 3 px by chance
  }
}

TEST(PnpRansac, APredictionThatHoldsIsKept) {
  // 90% outliers and one sample: a sample is all inliers once in 10^5 draws, so only the
  // prediction can give the pose.
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> anywhere(0, 640);
  const WorldToCamera truth = somePose(rng);
  const std::vector<cv::Point3f> object = points(rng, 500, false);
  std::vector<cv::Point2f> image = projectAll(truth, object);
  // The outliers land anywhere but near their own projection: one that fell within the inlier
  // distance by chance pulled the refined pose 0.08 degrees off (seen with clang's build, whose
  // draws differ from gcc's in the last bits), and this test is about the prediction, not that.
  for (size_t i = 50; i < image.size(); ++i) {
    const cv::Point2f exact = image[i];
    do image[i] = {anywhere(rng), anywhere(rng)};
    while (cv::norm(image[i] - exact) < 30);
  }
  PnpRansac ransac;
  PnpRansacOptions options;
  options.max_iterations = 1;
  WorldToCamera found;
  std::vector<int> inliers;
  ASSERT_TRUE(ransac.solve(object, image, kCamera, options, &truth, found, inliers));
  EXPECT_EQ(inliers.size(), 50u);
  EXPECT_LT(degreesBetween(found, truth), 1e-3);
}

TEST(PnpRansac, APredictionWithNoInlierIsOutvotedBySamples) {
  // Found by UBSan in the daemon: a prediction with no inlier made the iteration count -inf.
  std::mt19937 rng(9);
  const WorldToCamera truth = somePose(rng);
  const std::vector<cv::Point3f> object = points(rng, 50, false);
  const std::vector<cv::Point2f> image = projectAll(truth, object);
  WorldToCamera far_off = truth;
  far_off.translation += Eigen::Vector3d(3, 0, 0);
  PnpRansac ransac;
  WorldToCamera found;
  std::vector<int> inliers;
  ASSERT_TRUE(ransac.solve(object, image, kCamera, PnpRansacOptions{}, &far_off, found, inliers));
  EXPECT_EQ(inliers.size(), object.size());
  EXPECT_LT(degreesBetween(found, truth), 1e-3);
}

TEST(PnpRansac, RefusesDegenerateInput) {
  Epnp epnp;
  WorldToCamera pose;
  const std::vector<cv::Point3f> three = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  const std::vector<cv::Point2f> three_px = {{320, 240}, {400, 240}, {320, 300}};
  EXPECT_FALSE(epnp.solve(three, three_px, kCamera, pose));
  const std::vector<cv::Point3f> same(10, cv::Point3f(0.5f, 0.5f, 0.5f));
  const std::vector<cv::Point2f> same_px(10, cv::Point2f(320, 240));
  EXPECT_FALSE(epnp.solve(same, same_px, kCamera, pose));
  PnpRansac ransac;
  std::vector<int> inliers;
  EXPECT_FALSE(ransac.solve(three, three_px, kCamera, PnpRansacOptions{}, nullptr, pose, inliers));
  EXPECT_TRUE(inliers.empty());
}
