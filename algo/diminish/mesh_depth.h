// A CPU z-buffer of the model's triangles: the camera z of the nearest surface at every pixel
// centre of a pinhole view. For load-time work (the relocalizer's keyframe features need 3D
// positions, and keyframes are not drawn by the GPU renderer); never per frame.
#pragma once

#include <opencv2/core.hpp>

#include "algo/core/camera_intrinsics.h"
#include "algo/core/pose.h"
#include "algo/model/textured_model.h"

namespace diminish {

// CV_32F, pinhole.height x pinhole.width: camera z of the surface (perspective-correct, the same
// quantity as IbrFrame::depth), 0 where no triangle covers the pixel centre. Pixel (u, v) is the
// ray through the pinhole pixel (u, v) (OpenCV's convention, centres at integers). Triangles that
// cross the camera plane are clipped at a near plane rather than dropped. Throws
// std::invalid_argument when `pinhole` is invalid or has distortion, or a triangle indexes a
// missing vertex.
cv::Mat renderMeshDepth(const TexturedModel& model, const WorldToCamera& pose, const CameraIntrinsics& pinhole);

// The surface depth under a feature at sub-pixel `pixel` of a depth map (CV_32F, 0 = none):
// bilinear between its neighbours, or 0 when any of the 3x3 pixels around it has no surface or
// they differ by more than `max_step` (a fraction of the nearest): a feature on a depth edge has
// no single 3D position.
float surfaceDepthAt(const cv::Mat& depth, const cv::Point2f& pixel, double max_step);

}  // namespace diminish
