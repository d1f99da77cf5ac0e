// Synthetic T-3DMs with known geometry and appearance, for the renderer's tests and benchmarks: a
// mesh, a procedural surface colour, and keyframes whose images are software renders of that mesh
// at their poses, so the model is exactly consistent with its images. (tools/synth ray casts
// photographed quads into camera sequences; this makes whole models, meshes and keyframes.)
#pragma once

#include <functional>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "algo/core/camera_intrinsics.h"
#include "algo/core/pose.h"
#include "algo/model/textured_model.h"

namespace diminish::synthetic {

// Surface colour at a world point: B, G, R in [0, 1].
using SurfaceColour = std::function<cv::Vec3f(const Eigen::Vector3f&)>;

// The camera at `eye` looking at `target`, image rows going against `up` (OpenCV axes).
WorldToCamera lookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, const Eigen::Vector3d& up = Eigen::Vector3d::UnitY());

// Z-buffered software render at pixel centres (perspective-correct world point, then `colour`
// times `gain`), 8-bit BGR, black where there is no surface. `depth` (optional) gets camera z,
// 0 where there is no surface. Triangles with a corner behind the camera are skipped.
cv::Mat renderMesh(const std::vector<Eigen::Vector3f>& vertices, const std::vector<Triangle>& triangles,
                   const SurfaceColour& colour, const WorldToCamera& pose, const CameraIntrinsics& intrinsics,
                   const cv::Vec3f& gain = {1, 1, 1}, cv::Mat* depth = nullptr);

struct Scene {
  TexturedModel model;
  SurfaceColour colour;
  std::vector<cv::Vec3f> gains;  // per keyframe: its image is the surface colour times this
};

struct HeightFieldOptions {
  int grid = 20;             // grid x grid vertices, i.e. fans (20 -> 400 fans, 722 triangles)
  float extent = 1.0f;       // x and y in [-extent, extent]
  float amplitude = 0.12f;   // height of the bumps
  int cameras = 24;
  int image_width = 320, image_height = 240;
  double focal = 0;          // pixels; 0 = image width
  double distance = 2.6;     // from the origin
  double max_tilt_degrees = 40;  // cameras on a spherical cap, at most this far from the zenith
  double aim_jitter = 0.15;  // look-at points scatter this much around the origin
  bool per_camera_gain = true;  // view-dependent tint, so that which cameras blend shows
  bool render_images = true; // false: keyframes without images (for the camera selection alone)
  int distinct_images = 0;   // 0: render every keyframe at its pose; n > 0: render n and share
                             // them (benchmarks: the pixels do not matter, the memory does)
  unsigned seed = 1;
};
// A bumpy square surface seen from above by cameras on a cap.
Scene makeHeightField(const HeightFieldOptions& options);
CameraIntrinsics heightFieldIntrinsics(const HeightFieldOptions& options);
// A pose on the cap's circle at `tilt_degrees` from the zenith, `azimuth_degrees` around it,
// looking at the origin.
WorldToCamera capPose(double distance, double tilt_degrees, double azimuth_degrees);

// A background plane (z = 0, a smooth blue-green pattern) and a red square plane floating above
// its middle (z = 0.6), seen by three cameras: from -x, from +x and from -y. From the zenith, a
// band of background at x in [0.45, 0.9] is visible but hidden behind the red square in the -x
// camera (keyframe 0).
Scene makeOccluderScene(int image_width = 240, int image_height = 180);

}  // namespace diminish::synthetic
