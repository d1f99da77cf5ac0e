// The occluder `diminish eval` pastes into held-out frames: a textured box standing at a fixed
// world position, drawn with poses from an independent source (COLMAP reference trajectories,
// Middlebury calibration) so that it moves with the scene as a real object would, and never
// with the system's own pose estimate. Its mask is what the system must restore.
#pragma once

#include <array>
#include <cstdint>
#include <string>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "algo/core/camera_intrinsics.h"
#include "algo/core/pose.h"
#include "algo/model/textured_model.h"

namespace diminish::eval {

// The six faces of a box, named by their outward normal. Index into BoxOccluder::face_shade.
enum class BoxFace { PlusForward = 0, MinusForward, PlusSide, MinusSide, Top, Bottom };

// A textured box standing on a surface at a fixed world position: the eval's stand-in for a real object.
// Box axes: forward (width), side = up x forward (depth), up (height); the base is the face at height 0.
struct BoxOccluder {
  Eigen::Vector3d base_centre = Eigen::Vector3d::Zero();  // centre of the bottom face, world
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();          // unit, world
  Eigen::Vector3d forward = Eigen::Vector3d::UnitX();     // unit, orthogonal to up: the box's width direction
  double width = 1, depth = 1, height = 1;                // world units
  cv::Mat texture;  // CV_8UC3; empty: makeOccluderTexture()
  // Brightness factor per face (BoxFace order), so that the box's edges show even where two faces
  // carry the same texture. All 1: every face shows the texture exactly.
  std::array<double, 6> face_shade{1.0, 0.9, 0.95, 0.85, 1.05, 0.8};

  Eigen::Vector3d side() const { return up.cross(forward); }
  // The 8 corners, world: bottom face first (-f-s, +f-s, +f+s, -f+s), then the top face in the same order.
  std::array<Eigen::Vector3d, 8> corners() const;
  // Empty when usable; otherwise says what is wrong (axes not unit or not orthogonal, sizes, texture type).
  std::string validationError() const;
};

cv::Mat makeOccluderTexture(int size = 256, uint32_t seed = 1);  // deterministic, high-contrast, colourful pattern

// Paints the box into `frame` (CV_8UC1 or CV_8UC3, in place; grey frames get the texture's grey) as seen at `pose`
// through `intrinsics` INCLUDING its lens distortion (per pixel: unproject with CameraIntrinsics::unproject, ray-box
// intersection, bilinear texture lookup on the hit face; faces shaded slightly differently so edges are visible), and
// writes `mask` (CV_8U, frame size, 255 where the box covers). Nothing when the box is behind the camera.
//
// Each face shows the whole texture, upright and unmirrored as seen from outside (the side faces with
// their top row at the top of the box; the top and bottom faces with their top row towards -forward),
// sampled at pixel centres like cv::resize(INTER_LINEAR). A pixel is covered when the ray through its
// centre hits the box (no anti-aliasing: the mask is exactly the painted pixels).
// Throws std::invalid_argument on a bad box, a frame that is not 8-bit grey or BGR, or intrinsics
// whose size is not the frame's.
void renderOccluder(const BoxOccluder& box, const WorldToCamera& pose, const CameraIntrinsics& intrinsics,
                    cv::Mat& frame, cv::Mat& mask);

// The smallest upright cylinder (axis = up) containing the box, grown by `margin` (fraction): the ROI a user would draw.
// Its radius is half the box's diagonal footprint and its height the box's, both times (1 + margin);
// the base stays on the supporting surface.
Roi boundingCylinder(const BoxOccluder& box, double margin = 0.1);

}  // namespace diminish::eval
