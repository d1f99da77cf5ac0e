#include "algo/core/pnp_ransac.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Dense>

namespace diminish {

namespace {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Mat12 = Eigen::Matrix<double, 12, 12>;
using Vec12 = Eigen::Matrix<double, 12, 1>;
using L6x10 = Eigen::Matrix<double, 6, 10>;
using Vec6 = Eigen::Matrix<double, 6, 1>;

Vec3 worldPoint(const std::vector<cv::Point3f>& object, int i) { return Vec3(object[size_t(i)].x, object[size_t(i)].y, object[size_t(i)].z); }

// The rows of L (6 x 10) such that L * [b11 b12 b22 b13 b23 b33 b14 b24 b34 b44] are the squared
// distances between the camera control points made of the four null vectors v[0..3].
L6x10 distanceCoefficients(const Vec12 v[4]) {
  Vec3 dv[4][6];
  for (int i = 0; i < 4; ++i) {
    int a = 0, b = 1;
    for (int j = 0; j < 6; ++j) {
      dv[i][j] = v[i].segment<3>(3 * a) - v[i].segment<3>(3 * b);
      if (++b > 3) {
        ++a;
        b = a + 1;
      }
    }
  }
  L6x10 l;
  for (int j = 0; j < 6; ++j) {
    l(j, 0) = dv[0][j].dot(dv[0][j]);
    l(j, 1) = 2 * dv[0][j].dot(dv[1][j]);
    l(j, 2) = dv[1][j].dot(dv[1][j]);
    l(j, 3) = 2 * dv[0][j].dot(dv[2][j]);
    l(j, 4) = 2 * dv[1][j].dot(dv[2][j]);
    l(j, 5) = dv[2][j].dot(dv[2][j]);
    l(j, 6) = 2 * dv[0][j].dot(dv[3][j]);
    l(j, 7) = 2 * dv[1][j].dot(dv[3][j]);
    l(j, 8) = 2 * dv[2][j].dot(dv[3][j]);
    l(j, 9) = dv[3][j].dot(dv[3][j]);
  }
  return l;
}

// Least squares on a fixed-size system (no heap: Eigen's fixed-size SVD).
template <int N>
Eigen::Matrix<double, N, 1> leastSquares(const Eigen::Matrix<double, 6, N>& a, const Vec6& b) {
  return Eigen::JacobiSVD<Eigen::Matrix<double, 6, N>>(a, Eigen::ComputeFullU | Eigen::ComputeFullV).solve(b);
}

// The three initialisations of the betas of the paper (N = 1 with four betas, N = 2, N = 3).
void betasApprox1(const L6x10& l, const Vec6& rho, double betas[4]) {
  Eigen::Matrix<double, 6, 4> a;
  a << l.col(0), l.col(1), l.col(3), l.col(6);
  const Eigen::Vector4d b = leastSquares<4>(a, rho);
  const double s = b[0] < 0 ? -1 : 1;
  betas[0] = std::sqrt(s * b[0]);
  for (int i = 1; i < 4; ++i) betas[i] = betas[0] > 0 ? s * b[i] / betas[0] : 0;
}
// beta1 and beta2 from b11, b12 and b22 (N = 2 and 3): the square roots, b11's sign taken as the
// sign of the whole, and b12's sign given to beta1.
void firstTwoBetas(double b11, double b12, double b22, double betas[4]) {
  const double s = b11 < 0 ? -1 : 1;
  betas[0] = std::sqrt(s * b11);
  betas[1] = s * b22 > 0 ? std::sqrt(s * b22) : 0;
  if (b12 < 0) betas[0] = -betas[0];
}
void betasApprox2(const L6x10& l, const Vec6& rho, double betas[4]) {
  Eigen::Matrix<double, 6, 3> a;
  a << l.col(0), l.col(1), l.col(2);
  const Eigen::Vector3d b = leastSquares<3>(a, rho);
  firstTwoBetas(b[0], b[1], b[2], betas);
  betas[2] = betas[3] = 0;
}
void betasApprox3(const L6x10& l, const Vec6& rho, double betas[4]) {
  Eigen::Matrix<double, 6, 5> a;
  a << l.col(0), l.col(1), l.col(2), l.col(3), l.col(4);
  const Eigen::Matrix<double, 5, 1> b = leastSquares<5>(a, rho);
  firstTwoBetas(b[0], b[1], b[2], betas);
  betas[2] = betas[0] != 0 ? b[3] / betas[0] : 0;
  betas[3] = 0;
}

// Five Gauss-Newton steps on the betas (the paper's refinement).
void refineBetas(const L6x10& l, const Vec6& rho, double betas[4]) {
  for (int iteration = 0; iteration < 5; ++iteration) {
    Eigen::Matrix<double, 6, 4> a;
    Vec6 b;
    for (int i = 0; i < 6; ++i) {
      const auto r = l.row(i);
      a(i, 0) = 2 * r[0] * betas[0] + r[1] * betas[1] + r[3] * betas[2] + r[6] * betas[3];
      a(i, 1) = r[1] * betas[0] + 2 * r[2] * betas[1] + r[4] * betas[2] + r[7] * betas[3];
      a(i, 2) = r[3] * betas[0] + r[4] * betas[1] + 2 * r[5] * betas[2] + r[8] * betas[3];
      a(i, 3) = r[6] * betas[0] + r[7] * betas[1] + r[8] * betas[2] + 2 * r[9] * betas[3];
      b[i] = rho[i] - (r[0] * betas[0] * betas[0] + r[1] * betas[0] * betas[1] + r[2] * betas[1] * betas[1] +
                       r[3] * betas[0] * betas[2] + r[4] * betas[1] * betas[2] + r[5] * betas[2] * betas[2] +
                       r[6] * betas[0] * betas[3] + r[7] * betas[1] * betas[3] + r[8] * betas[2] * betas[3] +
                       r[9] * betas[3] * betas[3]);
    }
    const Eigen::Vector4d x = a.colPivHouseholderQr().solve(b);
    if (!x.allFinite()) return;
    for (int i = 0; i < 4; ++i) betas[i] += x[i];
  }
}

}  // namespace

// (cv::solvePnPRefineLM allocated ~300 times a frame for tracking's 300 points.)
void refinePoseLm(const std::vector<cv::Point3f>& object, const std::vector<cv::Point2f>& image, const cv::Matx33d& k,
                  WorldToCamera& pose) {
  const double fx = k(0, 0), fy = k(1, 1), cx = k(0, 2), cy = k(1, 2);
  const size_t n = std::min(object.size(), image.size());
  const auto cost = [&](const WorldToCamera& p) {
    double sum = 0;
    for (size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d c = p.apply(Eigen::Vector3d(object[i].x, object[i].y, object[i].z));
      if (!(c.z() > 0)) return std::numeric_limits<double>::infinity();
      const double du = fx * c.x() / c.z() + cx - image[i].x, dv = fy * c.y() / c.z() + cy - image[i].y;
      sum += du * du + dv * dv;
    }
    return sum;
  };
  double current = cost(pose);
  if (!std::isfinite(current)) return;
  double lambda = 1e-3;
  for (int iteration = 0; iteration < 20; ++iteration) {
    Eigen::Matrix<double, 6, 6> h = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> g = Eigen::Matrix<double, 6, 1>::Zero();
    for (size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d c = pose.apply(Eigen::Vector3d(object[i].x, object[i].y, object[i].z));
      const double iz = 1.0 / c.z();
      const Eigen::Vector2d r(fx * c.x() * iz + cx - image[i].x, fy * c.y() * iz + cy - image[i].y);
      Eigen::Matrix<double, 2, 3> jp;
      jp << fx * iz, 0, -fx * c.x() * iz * iz, 0, fy * iz, -fy * c.y() * iz * iz;
      Eigen::Matrix<double, 3, 6> jc;
      jc << 0, c.z(), -c.y(), 1, 0, 0,  //
          -c.z(), 0, c.x(), 0, 1, 0,    //
          c.y(), -c.x(), 0, 0, 0, 1;    // d(c)/d(rotation, shift): -[c]x | I
      const Eigen::Matrix<double, 2, 6> j = jp * jc;
      h.noalias() += j.transpose() * j;
      g.noalias() += j.transpose() * r;
    }
    bool improved = false;
    Eigen::Matrix<double, 6, 1> step;
    for (int attempt = 0; attempt < 10 && !improved; ++attempt) {
      Eigen::Matrix<double, 6, 6> a = h;
      a.diagonal() *= 1 + lambda;
      step = a.ldlt().solve(-g);
      if (!step.allFinite()) break;
      const double angle = step.head<3>().norm();
      const Eigen::Matrix3d turn =
          angle > 0 ? Eigen::AngleAxisd(angle, step.head<3>() / angle).toRotationMatrix() : Eigen::Matrix3d::Identity();
      const WorldToCamera candidate{turn * pose.rotation, turn * pose.translation + step.tail<3>()};
      const double next = cost(candidate);
      if (next < current) {
        const double gain = current - next;
        pose = candidate;
        current = next;
        improved = true;
        lambda = std::max(lambda / 10, 1e-12);
        if (gain <= 1e-12 * (1 + next)) return;  // converged
      } else {
        lambda *= 10;
      }
    }
    if (!improved || step.norm() < 1e-12) return;
  }
}

bool Epnp::solve(const std::vector<cv::Point3f>& object, const std::vector<cv::Point2f>& image, const cv::Matx33d& k,
                 WorldToCamera& pose) {
  return solve(object, image, nullptr, std::min(object.size(), image.size()), k, pose);  // null: every one
}

bool Epnp::solve(const std::vector<cv::Point3f>& object, const std::vector<cv::Point2f>& image, const int* index, size_t count,
                 const cv::Matx33d& k, WorldToCamera& pose) {
  if (count < 4) return false;
  const auto at = [index](size_t i) { return index ? index[i] : int(i); };  // null index: every one
  const double fx = k(0, 0), fy = k(1, 1), cx = k(0, 2), cy = k(1, 2);

  // Control points: the centroid, and the principal axes scaled by the spread along them.
  Vec3 control[4];
  control[0].setZero();
  for (size_t i = 0; i < count; ++i) control[0] += worldPoint(object, at(i));
  control[0] /= double(count);
  Mat3 scatter = Mat3::Zero();
  for (size_t i = 0; i < count; ++i) {
    const Vec3 d = worldPoint(object, at(i)) - control[0];
    scatter.noalias() += d * d.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Mat3> axes(scatter);
  for (int j = 0; j < 3; ++j) {
    const int column = 2 - j;  // largest first, as the paper orders them
    control[j + 1] = control[0] + std::sqrt(std::max(0.0, axes.eigenvalues()[column]) / double(count)) * axes.eigenvectors().col(column);
  }
  Mat3 basis;
  for (int j = 0; j < 3; ++j) basis.col(j) = control[j + 1] - control[0];
  if (!(basis.cwiseAbs().maxCoeff() > 0)) return false;  // every point at one place
  // A pseudo-inverse: on a plane (a cube's face) the third axis has no extent.
  const Eigen::JacobiSVD<Mat3> svd(basis, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Vec3 inverse_sv;
  const double tolerance = 1e-12 * svd.singularValues()[0];
  for (int j = 0; j < 3; ++j) inverse_sv[j] = svd.singularValues()[j] > tolerance ? 1 / svd.singularValues()[j] : 0;
  const Mat3 basis_inverse = svd.matrixV() * inverse_sv.asDiagonal() * svd.matrixU().transpose();

  // Barycentric coordinates, and M^T M accumulated row by row (M is 2n x 12).
  alphas_.resize(4 * count);
  Mat12 mtm = Mat12::Zero();
  for (size_t i = 0; i < count; ++i) {
    const Vec3 a = basis_inverse * (worldPoint(object, at(i)) - control[0]);
    double* alpha = &alphas_[4 * i];
    alpha[0] = 1 - a.sum();
    alpha[1] = a[0];
    alpha[2] = a[1];
    alpha[3] = a[2];
    const cv::Point2f& u = image[size_t(at(i))];
    Vec12 r1, r2;
    for (int j = 0; j < 4; ++j) {
      r1.segment<3>(3 * j) << alpha[j] * fx, 0, alpha[j] * (cx - u.x);
      r2.segment<3>(3 * j) << 0, alpha[j] * fy, alpha[j] * (cy - u.y);
    }
    mtm.noalias() += r1 * r1.transpose() + r2 * r2.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Mat12> null_space(mtm);
  Vec12 v[4];
  for (int i = 0; i < 4; ++i) v[i] = null_space.eigenvectors().col(i);  // the four smallest eigenvalues
  const L6x10 l = distanceCoefficients(v);
  Vec6 rho;
  rho << (control[0] - control[1]).squaredNorm(), (control[0] - control[2]).squaredNorm(),
      (control[0] - control[3]).squaredNorm(), (control[1] - control[2]).squaredNorm(),
      (control[1] - control[3]).squaredNorm(), (control[2] - control[3]).squaredNorm();

  // Each initialisation, refined; the pose with the smallest reprojection error wins.
  double best_error = std::numeric_limits<double>::infinity();
  void (*const approximations[3])(const L6x10&, const Vec6&, double*) = {betasApprox1, betasApprox2, betasApprox3};
  for (auto approximate : approximations) {
    double betas[4];
    approximate(l, rho, betas);
    refineBetas(l, rho, betas);
    Vec3 camera_control[4];
    for (int j = 0; j < 4; ++j) {
      camera_control[j].setZero();
      for (int i = 0; i < 4; ++i) camera_control[j] += betas[i] * v[i].segment<3>(3 * j);
    }
    const auto cameraPoint = [&](size_t i) {
      const double* alpha = &alphas_[4 * i];
      return Vec3(alpha[0] * camera_control[0] + alpha[1] * camera_control[1] + alpha[2] * camera_control[2] +
                  alpha[3] * camera_control[3]);
    };
    const double sign = cameraPoint(0).z() < 0 ? -1 : 1;  // the points are in front of the camera
    // Absolute orientation (Procrustes) between the world points and their camera positions.
    Vec3 camera_mean = Vec3::Zero(), world_mean = Vec3::Zero();
    for (size_t i = 0; i < count; ++i) {
      camera_mean += sign * cameraPoint(i);
      world_mean += worldPoint(object, at(i));
    }
    camera_mean /= double(count);
    world_mean /= double(count);
    Mat3 abt = Mat3::Zero();
    for (size_t i = 0; i < count; ++i)
      abt.noalias() += (sign * cameraPoint(i) - camera_mean) * (worldPoint(object, at(i)) - world_mean).transpose();
    const Eigen::JacobiSVD<Mat3> procrustes(abt, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Mat3 r = procrustes.matrixU() * procrustes.matrixV().transpose();
    if (r.determinant() < 0) r.row(2) *= -1;  // as the authors' code: a reflection is turned back
    const Vec3 t = camera_mean - r * world_mean;
    if (!r.allFinite() || !t.allFinite()) continue;
    double error = 0;
    for (size_t i = 0; i < count; ++i) {
      const Vec3 c = r * worldPoint(object, at(i)) + t;
      const cv::Point2f& u = image[size_t(at(i))];
      error += std::hypot(fx * c.x() / c.z() + cx - u.x, fy * c.y() / c.z() + cy - u.y);
    }
    error /= double(count);
    if (error < best_error) {
      best_error = error;
      pose.rotation = r;
      pose.translation = t;
    }
  }
  return std::isfinite(best_error);
}

size_t PnpRansac::countInliers(const std::vector<cv::Point3f>& object, const std::vector<cv::Point2f>& image,
                               const cv::Matx33d& k, const WorldToCamera& pose, double threshold2, std::vector<int>* out) {
  const double fx = k(0, 0), fy = k(1, 1), cx = k(0, 2), cy = k(1, 2);
  const size_t n = std::min(object.size(), image.size());
  if (out) out->clear();
  size_t count = 0;
  for (size_t i = 0; i < n; ++i) {
    const Vec3 c = pose.apply(worldPoint(object, int(i)));
    if (!(c.z() > 0)) continue;
    const double du = fx * c.x() / c.z() + cx - image[i].x, dv = fy * c.y() / c.z() + cy - image[i].y;
    if (!(du * du + dv * dv <= threshold2)) continue;
    ++count;
    if (out) out->push_back(int(i));
  }
  return count;
}

bool PnpRansac::solve(const std::vector<cv::Point3f>& object, const std::vector<cv::Point2f>& image, const cv::Matx33d& k,
                      const PnpRansacOptions& options, const WorldToCamera* guess, WorldToCamera& pose,
                      std::vector<int>& inliers) {
  constexpr int kSample = 5;  // as cv::solvePnPRansac draws for EPnP
  inliers.clear();
  const size_t n = std::min(object.size(), image.size());
  if (n < size_t(kSample)) return false;
  const double threshold2 = options.reprojection_px * options.reprojection_px;
  // xorshift64*: a fixed seed, so that a call gives the same draws every time.
  uint64_t state = options.seed ? options.seed : 1;
  const auto draw = [&state](size_t below) {
    state ^= state >> 12;
    state ^= state << 25;
    state ^= state >> 27;
    return size_t((state * 0x2545F4914F6CDD1DULL) >> 33) % below;
  };
  size_t best_count = 0;
  WorldToCamera best;
  int wanted = std::max(1, options.max_iterations);
  // A better hypothesis, and the iterations an all-inlier sample needs at its inlier ratio
  // (cv::RANSACUpdateNumIters).
  const auto keep = [&](const WorldToCamera& hypothesis, size_t count, int done) {
    best_count = count;
    best = hypothesis;
    const double miss = 1 - std::pow(double(count) / double(n), kSample);
    if (miss <= std::numeric_limits<double>::min()) {
      wanted = done;
      return;
    }
    // No inlier (a prediction that is far off) gives log(miss) = 0: nothing to learn, keep the maximum.
    const double denominator = std::log(miss);
    if (!(denominator < 0)) return;
    const double needed = std::log(1 - options.confidence) / denominator;
    if (std::isfinite(needed) && needed < double(wanted)) wanted = std::max(done, int(std::ceil(needed)));
  };
  if (guess) keep(*guess, countInliers(object, image, k, *guess, threshold2, nullptr), 0);  // competes with the samples
  for (int iteration = 0; iteration < wanted; ++iteration) {
    int sample[kSample];
    for (int s = 0; s < kSample; ++s) {
      bool repeated = true;
      while (repeated) {
        sample[s] = int(draw(n));
        repeated = std::find(sample, sample + s, sample[s]) != sample + s;
      }
    }
    WorldToCamera hypothesis;
    if (!epnp_.solve(object, image, sample, kSample, k, hypothesis)) continue;
    const size_t count = countInliers(object, image, k, hypothesis, threshold2, nullptr);
    if (count > best_count) keep(hypothesis, count, iteration + 1);
  }
  if (best_count < size_t(kSample)) return false;
  countInliers(object, image, k, best, threshold2, &best_inliers_);
  pose = best;
  // The re-estimate on every inlier replaces the hypothesis only when it keeps at least as many:
  // on points that lie on one plane (within the noise) EPnP's fourth control point is free, and
  // the re-estimate can be far off where a 5-point sample off the plane was right.
  WorldToCamera refit;
  if (epnp_.solve(object, image, best_inliers_.data(), best_inliers_.size(), k, refit) &&
      countInliers(object, image, k, refit, threshold2, nullptr) >= best_inliers_.size())
    pose = refit;
  // Then the least-squares pose on those inliers, which a 5-point sample's noise or a plane's
  // free control point leaves a degree or so away; its inliers are judged again.
  in_object_.clear();
  in_image_.clear();
  for (int i : best_inliers_) {
    in_object_.push_back(object[size_t(i)]);
    in_image_.push_back(image[size_t(i)]);
  }
  refinePoseLm(in_object_, in_image_, k, pose);
  countInliers(object, image, k, pose, threshold2, &inliers);
  if (inliers.size() < best_inliers_.size()) {  // the refinement did not help: the hypothesis as it was
    pose = best;
    inliers = best_inliers_;
  }
  return true;
}

}  // namespace diminish
