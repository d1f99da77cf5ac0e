// The paper's textured 3D model (T-3DM, section 3): M view-dependent images with their poses,
// N vertices, K triangles, N triangle fans and N RGB colour-ratio vectors, plus metadata.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "algo/core/camera_intrinsics.h"
#include "algo/core/pose.h"

namespace diminish {

// A keyframe's relocalization features (format 4): local features of its undistorted image, each
// with the world position of the scene point it shows (algo/diminish/relocalizer.h makes them).
// Empty when the model has none stored; the relocalizer then computes them at load.
struct RelocalizationFeatures {
  std::string kind;                     // which detector and descriptor made them ("orb", "sift", ...)
  std::vector<cv::Point2f> pixels;      // in the undistorted keyframe image
  std::vector<Eigen::Vector3f> points;  // world coordinates, one per pixel
  cv::Mat descriptors;                  // one row per feature: CV_8U (binary) or CV_32F
  bool empty() const { return pixels.empty(); }
};

struct Keyframe {
  int64_t id = -1;  // assigned by the store, increasing in insertion order
  CameraIntrinsics intrinsics;
  WorldToCamera pose;
  int64_t timestamp_ns = 0;
  cv::Mat image;  // CV_8UC1 or CV_8UC3 (BGR)
  RelocalizationFeatures features;
};

using Triangle = std::array<uint32_t, 3>;  // vertex indices, counter-clockwise in the meshing view

// Vertex `centre`, the triangles that contain it and its one-ring neighbours (section 3.2).
struct TriangleFan {
  uint32_t centre = 0;
  std::vector<uint32_t> triangles;
  std::vector<uint32_t> neighbours;
};

// Per-vertex RGB ratio between the live image and the IBR image (section 5); (1,1,1) = unchanged.
using ColourRatio = Eigen::Vector3f;

struct ModelMetadata {
  int format_version = 0;          // filled by the store
  std::string created_utc;         // ISO 8601
  std::string software_version;    // diminish version that wrote the model
  std::string camera_identity;     // stable id of the camera that captured it
  std::optional<CameraIntrinsics> calibration;  // the calibration the capture used
  // Which stored calibration that was (algo/calib/calibration_store.h; format 3); empty when the
  // intrinsics came from elsewhere (the dataset, a file, a given value).
  std::string calibration_id;
  // What one model unit means: "median-depth" (monocular bootstrap, median scene depth = 1),
  // "metre", or "dataset" (the source dataset's own units).
  std::string scale_convention = "dataset";
  double metres_per_unit = 0;      // 0 when unknown
  // How the camera moved while capturing (format 5): "parallax" (it moved: structure from motion,
  // the paper's model), "still" (it did not: one keyframe on a plane, algo/capture/still_camera.h)
  // or "rotation" (it only turned: keyframes about one centre on a sphere, rotation_sweep.h).
  // Models before format 5 are "parallax".
  std::string camera_motion = "parallax";
};

// A region of interest: where the object to diminish is, in model units and world coordinates.
// Two shapes:
// - a cylinder (section 4.2): the disc of `radius` centred on `base_centre` is swept `height`
//   along the unit `axis` (the base sits on the supporting surface, the axis usually points up);
// - an image region (format 6), when `outline` is not empty: the closed polygon through these
//   points (3 to kMaxRoiOutlinePoints), drawn on the picture and back-projected onto the model's
//   surface. Made for fixed and pan-tilt cameras, where the picture is the natural place to mark
//   an object; on a camera that moves it stays on the background surface, as a poster on a wall
//   would. The cylinder fields are then unused.
struct Roi {
  Eigen::Vector3d base_centre = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  double radius = 0;
  double height = 0;
  std::vector<Eigen::Vector3d> outline;

  bool isRegion() const { return !outline.empty(); }
  bool operator==(const Roi&) const = default;
};
constexpr size_t kMaxRoiOutlinePoints = 256;

// Empty when `outline` can be an image region's: 3 to kMaxRoiOutlinePoints finite points, not all
// the same; else why not ("the outline has 2 points (3 to 256)"). The store and the ROI checks
// of algo/diminish/roi.h share it.
inline std::string roiOutlineError(const std::vector<Eigen::Vector3d>& outline) {
  if (outline.size() < 3 || outline.size() > kMaxRoiOutlinePoints)
    return "the outline has " + std::to_string(outline.size()) + " points (3 to " + std::to_string(kMaxRoiOutlinePoints) + ")";
  for (const Eigen::Vector3d& p : outline)
    if (!p.allFinite()) return "an outline point is not finite";
  for (const Eigen::Vector3d& p : outline)
    if (p != outline.front()) return {};
  return "the outline's points are all the same";
}

struct TexturedModel {
  ModelMetadata metadata;
  std::vector<Keyframe> keyframes;
  std::vector<Eigen::Vector3f> vertices;
  std::vector<Triangle> triangles;
  std::vector<ColourRatio> colour_ratios;  // one per vertex, or empty (= all (1,1,1))
  std::vector<TriangleFan> fans;           // derived from triangles; one per vertex
  // Unit vector pointing up in the scene (against gravity), world coordinates; empty when unknown.
  std::optional<Eigen::Vector3d> scene_up;
  std::vector<Roi> rois;           // the objects to diminish, when chosen with the model
};

// Builds the N triangle fans from the triangle list (each vertex: incident triangles, one ring).
std::vector<TriangleFan> buildTriangleFans(const std::vector<Triangle>& triangles, size_t vertex_count);

}  // namespace diminish
