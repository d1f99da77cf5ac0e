// Rigid camera poses whose direction is in the type's name, so a world-to-camera transform can
// never be used where a camera-to-world one was meant (the paper's t_i is a camera centre, which
// is the translation of CameraToWorld, not of WorldToCamera).
#pragma once

#include <Eigen/Geometry>

namespace diminish {

struct CameraToWorld;

// x_camera = R * x_world + t  (OpenCV's rvec/tvec, Middlebury's [R|t], COLMAP's images.txt).
struct WorldToCamera {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  static WorldToCamera fromRt(const Eigen::Matrix3d& r, const Eigen::Vector3d& t) { return {r, t}; }
  Eigen::Vector3d apply(const Eigen::Vector3d& world_point) const { return rotation * world_point + translation; }
  CameraToWorld inverse() const;
  Eigen::Matrix4d matrix() const;
  Eigen::Vector3d cameraCentre() const { return -rotation.transpose() * translation; }
  // Unit optical axis (camera +z) expressed in world coordinates: the paper's r_i.
  Eigen::Vector3d opticalAxis() const { return rotation.row(2).transpose(); }
  bool isFinite() const { return rotation.allFinite() && translation.allFinite(); }
  // True when the rotation is orthonormal with det +1 to within `tolerance`.
  bool isRigid(double tolerance = 1e-6) const;
};

// x_world = R * x_camera + t; t is the camera centre in world coordinates.
struct CameraToWorld {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Eigen::Vector3d apply(const Eigen::Vector3d& camera_point) const { return rotation * camera_point + translation; }
  WorldToCamera inverse() const;
  Eigen::Matrix4d matrix() const;
  const Eigen::Vector3d& cameraCentre() const { return translation; }
  Eigen::Vector3d opticalAxis() const { return rotation.col(2); }
};

// Motion from one camera to another: x_second = rotation * x_first + translation.
struct RelativePose {
  Eigen::Matrix3d rotation;
  Eigen::Vector3d translation;
};
RelativePose relativePose(const WorldToCamera& first, const WorldToCamera& second);
// The pose of a camera that moved by `motion` from the camera at `first`.
WorldToCamera applyMotion(const WorldToCamera& first, const RelativePose& motion);

// Nearest rotation matrix (SVD), for poses read from text with few digits. Also Kabsch's fit:
// for H = sum of to_i from_i^T, orthonormalize(H) is the rotation that best turns the from_i
// onto the to_i.
Eigen::Matrix3d orthonormalize(const Eigen::Matrix3d& r);
// Angle in radians between two rotations.
double rotationAngleBetween(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b);

}  // namespace diminish
