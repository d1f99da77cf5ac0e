// Where the occluder (eval/occluder.h) stands: `diminish run --paste-box` puts it on the surface
// under a pixel of a tracked view; `diminish eval` finds it a place that stays in view and that
// the model covers over a block of held-out views.
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "algo/core/camera_intrinsics.h"
#include "algo/core/pose.h"
#include "algo/eval/occluder.h"
#include "algo/model/textured_model.h"

namespace diminish::eval {

// A box standing at `base_centre`, rising along `up` (unit), its width along the x axis of the
// camera at `pose` laid flat (orthogonal to `up`): it faces that camera.
BoxOccluder boxFacing(const WorldToCamera& pose, const Eigen::Vector3d& base_centre, const Eigen::Vector3d& up, double width,
                      double depth, double height);

// The box on the surface under `pixel` of `depth` (CV_32F camera z, 0 = none, seen at `pose`
// through the pinhole `view`), rising along `up`, `width_px` wide and `height_px` tall at that
// depth, 0.7 times as deep as wide, facing that camera. nullopt where no surface is under it.
std::optional<BoxOccluder> boxAtPixel(cv::Point2f pixel, double width_px, double height_px, const cv::Mat& depth,
                                      const CameraIntrinsics& view, const WorldToCamera& pose, const Eigen::Vector3d& up);

// `diminish eval`'s box for the held-out views `poses` (not empty; seen through the pinhole
// `view`): standing on one of `points` (model frame), `width_fraction` of the image width wide at
// the middle view, 0.6 of that deep and 1.2 tall, facing the middle view; wholly in view with a 3%
// margin in every view, the model covering at least 97% of it in the first, middle and last
// views; nearest the lower middle (0.5, 0.55) of the middle view first. When the model has a
// dominant plane whose normal is within 80 degrees of the cameras' up, the box rises along that
// normal and first tries the plane's points with no off-plane vertex within its width; else it
// rises along the cameras' up. `note` hears which it chose. Throws std::runtime_error saying why
// when no point qualifies.
BoxOccluder placeHeldOutBox(const std::vector<Eigen::Vector3d>& points, const TexturedModel& model, const CameraIntrinsics& view,
                            const std::vector<WorldToCamera>& poses, double width_fraction,
                            const std::function<void(const std::string&)>& note = {});

}  // namespace diminish::eval
