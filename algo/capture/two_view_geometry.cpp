#include "algo/capture/two_view_geometry.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <Eigen/SVD>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>

namespace diminish {

namespace {

// Sampson distance of a correspondence to E, in normalised units.
double sampsonDistance(const Eigen::Matrix3d& e, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const Eigen::Vector3d ea = e * a;
  const Eigen::Vector3d etb = e.transpose() * b;
  const double num = b.dot(ea);
  const double den = ea.x() * ea.x() + ea.y() * ea.y() + etb.x() * etb.x() + etb.y() * etb.y();
  return den > 0 ? std::abs(num) / std::sqrt(den) : 1e9;
}

Eigen::Matrix3d projectToEssential(const Eigen::Matrix3d& m) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  return svd.matrixU() * Eigen::Vector3d(1, 1, 0).asDiagonal() * svd.matrixV().transpose();
}

std::optional<Eigen::Matrix3d> eightPointRansac(const std::vector<Eigen::Vector3d>& a, const std::vector<Eigen::Vector3d>& b,
                                                double threshold, std::vector<uchar>& inliers, unsigned seed) {
  const size_t n = a.size();
  std::mt19937 rng(seed);
  std::uniform_int_distribution<size_t> pick(0, n - 1);
  std::vector<cv::Point2f> sa(8), sb(8);
  size_t best_count = 0;
  Eigen::Matrix3d best;
  int iterations = 2000;
  for (int it = 0; it < iterations; ++it) {
    std::array<size_t, 8> idx;
    for (size_t k = 0; k < 8; ++k) {
      bool repeated;
      do {
        idx[k] = pick(rng);
        repeated = std::find(idx.begin(), idx.begin() + k, idx[k]) != idx.begin() + k;
      } while (repeated);
      sa[k] = cv::Point2f(float(a[idx[k]].x()), float(a[idx[k]].y()));
      sb[k] = cv::Point2f(float(b[idx[k]].x()), float(b[idx[k]].y()));
    }
    const cv::Mat f = cv::findFundamentalMat(sa, sb, cv::FM_8POINT);
    if (f.rows != 3) continue;
    Eigen::Matrix3d e;
    cv::cv2eigen(f, e);
    e = projectToEssential(e);
    size_t count = 0;
    for (size_t i = 0; i < n; ++i) count += sampsonDistance(e, a[i], b[i]) < threshold;
    if (count > best_count) {
      best_count = count;
      best = e;
      const double ratio = double(count) / double(n);
      const double p_fail = 1 - std::pow(ratio, 8);
      if (p_fail <= 1e-12) break;
      // p_fail rounds to 1 when the inlier ratio is small (ratio^8 below double's epsilon): the
      // log is 0 and `needed` -inf, which made int(needed) undefined (in practice INT_MIN, ending
      // the search after one hypothesis; found by UBSan). Only a finite bound may shorten it.
      const double needed = std::ceil(std::log(0.001) / std::log(p_fail));
      if (std::isfinite(needed) && needed > 0 && needed < iterations) iterations = int(needed) + 1;
    }
  }
  if (best_count < 8) return std::nullopt;
  // Refit on all inliers (least squares over the consensus set), then re-score.
  std::vector<cv::Point2f> ia, ib;
  for (size_t i = 0; i < n; ++i)
    if (sampsonDistance(best, a[i], b[i]) < threshold) {
      ia.emplace_back(float(a[i].x()), float(a[i].y()));
      ib.emplace_back(float(b[i].x()), float(b[i].y()));
    }
  const cv::Mat f = cv::findFundamentalMat(ia, ib, cv::FM_8POINT);
  if (f.rows == 3) {
    Eigen::Matrix3d refit;
    cv::cv2eigen(f, refit);
    refit = projectToEssential(refit);
    size_t count = 0;
    for (size_t i = 0; i < n; ++i) count += sampsonDistance(refit, a[i], b[i]) < threshold;
    if (count >= best_count) best = refit;
  }
  inliers.assign(n, 0);
  for (size_t i = 0; i < n; ++i) inliers[i] = sampsonDistance(best, a[i], b[i]) < threshold;
  return best;
}

}  // namespace

