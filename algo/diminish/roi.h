// Regions of interest. The cylindrical 3D bounding box of section 4.2: placed by a click
// (back-projected through the IBR depth like the features of section 4.1), adjusted by keyboard,
// projected into a mask. And image regions (a polygon or an ellipse drawn on the picture of a fixed
// or pan-tilt camera), back-projected the same way, vertex by vertex.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "algo/core/camera_intrinsics.h"
#include "algo/core/pose.h"
#include "algo/model/textured_model.h"

namespace diminish {

// The click marks where the object stands on its supporting surface: back-project `pixel` through `depth` (CV_32F
// camera z, 0 = none; median of a small neighbourhood) at `pose` through the pinhole `view`; the cylinder rises along
// `up`. nullopt when there is no depth there.
// The neighbourhood is 5 x 5 pixels; `depth` must be CV_32F of the view's size, `up` non-zero and finite, radius and
// height positive: otherwise std::invalid_argument says which. A pixel outside the image has no depth (nullopt).
std::optional<Roi> placeRoiAtPixel(cv::Point2f pixel, const cv::Mat& depth, const CameraIntrinsics& view,
                                           const WorldToCamera& pose, const Eigen::Vector3d& up, double radius,
                                           double height);
// Same, with the radius and height given in pixels at the base's depth (radius = px * z / fx, height = px * z / fy).
std::optional<Roi> placeRoiAtPixelSized(cv::Point2f pixel, double radius_px, double height_px, const cv::Mat& depth,
                                                const CameraIntrinsics& view, const WorldToCamera& pose,
                                                const Eigen::Vector3d& up);

// An image region: the polygon `outline` (pixels of the view; 3 to kMaxRoiOutlinePoints, finite,
// enclosing at least one pixel of area, else std::invalid_argument says why) back-projected onto
// the surface in `depth` at `pose`. Vertices outside the image are moved onto its border (nothing
// beyond it has depth); a vertex with no depth under it takes the median depth of those that have
// one, in the camera's frame. nullopt when no vertex has depth.
std::optional<Roi> placeRegionRoi(const std::vector<cv::Point2f>& outline, const cv::Mat& depth, const CameraIntrinsics& view,
                                  const WorldToCamera& pose);
// The polygon of `points` vertices on the ellipse centred on `centre` with semi-axes `radii`
// (pixels), its first axis turned `angle_deg` from the image's x axis towards y. Radii must be
// finite and positive and `points` at least 8: else std::invalid_argument.
std::vector<cv::Point2f> ellipseOutline(cv::Point2f centre, cv::Size2f radii, double angle_deg, int points = 48);

struct RoiAdjustment {
  Eigen::Vector3d move = Eigen::Vector3d::Zero();  // added to the base centre (model units)
  double radius_delta = 0, height_delta = 0;
  Eigen::Vector3d tilt = Eigen::Vector3d::Zero();  // rotation vector applied to the axis, radians
  double min_size = 1e-6;  // radius and height never shrink below this (model units)
};
// The axis turns about the base centre (the base stays on its surface), then the base moves.
// An image region only moves (every outline point); `regionAdjustmentError` says when an
// adjustment asks it for more.
Roi adjustRoi(const Roi& roi, const RoiAdjustment& adjustment);  // radius/height clamped > 0
std::string regionAdjustmentError(const RoiAdjustment& adjustment);  // empty when it only moves
// Empty when valid: a cylinder's fields finite, its axis a unit vector, radius and height > 0; a
// region's outline 3 to kMaxRoiOutlinePoints finite points, not all the same.
std::string roiValidationError(const Roi& roi);

// Where a model's ROIs may be: a box around the model's vertices and keyframe camera centres. An
// ROI whose base lies far outside it, or whose radius or height dwarfs it, diminishes nothing
// useful (a radius of 1e297 masks the whole image or nothing) and is refused.
struct RoiBounds {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double extent = 0;  // the diagonal of the box; 0: the model has no geometry (anything finite goes)
  static constexpr double kReach = 10;  // base within kReach * extent of the centre, size at most kReach * extent
};
RoiBounds roiBoundsOf(const TexturedModel& model);
// Empty when `roi` is valid (roiValidationError) and within `bounds` (a region: every outline
// point); else why not, in words.
std::string roiBoundsError(const Roi& roi, const RoiBounds& bounds);

// ORs the ROI's projection (filled; clipped at a near plane when partly behind the camera) into mask
// (CV_8U, view size, 255 inside). False when nothing of it is in front of the camera and in the image.
// The cylinder is drawn as the prism circumscribing it (64 sides), clipped against the view frustum, and every
// pixel whose square the projection touches is set: the mask never misses a pixel of the true silhouette and
// stays within two pixels of it. A region's outline is clipped to the view frustum, filled (it may be
// concave) and its edges drawn, so that it too covers every pixel its outline passes. An empty `mask` is
// created (zeros); one of another size or type, an invalid ROI or a view with distortion throw
// std::invalid_argument. Allocates nothing once its scratch buffers (per thread) have grown.
bool rasterizeRoi(const Roi& roi, const WorldToCamera& pose, const CameraIntrinsics& view, cv::Mat& mask);
// Same, and `filled` gets the bounding box of the pixels it drew (empty when it returns false).
bool rasterizeRoi(const Roi& roi, const WorldToCamera& pose, const CameraIntrinsics& view, cv::Mat& mask,
                  cv::Rect& filled);

}  // namespace diminish
