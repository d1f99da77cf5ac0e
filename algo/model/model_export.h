// Writes a loaded model in standard formats, for inspection in other tools (MeshLab, COLMAP).
// Failures throw ModelError naming the output path.
#pragma once

#include <cstddef>
#include <optional>
#include <string>

#include <Eigen/Core>

#include "algo/model/textured_model.h"

namespace diminish {

// Where `vertex` appears in `keyframe`'s image (OpenCV pixel coordinates, distortion applied),
// when it is in front of the camera and inside the image. No occlusion test.
std::optional<Eigen::Vector2d> projectIntoKeyframe(const Keyframe& keyframe, const Eigen::Vector3f& vertex);

// Binary little-endian PLY: vertices (with RGB sampled from the first keyframe that sees each
// vertex, when the model has keyframes) and triangles as faces.
void exportPly(const TexturedModel& model, const std::string& path);

struct ColmapExportSummary {
  size_t cameras = 0;       // distinct intrinsics
  size_t images = 0;        // one per keyframe
  size_t points = 0;        // one per vertex
  size_t observations = 0;  // vertex projections inside an image
};

// A COLMAP text model in `directory` (created if missing): cameras.txt (PINHOLE, OPENCV or
// FULL_OPENCV), images.txt (world-to-camera poses and the 2D observations of every vertex that
// projects inside the image), points3D.txt (vertices with their tracks) and images/ with the
// keyframe images. COLMAP's pixel convention puts the top-left pixel's centre at (0.5, 0.5), so
// principal points and observations are shifted by half a pixel from ours.
ColmapExportSummary exportColmap(const TexturedModel& model, const std::string& directory);

// The file name a keyframe's image gets under images/.
std::string colmapImageName(const Keyframe& keyframe);

}  // namespace diminish
