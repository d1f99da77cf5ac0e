// Offline build of a T-3DM from posed images (beyond the paper): COLMAP, NeRF, Middlebury
// captures with known poses. Features are detected and matched across neighbouring views
// (SIFT: corners alone cannot be matched between stills far apart), matches are checked
// against the known epipolar geometry, chained into tracks and triangulated with the known
// poses; the mesh is built in a reference view and extended view by view where it does not
// reach yet; every image becomes a keyframe.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "algo/capture/bundle_adjustment.h"
#include "algo/capture/capture_options.h"
#include "algo/capture/mesh_builder.h"
#include "algo/model/textured_model.h"

namespace diminish {

struct PosedImage {
  cv::Mat image;  // grey or BGR
  CameraIntrinsics intrinsics;
  WorldToCamera pose;
  int64_t timestamp_ns = 0;
  std::string name;
};

struct OfflineOptions {
  int max_features = 4000;         // SIFT features per view
  double ratio = 0.8;              // Lowe's ratio test
  int neighbours = 4;              // views each view is matched with (nearest camera centres)
  double max_epipolar_px = 1.5;    // distance of a match to the known epipolar line
  double max_reprojection_px = 1.5;  // of a triangulated point in every view that sees it
  double min_angle_deg = 2.0;      // widest triangulation angle a point must have
  bool bundle_adjustment = true;   // refine the points (poses are known and stay fixed)
};

// A view's features, and which model vertex each one became (-1: none).
struct ViewFeatures {
  std::vector<cv::KeyPoint> keypoints;
  std::vector<cv::Point2f> ideal;  // distortion removed
  cv::Mat descriptors;
  std::vector<int32_t> vertex;
};

struct OfflineResult {
  TexturedModel model;
  std::vector<Observation> observations;
  std::vector<ViewFeatures> features;  // per input view
  BundleReport bundle;
  MeshStats mesh;
  size_t matches = 0, tracks = 0;
  std::string message;  // empty on success, else what went wrong
};

// Detects SIFT features of one view (with their ideal positions).
ViewFeatures detectViewFeatures(const PosedImage& view, int max_features);

OfflineResult buildFromPosedImages(const std::vector<PosedImage>& views, const CaptureOptions& capture,
                                   const OfflineOptions& options = {});

// Held-out check: the model's points found again by matching `view`'s features against those
// of the `compare_with` nearest training views; returns the distance (ideal pixels) between each
// match and the point projected with `view`'s pose.
std::vector<double> heldOutReprojectionErrors(const OfflineResult& built, const std::vector<PosedImage>& training,
                                              const PosedImage& view, const OfflineOptions& options,
                                              int compare_with = 2);

}  // namespace diminish
