// A dataset's poses must agree with its images: on templeRing (Middlebury, calibrated on the
// Stanford gantry) SIFT matches between neighbouring views satisfy the epipolar geometry the
// read K, R, t predict to under a pixel, and the points they triangulate to lie in the temple's
// bounding box (README.txt).
#include <gtest/gtest.h>

#include <algorithm>

#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "hal/camera/datasets/readers.h"
#include "tests/unit/hal/hal_test_support.h"

using namespace diminish;
using namespace diminish::hal;
using diminish::test::sharedData;

namespace {

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return s;
}

// F with x2^T F x1 = 0 for pixels x1 in the first view and x2 in the second.
Eigen::Matrix3d fundamental(const CameraIntrinsics& k1, const WorldToCamera& first, const CameraIntrinsics& k2,
                            const WorldToCamera& second) {
  const RelativePose motion = relativePose(first, second);
  const Eigen::Matrix3d essential = skew(motion.translation) * motion.rotation;
  return k2.K().inverse().transpose() * essential * k1.K().inverse();
}

struct Matches {
  std::vector<Eigen::Vector2d> first, second;
};

// SIFT with Lowe's ratio test and nothing else: no RANSAC, so the calibration alone must
// explain the matches.
Matches siftMatches(const cv::Mat& a, const cv::Mat& b) {
  auto sift = cv::SIFT::create(1500);
  std::vector<cv::KeyPoint> ka, kb;
  cv::Mat da, db;
  sift->detectAndCompute(a, cv::noArray(), ka, da);
  sift->detectAndCompute(b, cv::noArray(), kb, db);
  cv::BFMatcher matcher(cv::NORM_L2);
  std::vector<std::vector<cv::DMatch>> knn;
  matcher.knnMatch(da, db, knn, 2);
  Matches m;
  for (const auto& pair : knn) {
    if (pair.size() < 2 || pair[0].distance > 0.7f * pair[1].distance) continue;
    const cv::Point2f pa = ka[pair[0].queryIdx].pt, pb = kb[pair[0].trainIdx].pt;
    m.first.emplace_back(pa.x, pa.y);
    m.second.emplace_back(pb.x, pb.y);
  }
  return m;
}

double pointLineDistance(const Eigen::Vector2d& p, const Eigen::Vector3d& line) {
  return std::abs(line.dot(p.homogeneous())) / line.head<2>().norm();
}

// Median over matches of the mean of the two point-to-epipolar-line distances, in pixels.
double medianSymmetricEpipolarDistance(const Matches& m, const Eigen::Matrix3d& f) {
  std::vector<double> d;
  for (size_t i = 0; i < m.first.size(); ++i)
    d.push_back(0.5 * (pointLineDistance(m.second[i], f * m.first[i].homogeneous()) +
                       pointLineDistance(m.first[i], f.transpose() * m.second[i].homogeneous())));
  std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
  return d[d.size() / 2];
}

// Linear triangulation with the calibrated projections P = K [R | t].
Eigen::Vector3d triangulate(const Eigen::Matrix<double, 3, 4>& p1, const Eigen::Vector2d& x1,
                            const Eigen::Matrix<double, 3, 4>& p2, const Eigen::Vector2d& x2) {
  Eigen::Matrix4d a;
  a.row(0) = x1.x() * p1.row(2) - p1.row(0);
  a.row(1) = x1.y() * p1.row(2) - p1.row(1);
  a.row(2) = x2.x() * p2.row(2) - p2.row(0);
  a.row(3) = x2.y() * p2.row(2) - p2.row(1);
  const Eigen::Vector4d x = Eigen::JacobiSVD<Eigen::Matrix4d>(a, Eigen::ComputeFullV).matrixV().col(3);
  return x.head<3>() / x(3);
}

Eigen::Matrix<double, 3, 4> projection(const CameraIntrinsics& k, const WorldToCamera& pose) {
  Eigen::Matrix<double, 3, 4> rt;
  rt << pose.rotation, pose.translation;
  return k.K() * rt;
}

// Share of the matches whose triangulated point lies in README.txt's box around the temple (5 mm slack).
double shareInsideTemple(const Matches& m, const CameraIntrinsics& k, const WorldToCamera& a, const WorldToCamera& b) {
  const Eigen::Vector3d lo = Eigen::Vector3d(-0.023121, -0.038009, -0.091940).array() - 0.005;
  const Eigen::Vector3d hi = Eigen::Vector3d(0.078626, 0.121636, -0.017395).array() + 0.005;
  const auto pa = projection(k, a), pb = projection(k, b);
  size_t inside = 0;
  for (size_t i = 0; i < m.first.size(); ++i) {
    const Eigen::Vector3d x = triangulate(pa, m.first[i], pb, m.second[i]);
    inside += (x.array() >= lo.array()).all() && (x.array() <= hi.array()).all();
  }
  return double(inside) / m.first.size();
}

struct PairCheck {
  size_t matches = 0;
  double median_px = 0;  // median symmetric epipolar distance
  double inside = 0;     // share of triangulated points inside the temple's box
};

