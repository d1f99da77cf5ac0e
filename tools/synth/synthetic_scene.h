// A synthetic-sequence generator for what real data cannot give: exact poses and intrinsics.
// A non-planar scene of textured quads (real photographs as textures) is ray cast by its own
// simple renderer, sharing no code with the project's GPU renderer, so tests that compare the
// two (or recover poses from the images) are not checking the code against itself.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "algo/core/camera_intrinsics.h"
#include "algo/core/pose.h"

namespace diminish::synth {

// The parallelogram origin + s * u_edge + t * v_edge, s, t in [0, 1]; texture (s, t) -> pixel
// (s * cols, t * rows). One-sided: nothing; quads are seen from both sides.
struct TexturedQuad {
  Eigen::Vector3d origin, u_edge, v_edge;
  cv::Mat texture;  // CV_8UC3 BGR
};

struct Scene {
  std::vector<TexturedQuad> quads;
  cv::Vec3b background{40, 40, 40};
};

// A table-top scene (world z is up, units are metres): a 2 x 2 m floor, a back wall, a box and a
// tilted board, textured with the given photographs (reused cyclically; at least one).
Scene tabletopScene(const std::vector<cv::Mat>& photographs);

// Photographs found on this machine to texture the scene with: Debian visp-images-data (Klimt,
// Solvay) and ../shared/data/templeRing when present. Empty when none is found.
std::vector<cv::Mat> defaultPhotographs(const std::string& shared_dir, const std::string& visp_dir);

// Camera looking from `centre` at `target` with world `up` (OpenCV axes: x right, y down, z forward).
WorldToCamera lookAt(const Eigen::Vector3d& centre, const Eigen::Vector3d& target,
                     const Eigen::Vector3d& up = Eigen::Vector3d::UnitZ());

struct PathOptions {
  int frames = 90;
  double radius = 1.6;          // distance of the orbit from the scene centre (m)
  double height = 0.9;          // camera height over the floor (m)
  double sweep_degrees = 40;    // azimuth swept over the sequence
  double height_swing = 0.15;   // up-down motion amplitude (m)
  int still_frames = 0;         // frames at the start with the camera at rest
};
// A smooth orbit around the scene centre (ease-in/out), as world-to-camera poses.
std::vector<WorldToCamera> orbitPath(const PathOptions& options);

struct RenderOptions {
  int supersampling = 2;     // per axis; anti-aliasing
  double noise_sigma = 0;    // Gaussian pixel noise (grey levels)
  double blur_sigma = 0;     // Gaussian blur (pixels), e.g. for motion-blurred frames
  unsigned seed = 1;
};

// Ray casts the scene through the (possibly distorted) camera. Returns CV_8UC3.
cv::Mat renderView(const Scene& scene, const CameraIntrinsics& camera, const WorldToCamera& pose,
                   const RenderOptions& options = {});

// Writes DIR/rgb/NNNNNN.png, DIR/rgb.txt and DIR/groundtruth.txt (TUM RGB-D layout, camera-to-world),
// and DIR/intrinsics.txt ("fx fy cx cy k1", the shared data's format). `fps` sets the timestamps.
void writeTumSequence(const std::string& dir, const Scene& scene, const CameraIntrinsics& camera,
                      const std::vector<WorldToCamera>& poses, const RenderOptions& options, double fps = 30);

}  // namespace diminish::synth
