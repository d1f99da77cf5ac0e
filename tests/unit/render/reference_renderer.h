// A CPU reference of the renderer's mathematics, written apart from the GPU path (it shares no
// weight, projection or sampling code with algo/render): double precision, ray casting per pixel,
// bilinear sampling by hand. Slow; only for tests on small models.
#pragma once

#include <opencv2/core.hpp>

#include "algo/core/camera_intrinsics.h"
#include "algo/core/pose.h"
#include "algo/model/textured_model.h"

namespace diminish::reference {

struct Params {
  int k = 3;
  double alpha = 1, beta = 1, gamma = 1, v_min = 0.1;
  // Blending weights relative to the best camera left out (the renderer's default), else the
  // paper's renormalised (4).
  bool relative_weights = true;
  bool visibility = false;
  double visibility_tolerance = 0.02;
  int visibility_downscale = 4;
};

struct Image {
  cv::Mat colour;    // CV_8UC3 BGR
  cv::Mat depth;     // CV_32F camera z, 0 where no surface
  cv::Mat coverage;  // CV_8U 255 where coloured
};

// Per fan (= per vertex), the chosen cameras and renormalised weights, best first.
struct FanChoice {
  std::vector<int> cameras;
  std::vector<double> weights;
};

// The section 3.4 selection, independently: equations (1)-(4) at each vertex, cameras that do not
// see it (behind, outside the image, occluded when params.visibility) excluded, top k, blending
// weights renormalised or relative (docs/rendering.md). Considers every camera.
std::vector<FanChoice> chooseCameras(const TexturedModel& model, const WorldToCamera& current, const Params& params);

// The IBR image at `pose` through `view` (pinhole): per pixel, the nearest triangle along the
// pixel ray; each of its three fans blends its cameras that see the point; the fans are weighted
// by the point's barycentric coordinates; times the interpolated colour ratio.
Image render(const TexturedModel& model, const WorldToCamera& pose, const CameraIntrinsics& view, const Params& params);

// PSNR (dB) of `a` against `b` (8-bit, same type) over the pixels where `mask` is non-zero.
double psnr(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask);

}  // namespace diminish::reference