PairCheck checkPair(const Dataset& d, size_t i, size_t j, bool rotate_images_180) {
  cv::Mat a = cv::imread(d.views[i].image_path.string(), cv::IMREAD_GRAYSCALE);
  cv::Mat b = cv::imread(d.views[j].image_path.string(), cv::IMREAD_GRAYSCALE);
  if (rotate_images_180) {
    cv::rotate(a, a, cv::ROTATE_180);
    cv::rotate(b, b, cv::ROTATE_180);
  }
  const Matches m = siftMatches(a, b);
  const CameraIntrinsics& k = *d.intrinsics;
  const WorldToCamera &pa = *d.views[i].ground_truth, &pb = *d.views[j].ground_truth;
  return {m.first.size(), medianSymmetricEpipolarDistance(m, fundamental(k, pa, k, pb)),
          shareInsideTemple(m, k, pa, pb)};
}

}  // namespace

TEST(DatasetGeometry, TempleRingMatchesObeyTheCalibratedGeometry) {
  const auto dir = sharedData("templeRing");
  DIMINISH_SKIP_WITHOUT(dir);
  auto d = readMiddlebury(dir);
  ASSERT_TRUE(d.ok()) << d.error();
  // Neighbouring views around the lower ring (latitude -82 degrees, templeR0001-0031).
  for (const auto& [i, j] : std::vector<std::pair<size_t, size_t>>{{0, 1}, {12, 13}, {24, 25}}) {
    const PairCheck check = checkPair(*d, i, j, false);
    const std::string pair = d->views[i].name + " - " + d->views[j].name;
    ASSERT_GE(check.matches, 100u) << pair;
    EXPECT_LT(check.median_px, 1.0) << pair;
    EXPECT_GT(check.inside, 0.95) << pair;
    std::cout << pair << ": " << check.matches << " matches, median symmetric epipolar distance " << check.median_px
              << " px, " << 100 * check.inside << "% triangulate inside the temple's box\n";
  }
}

TEST(DatasetGeometry, EpipolarCheckRejectsAPoseOneDegreeOff) {
  const auto dir = sharedData("templeRing");
  DIMINISH_SKIP_WITHOUT(dir);
  auto d = readMiddlebury(dir);
  ASSERT_TRUE(d.ok()) << d.error();
  const cv::Mat a = cv::imread(d->views[0].image_path.string(), cv::IMREAD_GRAYSCALE);
  const cv::Mat b = cv::imread(d->views[1].image_path.string(), cv::IMREAD_GRAYSCALE);
  const Matches m = siftMatches(a, b);
  // Panned about its own centre and y axis (a turn about x would slide points along the
  // epipolar lines, which run nearly vertically here; keeping t instead of turning it too would
  // orbit the camera about the temple, as the gantry does, and stay consistent).
  const Eigen::Matrix3d pan = Eigen::AngleAxisd(M_PI / 180, Eigen::Vector3d::UnitY()).toRotationMatrix();
  const WorldToCamera& second = *d->views[1].ground_truth;
  const WorldToCamera panned = WorldToCamera::fromRt(pan * second.rotation, pan * second.translation);
  ASSERT_LT((panned.cameraCentre() - second.cameraCentre()).norm(), 1e-12);
  const CameraIntrinsics& k = *d->intrinsics;
  EXPECT_GT(medianSymmetricEpipolarDistance(m, fundamental(k, *d->views[0].ground_truth, k, panned)), 5.0);
}

// The upper ring (latitude +82, templeR0032-0047) is, per Middlebury's README, the same ring
// seen upside down, with calibrations that account for it. The shared copy stores these images
// rotated by 180 degrees against their calibration: as stored, the median distance is about
// 1 px (the epipolar lines there run nearly parallel, which hides most of it) and a third of the
// points triangulate outside the temple; rotated, 0.1 px and all inside. The reader is right
// either way; this test checks the poses up to that orientation and says which one fits.
TEST(DatasetGeometry, TempleRingUpperRingFitsInOneOrientation) {
  const auto dir = sharedData("templeRing");
  DIMINISH_SKIP_WITHOUT(dir);
  auto d = readMiddlebury(dir);
  ASSERT_TRUE(d.ok()) << d.error();
  for (const auto& [i, j] : std::vector<std::pair<size_t, size_t>>{{31, 32}, {45, 46}}) {
    const PairCheck stored = checkPair(*d, i, j, false);
    const PairCheck rotated = checkPair(*d, i, j, true);
    const PairCheck& best = stored.median_px <= rotated.median_px ? stored : rotated;
    const std::string pair = d->views[i].name + " - " + d->views[j].name;
    EXPECT_LT(best.median_px, 1.0) << pair;
    EXPECT_GT(best.inside, 0.95) << pair;
    std::cout << pair << ": as stored " << stored.median_px << " px (" << 100 * stored.inside << "% inside), rotated "
              << rotated.median_px << " px (" << 100 * rotated.inside << "% inside): the images fit their calibration "
              << (&best == &stored ? "as stored" : "only when rotated by 180 degrees") << "\n";
  }
}
