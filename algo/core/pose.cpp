#include "algo/core/pose.h"

#include <algorithm>
#include <cmath>

#include <Eigen/SVD>

namespace diminish {

CameraToWorld WorldToCamera::inverse() const {
  return {rotation.transpose(), -rotation.transpose() * translation};
}

Eigen::Matrix4d WorldToCamera::matrix() const {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = rotation;
  m.topRightCorner<3, 1>() = translation;
  return m;
}

bool WorldToCamera::isRigid(double tolerance) const {
  if (!isFinite()) return false;
  const double orth = (rotation * rotation.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  return orth <= tolerance && std::abs(rotation.determinant() - 1.0) <= tolerance;
}

WorldToCamera CameraToWorld::inverse() const {
  return {rotation.transpose(), -rotation.transpose() * translation};
}

Eigen::Matrix4d CameraToWorld::matrix() const {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = rotation;
  m.topRightCorner<3, 1>() = translation;
  return m;
}

WorldToCamera applyMotion(const WorldToCamera& first, const RelativePose& motion) {
  return {motion.rotation * first.rotation, motion.rotation * first.translation + motion.translation};
}

RelativePose relativePose(const WorldToCamera& first, const WorldToCamera& second) {
  // x2 = R2 (R1^T (x1 - t1)) + t2
  const Eigen::Matrix3d r = second.rotation * first.rotation.transpose();
  return {r, second.translation - r * first.translation};
}

Eigen::Matrix3d orthonormalize(const Eigen::Matrix3d& r) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(r, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d out = svd.matrixU() * svd.matrixV().transpose();
  if (out.determinant() < 0) {
    Eigen::Matrix3d u = svd.matrixU();
    u.col(2) *= -1;
    out = u * svd.matrixV().transpose();
  }
  return out;
}

double rotationAngleBetween(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  const double c = std::clamp(((a.transpose() * b).trace() - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c);
}

}  // namespace diminish
