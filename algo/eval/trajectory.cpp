#include "algo/eval/trajectory.h"

#include <cmath>

#include <Eigen/Geometry>

namespace diminish::eval {

Similarity alignSimilarity(const std::vector<Eigen::Vector3d>& source, const std::vector<Eigen::Vector3d>& target) {
  Similarity s;
  const size_t n = std::min(source.size(), target.size());
  if (n < 3) return s;
  Eigen::Matrix3Xd a(3, n), b(3, n);
  for (size_t i = 0; i < n; ++i) {
    a.col(i) = source[i];
    b.col(i) = target[i];
  }
  const Eigen::Matrix4d t = Eigen::umeyama(a, b, true);
  if (!t.allFinite()) return s;
  const Eigen::Matrix3d sr = t.topLeftCorner<3, 3>();
  s.scale = std::cbrt(sr.determinant());
  if (!(s.scale > 0)) return Similarity{};
  s.rotation = sr / s.scale;
  s.translation = t.topRightCorner<3, 1>();
  return s;
}

double pathLength(const std::vector<Eigen::Vector3d>& p) {
  double length = 0;
  for (size_t i = 1; i < p.size(); ++i) length += (p[i] - p[i - 1]).norm();
  return length;
}

TrajectoryError absoluteTrajectoryError(const std::vector<Eigen::Vector3d>& estimated,
                                        const std::vector<Eigen::Vector3d>& reference) {
  TrajectoryError e;
  e.pairs = std::min(estimated.size(), reference.size());
  e.alignment = alignSimilarity(estimated, reference);
  double sum = 0;
  for (size_t i = 0; i < e.pairs; ++i) {
    const double d = (e.alignment.apply(estimated[i]) - reference[i]).norm();
    sum += d * d;
    e.ate_max = std::max(e.ate_max, d);
  }
  e.ate_rmse = e.pairs ? std::sqrt(sum / e.pairs) : 0;
  e.path_length = pathLength(std::vector<Eigen::Vector3d>(reference.begin(), reference.begin() + e.pairs));
  e.relative = e.path_length > 0 ? e.ate_rmse / e.path_length : 0;
  return e;
}

}  // namespace diminish::eval
