// The zoom (both focal lengths times one scale, about the principal point) that best maps
// directions seen in a camera onto observed pixels, by least squares. With q a direction's
// image-plane position (x/z, y/z) at the focal length assumed and p an observed pixel's
// ((u - cx) / fx, (v - cy) / fy) at the same one, the scale s minimises the sum of |p - s q|^2:
// s = sum(p.q) / sum(q.q). Shared by the capture's rotation sweep and the tracker of a camera
// that only turns; no allocation.
#pragma once

#include <cmath>

#include <Eigen/Core>

namespace diminish {

class ZoomFit {
 public:
  // One direction in camera coordinates (in front of it) and the pixel it was seen at.
  void add(const Eigen::Vector3d& in_camera, double pixel_x, double pixel_y, double fx, double fy, double cx,
           double cy) {
    if (in_camera.z() <= 1e-9) return;
    const double qx = in_camera.x() / in_camera.z(), qy = in_camera.y() / in_camera.z();
    pq_ += (pixel_x - cx) / fx * qx + (pixel_y - cy) / fy * qy;
    qq_ += qx * qx + qy * qy;
  }
  // The scale; 1 without directions, and when it would move a pixel `half_diagonal_px` from the
  // principal point by less than `min_shift_px` (so that a fixed lens does not wander with noise).
  double scale(double half_diagonal_px, double min_shift_px) const {
    const double s = qq_ > 0 && pq_ > 0 ? pq_ / qq_ : 1;
    return std::isfinite(s) && std::abs(s - 1) * half_diagonal_px >= min_shift_px ? s : 1;
  }

 private:
  double pq_ = 0, qq_ = 0;
};

}  // namespace diminish