Eigen::Vector2d toNormalised(const cv::Matx33d& k, const cv::Point2f& p) {
  return {(p.x - k(0, 2)) / k(0, 0), (p.y - k(1, 2)) / k(1, 1)};
}

Eigen::Vector2d projectIdeal(const cv::Matx33d& k, const WorldToCamera& pose, const Eigen::Vector3d& world) {
  const Eigen::Vector3d c = pose.apply(world);
  return {k(0, 0) * c.x() / c.z() + k(0, 2), k(1, 1) * c.y() / c.z() + k(1, 2)};
}

double triangulationAngle(const Eigen::Vector3d& point, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const Eigen::Vector3d ra = (a - point).normalized(), rb = (b - point).normalized();
  return std::acos(std::clamp(ra.dot(rb), -1.0, 1.0));
}

std::optional<Eigen::Matrix3d> estimateEssential(const std::vector<cv::Point2f>& first,
                                                 const std::vector<cv::Point2f>& second, const cv::Matx33d& k,
                                                 EssentialSolver solver, double threshold_px,
                                                 std::vector<uchar>& inliers, unsigned seed) {
  inliers.assign(first.size(), 0);
  if (first.size() < 8 || first.size() != second.size()) return std::nullopt;
  const double focal = 0.5 * (k(0, 0) + k(1, 1));
  if (solver == EssentialSolver::EightPoint) {
    std::vector<Eigen::Vector3d> a(first.size()), b(first.size());
    for (size_t i = 0; i < first.size(); ++i) {
      a[i] << toNormalised(k, first[i]), 1;
      b[i] << toNormalised(k, second[i]), 1;
    }
    return eightPointRansac(a, b, threshold_px / focal, inliers, seed);
  }
  cv::setRNGSeed(int(seed));
  cv::Mat mask;
  const cv::Mat e = cv::findEssentialMat(first, second, cv::Mat(k), cv::RANSAC, 0.999, threshold_px, mask);
  if (e.rows != 3 || e.cols != 3) return std::nullopt;  // several solutions stacked or none
  Eigen::Matrix3d result;
  cv::cv2eigen(e, result);
  for (size_t i = 0; i < first.size(); ++i) inliers[i] = mask.at<uchar>(int(i)) != 0;
  return result;
}

RelativePose recoverPoseFromEssential(const Eigen::Matrix3d& e, const std::vector<cv::Point2f>& first,
                                      const std::vector<cv::Point2f>& second, const cv::Matx33d& k,
                                      std::vector<uchar>& inliers) {
  cv::Mat e_cv, r_cv, t_cv;
  cv::eigen2cv(e, e_cv);
  cv::Mat mask(int(first.size()), 1, CV_8U);
  for (size_t i = 0; i < first.size(); ++i) mask.at<uchar>(int(i)) = inliers[i] ? 255 : 0;
  cv::recoverPose(e_cv, first, second, cv::Mat(k), r_cv, t_cv, mask);
  for (size_t i = 0; i < first.size(); ++i) inliers[i] = mask.at<uchar>(int(i)) != 0;
  RelativePose motion;
  cv::cv2eigen(r_cv, motion.rotation);
  cv::cv2eigen(t_cv, motion.translation);
  return motion;
}

Eigen::Vector3d triangulateLinear(const std::vector<WorldToCamera>& poses, const std::vector<Eigen::Vector2d>& x) {
  Eigen::MatrixXd a(2 * poses.size(), 4);
  for (size_t i = 0; i < poses.size(); ++i) {
    Eigen::Matrix<double, 3, 4> p;
    p << poses[i].rotation, poses[i].translation;
    a.row(2 * i) = x[i].x() * p.row(2) - p.row(0);
    a.row(2 * i + 1) = x[i].y() * p.row(2) - p.row(1);
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(a, Eigen::ComputeFullV);
  const Eigen::Vector4d h = svd.matrixV().col(3);
  return h.head<3>() / h(3);
}

}  // namespace diminish
