#include "algo/diminish/scene_up.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include <Eigen/Eigenvalues>

#include "algo/core/numbers.h"

namespace diminish {

namespace {

// What "near the plane" is measured against: how far the vertices spread around their median
// point. (Not the camera distance: an object filmed from close by, such as templeRing's temple,
// would find a "plane" in any slab a tenth of its own size thick.)
double sceneScale(const TexturedModel& model) {
  const size_t n = model.vertices.size();
  const size_t step = std::max<size_t>(1, n / 4000);
  Eigen::Vector3d centre;
  std::vector<double> values;
  for (int axis = 0; axis < 3; ++axis) {
    values.clear();
    for (size_t i = 0; i < n; i += step) values.push_back(model.vertices[i][axis]);
    centre[axis] = medianInPlace(values);
  }
  values.clear();
  for (size_t i = 0; i < n; i += step) values.push_back((model.vertices[i].cast<double>() - centre).norm());
  return medianInPlace(values);
}

struct Plane {
  Eigen::Vector3d normal;
  double offset = 0;
};

size_t countInliers(const std::vector<Eigen::Vector3d>& points, const Plane& plane, double tolerance) {
  size_t count = 0;
  for (const auto& p : points)
    if (std::abs(plane.normal.dot(p) - plane.offset) <= tolerance) ++count;
  return count;
}

// Least-squares plane through the points within `tolerance` of `plane` (smallest principal axis).
std::optional<Plane> refine(const std::vector<Eigen::Vector3d>& points, const Plane& plane, double tolerance) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  size_t count = 0;
  for (const auto& p : points)
    if (std::abs(plane.normal.dot(p) - plane.offset) <= tolerance) mean += p, ++count;
  if (count < 3) return std::nullopt;
  mean /= static_cast<double>(count);
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (const auto& p : points)
    if (std::abs(plane.normal.dot(p) - plane.offset) <= tolerance) scatter += (p - mean) * (p - mean).transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(scatter);
  if (solver.info() != Eigen::Success) return std::nullopt;
  Plane refined;
  refined.normal = solver.eigenvectors().col(0).normalized();  // eigenvalues ascend
  if (refined.normal.dot(plane.normal) < 0) refined.normal = -refined.normal;
  refined.offset = refined.normal.dot(mean);
  if (!refined.normal.allFinite() || !std::isfinite(refined.offset)) return std::nullopt;
  return refined;
}

void say(std::string* why, const std::string& text) {
  if (why) *why = text;
}

}  // namespace

std::optional<ScenePlane> estimateScenePlane(const TexturedModel& model, const SceneUpOptions& options, std::string* why) {
  if (options.iterations < 1 || !(options.relative_tolerance > 0) || !(options.min_fraction >= 0 && options.min_fraction <= 1)) {
    say(why, "bad scene-up options: iterations must be >= 1, relative_tolerance > 0, min_fraction in [0, 1]");
    return std::nullopt;
  }
  const size_t n = model.vertices.size();
  const size_t needed = std::max<size_t>({3, options.min_inliers,
                                          static_cast<size_t>(std::ceil(options.min_fraction * static_cast<double>(n)))});
  if (n < needed) {
    say(why, "the model has " + std::to_string(n) + " vertices; a plane needs at least " + std::to_string(needed));
    return std::nullopt;
  }
  std::vector<Eigen::Vector3d> points;
  points.reserve(n);
  for (const auto& v : model.vertices) {
    if (!v.allFinite()) {
      say(why, "the model has a non-finite vertex");
      return std::nullopt;
    }
    points.push_back(v.cast<double>());
  }
  const double scale = sceneScale(model);
  if (!(scale > 0)) {
    say(why, "the model's vertices all coincide (no scale to measure a plane against)");
    return std::nullopt;
  }
  const double tolerance = options.relative_tolerance * scale;

  std::mt19937 rng(options.seed);
  std::uniform_int_distribution<size_t> pick(0, n - 1);
  std::optional<Plane> best;
  size_t best_count = 0;
  for (int i = 0; i < options.iterations; ++i) {
    const Eigen::Vector3d& a = points[pick(rng)];
    const Eigen::Vector3d& b = points[pick(rng)];
    const Eigen::Vector3d& c = points[pick(rng)];
    const Eigen::Vector3d normal = (b - a).cross(c - a);
    // Nearly collinear samples give a normal that means nothing.
    if (normal.norm() < 1e-9 * scale * scale) continue;
    Plane plane{normal.normalized(), 0};
    plane.offset = plane.normal.dot(a);
    const size_t count = countInliers(points, plane, tolerance);
    if (count > best_count) best = plane, best_count = count;
  }
  if (!best) {
    say(why, "every RANSAC sample of three vertices was degenerate (the vertices are nearly collinear)");
    return std::nullopt;
  }
  // Two rounds of least squares on the inliers: the plane settles, its inlier set with it.
  for (int round = 0; round < 2; ++round)
    if (auto refined = refine(points, *best, tolerance)) best = refined;
  const size_t inliers = countInliers(points, *best, tolerance);
  const double fraction = static_cast<double>(inliers) / static_cast<double>(n);
  if (inliers < needed) {
    char text[200];
    std::snprintf(text, sizeof text,
                  "no dominant plane: the best plane holds %zu of %zu vertices (%.0f%%) within %.3g model units; "
                  "at least %zu are needed",
                  inliers, n, 100 * fraction, tolerance, needed);
    say(why, text);
    return std::nullopt;
  }

  ScenePlane result;
  result.up = best->normal;
  result.offset = best->offset;
  result.inliers = inliers;
  result.fraction = fraction;
  result.tolerance = tolerance;
  for (const auto& keyframe : model.keyframes) {
    const double side = result.up.dot(keyframe.pose.cameraCentre()) - result.offset;
    if (side > tolerance) ++result.cameras_above;
    if (side < -tolerance) ++result.cameras_below;
  }
  if (result.cameras_above == result.cameras_below) {
    say(why, model.keyframes.empty()
                 ? std::string("the model has no keyframes to tell which side of its dominant plane is up")
                 : "as many keyframe cameras lie on each side of the dominant plane (" +
                       std::to_string(result.cameras_above) + "): which side is up is unknown");
    return std::nullopt;
  }
  if (result.cameras_below > result.cameras_above) {
    result.up = -result.up;
    result.offset = -result.offset;
    std::swap(result.cameras_above, result.cameras_below);
  }
  return result;
}

std::optional<Eigen::Vector3d> estimateSceneUp(const TexturedModel& model, std::string* why) {
  const auto plane = estimateScenePlane(model, SceneUpOptions{}, why);
  if (!plane) return std::nullopt;
  return plane->up;
}

}  // namespace diminish
