#include "algo/capture/bundle_adjustment.h"

#include <algorithm>
#include <cmath>

#include <ceres/ceres.h>
#include <ceres/rotation.h>

namespace diminish {

namespace {

// Residual of one observation: angle-axis + translation (world to camera), point, fixed K.
struct ReprojectionCost {
  ReprojectionCost(const Eigen::Vector2d& pixel, const CameraIntrinsics& k)
      : u(pixel.x()), v(pixel.y()), fx(k.fx), fy(k.fy), cx(k.cx), cy(k.cy) {}
  template <typename T>
  bool operator()(const T* const pose, const T* const point, T* residual) const {
    T p[3];
    ceres::AngleAxisRotatePoint(pose, point, p);
    p[0] += pose[3];
    p[1] += pose[4];
    p[2] += pose[5];
    if (p[2] <= T(1e-9)) p[2] = T(1e-9);
    residual[0] = T(fx) * p[0] / p[2] + T(cx) - T(u);
    residual[1] = T(fy) * p[1] / p[2] + T(cy) - T(v);
    return true;
  }
  double u, v, fx, fy, cx, cy;
};

double residualNorm(const Keyframe& kf, const Eigen::Vector3f& vertex, const Eigen::Vector2d& pixel) {
  const Eigen::Vector3d c = kf.pose.apply(vertex.cast<double>());
  if (c.z() <= 0) return 1e6;
  const Eigen::Vector2d proj(kf.intrinsics.fx * c.x() / c.z() + kf.intrinsics.cx,
                             kf.intrinsics.fy * c.y() / c.z() + kf.intrinsics.cy);
  return (proj - pixel).norm();
}

}  // namespace

void reprojectionStatistics(const TexturedModel& model, const std::vector<Observation>& observations, double& rms,
                            double& median) {
  std::vector<double> errors;
  errors.reserve(observations.size());
  double sum = 0;
  for (const Observation& o : observations) {
    const double e = residualNorm(model.keyframes[o.keyframe], model.vertices[o.vertex], o.pixel);
    errors.push_back(e);
    sum += e * e;
  }
  rms = errors.empty() ? 0 : std::sqrt(sum / errors.size());
  median = 0;
  if (!errors.empty()) {
    std::nth_element(errors.begin(), errors.begin() + errors.size() / 2, errors.end());
    median = errors[errors.size() / 2];
  }
}

BundleReport bundleAdjust(TexturedModel& model, const std::vector<Observation>& observations,
                          const BundleOptions& options) {
  BundleReport report;
  report.observations = observations.size();
  for (const Observation& o : observations)
    if (o.keyframe >= model.keyframes.size() || o.vertex >= model.vertices.size()) {
      report.message = "observation refers to keyframe " + std::to_string(o.keyframe) + " / vertex " +
                       std::to_string(o.vertex) + " that the model does not have";
      return report;
    }
  reprojectionStatistics(model, observations, report.rms_before_px, report.median_before_px);
  if (observations.size() < 10 || model.keyframes.size() < 2) {
    report.message = "too few observations or keyframes to adjust";
    report.rms_after_px = report.rms_before_px;
    report.median_after_px = report.median_before_px;
    return report;
  }

  std::vector<std::array<double, 6>> poses(model.keyframes.size());
  for (size_t i = 0; i < poses.size(); ++i) {
    const Eigen::Matrix3d r = model.keyframes[i].pose.rotation;
    ceres::RotationMatrixToAngleAxis(ceres::ColumnMajorAdapter3x3(r.data()), poses[i].data());
    for (int j = 0; j < 3; ++j) poses[i][3 + j] = model.keyframes[i].pose.translation[j];
  }
  std::vector<std::array<double, 3>> points(model.vertices.size());
  for (size_t i = 0; i < points.size(); ++i)
    for (int j = 0; j < 3; ++j) points[i][j] = model.vertices[i][j];

  const size_t keyframes = model.keyframes.size();
  size_t first_free = size_t(std::max(0, options.fixed_keyframes));
  if (options.window_keyframes > 0 && keyframes > size_t(options.window_keyframes))
    first_free = std::max(first_free, keyframes - size_t(options.window_keyframes));
  // A local adjustment moves only the points that a free keyframe sees.
  std::vector<char> point_free(model.vertices.size(), options.window_keyframes > 0 ? 0 : 1);
  if (options.window_keyframes > 0)
    for (const Observation& o : observations)
      if (o.keyframe >= first_free) point_free[o.vertex] = 1;

  ceres::Problem problem;
  for (const Observation& o : observations) {
    if (!point_free[o.vertex]) continue;
    auto* cost = new ceres::AutoDiffCostFunction<ReprojectionCost, 2, 6, 3>(
        new ReprojectionCost(o.pixel, model.keyframes[o.keyframe].intrinsics));
    problem.AddResidualBlock(cost, new ceres::HuberLoss(options.huber_px), poses[o.keyframe].data(),
                             points[o.vertex].data());
  }
  for (size_t i = 0; i < poses.size(); ++i) {
    if (!problem.HasParameterBlock(poses[i].data())) continue;
    if (!options.refine_poses || i < first_free) problem.SetParameterBlockConstant(poses[i].data());
  }

  ceres::Solver::Options solver;
  solver.linear_solver_type = ceres::SPARSE_SCHUR;
  if (!options.refine_poses) solver.linear_solver_type = ceres::DENSE_SCHUR;
  solver.max_num_iterations = options.max_iterations;
  solver.num_threads = options.threads;
  solver.minimizer_progress_to_stdout = false;
  solver.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(solver, &problem, &summary);
  report.iterations = int(summary.iterations.size());
  report.message = summary.BriefReport();
  if (!summary.IsSolutionUsable()) {
    report.rms_after_px = report.rms_before_px;
    report.median_after_px = report.median_before_px;
    return report;
  }

  for (size_t i = 0; i < poses.size(); ++i) {
    Eigen::Matrix3d r;
    ceres::AngleAxisToRotationMatrix(poses[i].data(), ceres::ColumnMajorAdapter3x3(r.data()));
    model.keyframes[i].pose.rotation = r;
    model.keyframes[i].pose.translation = Eigen::Vector3d(poses[i][3], poses[i][4], poses[i][5]);
  }
  for (size_t i = 0; i < points.size(); ++i)
    model.vertices[i] = Eigen::Vector3f(float(points[i][0]), float(points[i][1]), float(points[i][2]));
  report.ran = true;
  reprojectionStatistics(model, observations, report.rms_after_px, report.median_after_px);
  return report;
}

}  // namespace diminish
