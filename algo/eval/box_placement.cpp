#include "algo/eval/box_placement.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <utility>

#include "algo/diminish/mesh_depth.h"
#include "algo/diminish/roi.h"
#include "algo/diminish/scene_up.h"

namespace diminish::eval {

BoxOccluder boxFacing(const WorldToCamera& pose, const Eigen::Vector3d& base_centre, const Eigen::Vector3d& up, double width,
                      double depth, double height) {
  BoxOccluder box;
  box.base_centre = base_centre;
  box.up = up;
  const Eigen::Vector3d right = pose.rotation.row(0).transpose();
  box.forward = (right - right.dot(up) * up).normalized();
  box.width = width;
  box.depth = depth;
  box.height = height;
  return box;
}

std::optional<BoxOccluder> boxAtPixel(cv::Point2f pixel, double width_px, double height_px, const cv::Mat& depth,
                                      const CameraIntrinsics& view, const WorldToCamera& pose, const Eigen::Vector3d& up) {
  const auto roi = placeRoiAtPixelSized(pixel, width_px / 2, height_px, depth, view, pose, up);
  if (!roi) return std::nullopt;
  return boxFacing(pose, roi->base_centre, roi->axis, 2 * roi->radius, 2 * roi->radius * 0.7, roi->height);
}

BoxOccluder placeHeldOutBox(const std::vector<Eigen::Vector3d>& points, const TexturedModel& model, const CameraIntrinsics& view,
                            const std::vector<WorldToCamera>& poses, double width_fraction,
                            const std::function<void(const std::string&)>& note) {
  if (poses.empty()) throw std::invalid_argument("placeHeldOutBox: no held-out views");
  const auto say = [&](const std::string& text) {
    if (note) note(text);
  };
  const WorldToCamera& middle = poses[poses.size() / 2];
  const Eigen::Vector2d target(0.5 * view.width, 0.55 * view.height);
  Eigen::Vector3d camera_up = Eigen::Vector3d::Zero();
  for (const WorldToCamera& pose : poses) camera_up -= pose.rotation.row(1).transpose();
  camera_up.normalize();
  std::string why;
  std::optional<ScenePlane> plane = estimateScenePlane(model, SceneUpOptions{}, &why);
  if (plane && plane->up.dot(camera_up) < std::cos(80 * M_PI / 180)) {
    why = "its normal is " + std::to_string(std::acos(plane->up.dot(camera_up)) * 180 / M_PI) + " deg from the cameras' up";
    plane.reset();
  }
  say(plane ? "the box stands on the dominant plane (" + std::to_string(int(100 * plane->fraction)) + "% of the vertices)"
            : "no supporting plane (" + why + "): the box stands on a scene point, upright to the cameras");
  const double reach = [&] {  // the box's width at the middle frame, about
    std::vector<double> z;
    for (const auto& v : model.vertices)
      if (const double d = middle.apply(v.cast<double>()).z(); d > 0) z.push_back(d);
    if (z.empty()) return 0.0;
    std::nth_element(z.begin(), z.begin() + z.size() / 2, z.end());
    return width_fraction * view.width * z[z.size() / 2] / view.fx;
  }();
  const auto offPlaneNear = [&](const Eigen::Vector3d& x) {
    for (const auto& v : model.vertices) {
      const Eigen::Vector3d w = v.cast<double>();
      if ((w - x).norm() < reach && std::abs(plane->up.dot(w) - plane->offset) > 3 * plane->tolerance) return true;
    }
    return false;
  };
  // Up: the dominant plane's normal, else the cameras' up.
  const Eigen::Vector3d up = plane ? plane->up : camera_up;
  const auto boxOn = [&](const Eigen::Vector3d& x) {
    const double width = width_fraction * view.width * middle.apply(x).z() / view.fx;
    return boxFacing(middle, x, up, width, 0.6 * width, 1.2 * width);
  };
  // Candidates: boxes wholly in view, with a margin, in every held-out frame (so that no frame
  // scores a clipped mask), nearest the target first.
  const double margin = 0.03 * std::min(view.width, view.height);
  const auto inView = [&](const BoxOccluder& box) {
    for (const WorldToCamera& pose : poses)
      for (const Eigen::Vector3d& corner : box.corners()) {
        const Eigen::Vector3d c = pose.apply(corner);
        if (c.z() <= 0) return false;
        const Eigen::Vector2d px = view.project(c);
        if (px.x() < margin || px.y() < margin || px.x() > view.width - margin || px.y() > view.height - margin) return false;
      }
    return true;
  };
  std::vector<std::pair<double, Eigen::Vector3d>> candidates;
  const auto onPlane = [&](const Eigen::Vector3d& x) { return plane && std::abs(plane->up.dot(x) - plane->offset) <= plane->tolerance; };
  for (const Eigen::Vector3d& x : points) {
    const Eigen::Vector3d c = middle.apply(x);
    if (c.z() <= 0 || !inView(boxOn(x))) continue;
    candidates.emplace_back((view.project(c) - target).norm(), x);
  }
  std::sort(candidates.begin(), candidates.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  // The model must cover what the box hides (else nothing could restore it): checked on the
  // first, middle and last held-out frames.
  std::vector<std::pair<const WorldToCamera*, cv::Mat>> depths;
  for (size_t j : {size_t(0), poses.size() / 2, poses.size() - 1})
    depths.emplace_back(&poses[j], renderMeshDepth(model, poses[j], view));
  double best_coverage = 0;  // of any candidate, in its worst frame
  const auto covered = [&](const BoxOccluder& box) {
    cv::Mat scratch, mask;
    double worst = 1;
    for (const auto& [pose, depth] : depths) {
      scratch = cv::Mat::zeros(view.height, view.width, CV_8U);
      renderOccluder(box, *pose, view, scratch, mask);
      const int inside = cv::countNonZero(mask);
      const cv::Mat hole = (depth <= 0) & mask;
      worst = std::min(worst, inside ? 1 - double(cv::countNonZero(hole)) / inside : 0.0);
    }
    best_coverage = std::max(best_coverage, worst);
    return worst >= 0.97;
  };
  // On the plane, clear of other objects, first; then anywhere the model covers.
  size_t near_objects = 0;
  for (bool anywhere : {false, true}) {
    if (anywhere && plane) say("no covered place on the plane; the box stands on any scene point");
    for (const auto& [distance, x] : candidates) {
      if (!anywhere && plane) {
        if (!onPlane(x)) continue;
        if (offPlaneNear(x)) {
          ++near_objects;
          continue;
        }
      }
      const BoxOccluder box = boxOn(x);
      if (covered(box)) return box;
    }
    if (!plane) break;
  }
  throw std::runtime_error("no place for the box stays in view and in the model over the held-out frames (" +
                           std::to_string(candidates.size()) + " candidates wholly in view, " + std::to_string(near_objects) +
                           " next to an object off the plane; the best covered " + std::to_string(int(100 * best_coverage)) +
                           "% of its pixels in its worst frame, 97% needed)");
}

}  // namespace diminish::eval
