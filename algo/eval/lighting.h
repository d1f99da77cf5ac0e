// Simulated lighting changes for `diminish eval`. No data here holds a real lighting change, so
// the eval applies these to held-out frames and must report the results as simulated.
#pragma once

#include <string>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "algo/core/camera_intrinsics.h"
#include "algo/core/pose.h"

namespace diminish::eval {

struct LightingChange {
  // Per-channel (B, G, R) gain, ramped linearly from start to end over t in [0, 1].
  Eigen::Vector3d gain_start{1, 1, 1}, gain_end{1, 1, 1};
  // A point light moving from light_start to light_end (world), adding strength * max(0, n.l) / (1 + (d/falloff)^2)
  // on top of `ambient` (so its effect varies over the scene with its geometry); strength 0 disables it.
  Eigen::Vector3d light_start = Eigen::Vector3d::Zero(), light_end = Eigen::Vector3d::Zero();
  double strength = 0, ambient = 1, falloff = 1;

  // Empty when usable; otherwise says what is wrong (negative gains or ambient, falloff <= 0 with a light...).
  std::string validationError() const;
  Eigen::Vector3d gain(double t) const { return gain_start + t * (gain_end - gain_start); }
  Eigen::Vector3d lightPosition(double t) const { return light_start + t * (light_end - light_start); }
};

// frame *= gain(t) * light(t, p, n) where p, n come from `depth` (CV_32F camera z, 0 = unknown: light term = ambient)
// seen at `pose` through the pinhole `view` (normals from depth gradients, smoothed). Saturates at 255.
//
// `frame` is CV_8UC1 or CV_8UC3 (BGR), changed in place; a grey frame gets the luminance of the
// gain (0.114 B + 0.587 G + 0.299 R). `light` is ambient + strength * max(0, n.l) / (1 + (d/falloff)^2),
// with l the unit direction from the surface point to the light and d its distance, n facing the
// camera (a pixel with no depth beside it along its row or its column has no normal: ambient alone).
// The ambient term always applies (default 1, so a default change leaves frames as they are).
// With strength 0 the depth is not read and may be empty. `view` may carry distortion: its rays
// then come from CameraIntrinsics::undistortPixels. Results are rounded to nearest (cv::saturate_cast).
// Throws std::invalid_argument on t outside [0, 1], a bad change, or images and view of different sizes.
// Scratch buffers are kept per thread, so repeated calls at one size allocate nothing.
void applyLighting(cv::Mat& frame, double t, const LightingChange& change, const cv::Mat& depth,
                   const WorldToCamera& pose, const CameraIntrinsics& view);

}  // namespace diminish::eval
