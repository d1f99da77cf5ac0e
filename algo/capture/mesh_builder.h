// Triangle indexing (paper 3.2): a 2D Delaunay triangulation of the vertices' projections in
// one view, lifted to 3D. Beyond the paper, triangles are culled when they are degenerate
// slivers, span too much of the image, span a depth discontinuity or are seen edge-on; and a
// mesh can be extended from another view without duplicating or overlapping what exists.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "algo/capture/capture_options.h"
#include "algo/core/camera_intrinsics.h"
#include "algo/core/pose.h"
#include "algo/model/textured_model.h"

namespace diminish {

struct MeshCulling {
  double min_angle_deg = 6;
  double max_edge_px = 1e9;
  double max_depth_ratio = 1.35;
  double max_grazing_angle_deg = 82;
  static MeshCulling from(const CaptureOptions& options, const CameraIntrinsics& camera);
};

struct MeshStats {
  size_t delaunay = 0;          // triangles of the Delaunay triangulation that touch a new vertex
  size_t kept = 0;
  size_t degenerate = 0;        // smallest angle below the limit
  size_t long_edge = 0;
  size_t depth_discontinuity = 0;  // depth ratio or grazing angle
  size_t overlapping = 0;       // would cover triangles that already exist in this view
  MeshStats& operator+=(const MeshStats& o);
};

// Adds to `triangles` the Delaunay triangles, in the view (`pose`, ideal pinhole `camera`), of
// the vertices visible there that have at least one vertex in `new_vertices` and pass the
// culling; triangles that would overlap the existing ones in this view are left out. Existing
// vertices are reused (the new triangles connect to the mesh's border), none is duplicated.
// Triangles are counter-clockwise on the image as displayed (x right, y down). `seen`
// (optional, one flag per vertex) limits the view to the vertices observed in it: others, and
// triangles not wholly seen, are ignored (points on the far side of an object project into the
// image too).
MeshStats extendMeshInView(std::vector<Triangle>& triangles, const std::vector<Eigen::Vector3f>& vertices,
                           const std::vector<uint32_t>& new_vertices, const WorldToCamera& pose,
                           const CameraIntrinsics& camera, const MeshCulling& culling,
                           const std::vector<char>* seen = nullptr);

// The paper's case: the mesh of all `vertices` in one view.
std::vector<Triangle> meshFromView(const std::vector<Eigen::Vector3f>& vertices, const WorldToCamera& pose,
                                   const CameraIntrinsics& camera, const MeshCulling& culling, MeshStats* stats = nullptr);

// Fraction of the image (ideal pinhole `camera`) covered by the mesh seen from `pose`, measured
// on a raster `downscale` times smaller. `mask` is a reusable buffer.
double meshCoverage(const std::vector<Triangle>& triangles, const std::vector<Eigen::Vector3f>& vertices,
                    const WorldToCamera& pose, const CameraIntrinsics& camera, cv::Mat& mask, int downscale = 4);

// Rasterises the mesh seen from `pose` into `mask` (CV_8U, image size / downscale): 255 where a
// triangle with all vertices in front of the camera covers the pixel.
void rasteriseMesh(const std::vector<Triangle>& triangles, const std::vector<Eigen::Vector3f>& vertices,
                   const WorldToCamera& pose, const CameraIntrinsics& camera, cv::Mat& mask, int downscale = 1);

}  // namespace diminish
