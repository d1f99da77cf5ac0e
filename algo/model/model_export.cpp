#include "algo/model/model_export.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <sstream>

#include <Eigen/Geometry>
#include <opencv2/imgcodecs.hpp>

#include "algo/model/model_store.h"

namespace diminish {

namespace fs = std::filesystem;

namespace {

[[noreturn]] void failWriting(const std::string& path, const std::string& problem) {
  throw ModelError(path + ": " + problem);
}

std::ofstream openOutput(const std::string& path, std::ios::openmode mode = std::ios::out) {
  std::ofstream out(path, mode | std::ios::trunc);
  if (!out) failWriting(path, "cannot be written");
  out << std::setprecision(17);
  return out;
}

void finish(std::ofstream& out, const std::string& path) {
  out.close();
  if (!out) failWriting(path, "write failed (disk full?)");
}

// RGB of the first keyframe that sees the vertex; grey images give r = g = b.
std::optional<std::array<uint8_t, 3>> vertexColour(const TexturedModel& model, const Eigen::Vector3f& vertex) {
  for (const Keyframe& keyframe : model.keyframes) {
    const std::optional<Eigen::Vector2d> pixel = projectIntoKeyframe(keyframe, vertex);
    if (!pixel) continue;
    const int u = std::clamp(int(std::lround(pixel->x())), 0, keyframe.image.cols - 1);
    const int v = std::clamp(int(std::lround(pixel->y())), 0, keyframe.image.rows - 1);
    if (keyframe.image.channels() == 1) {
      const uint8_t grey = keyframe.image.at<uint8_t>(v, u);
      return std::array<uint8_t, 3>{grey, grey, grey};
    }
    const cv::Vec3b bgr = keyframe.image.at<cv::Vec3b>(v, u);
    return std::array<uint8_t, 3>{bgr[2], bgr[1], bgr[0]};
  }
  return std::nullopt;
}

// COLMAP's name and parameters for our distortion model, the shortest that loses nothing.
std::string colmapCamera(const CameraIntrinsics& c) {
  const auto& d = c.distortion;
  std::ostringstream line;
  line << std::setprecision(17);
  // COLMAP puts the centre of the top-left pixel at (0.5, 0.5); OpenCV at (0, 0).
  line << c.width << " " << c.height << " " << c.fx << " " << c.fy << " " << c.cx + 0.5 << " " << c.cy + 0.5;
  if (!c.hasDistortion()) return "PINHOLE " + line.str();
  line << " " << d[0] << " " << d[1] << " " << d[2] << " " << d[3];
  if (d[4] == 0 && d[5] == 0 && d[6] == 0 && d[7] == 0) return "OPENCV " + line.str();
  line << " " << d[4] << " " << d[5] << " " << d[6] << " " << d[7];
  return "FULL_OPENCV " + line.str();
}

}  // namespace

std::optional<Eigen::Vector2d> projectIntoKeyframe(const Keyframe& keyframe, const Eigen::Vector3f& vertex) {
  const CameraIntrinsics& k = keyframe.intrinsics;
  const Eigen::Vector3d in_camera = keyframe.pose.apply(vertex.cast<double>());
  if (!(in_camera.z() > 1e-9)) return std::nullopt;
  // Far outside the field of view the distortion polynomial folds back into the image: keep
  // only points whose undistorted projection is near the image before distorting.
  const double u = k.fx * in_camera.x() / in_camera.z() + k.cx, v = k.fy * in_camera.y() / in_camera.z() + k.cy;
  if (u < -0.5 * k.width || u > 1.5 * k.width || v < -0.5 * k.height || v > 1.5 * k.height) return std::nullopt;
  const Eigen::Vector2d pixel = k.project(in_camera);
  if (pixel.x() < -0.5 || pixel.y() < -0.5 || pixel.x() >= k.width - 0.5 || pixel.y() >= k.height - 0.5)
    return std::nullopt;
  return pixel;
}

void exportPly(const TexturedModel& model, const std::string& path) {
  const bool with_colour = !model.keyframes.empty();
  std::ofstream out = openOutput(path, std::ios::binary);
  out << "ply\nformat binary_little_endian 1.0\ncomment diminish T-3DM export\n"
      << "element vertex " << model.vertices.size() << "\nproperty float x\nproperty float y\nproperty float z\n";
  if (with_colour) out << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  out << "element face " << model.triangles.size() << "\nproperty list uchar uint vertex_indices\nend_header\n";
  static_assert(std::endian::native == std::endian::little, "PLY writer assumes a little-endian host");
  for (const Eigen::Vector3f& vertex : model.vertices) {
    out.write(reinterpret_cast<const char*>(vertex.data()), 3 * sizeof(float));
    if (with_colour) {
      // Unseen vertices are written mid-grey.
      const std::array<uint8_t, 3> rgb = vertexColour(model, vertex).value_or(std::array<uint8_t, 3>{128, 128, 128});
      out.write(reinterpret_cast<const char*>(rgb.data()), 3);
    }
  }
  for (const Triangle& triangle : model.triangles) {
    const uint8_t corners = 3;
    out.write(reinterpret_cast<const char*>(&corners), 1);
    out.write(reinterpret_cast<const char*>(triangle.data()), 3 * sizeof(uint32_t));
  }
  finish(out, path);
}

std::string colmapImageName(const Keyframe& keyframe) {
  char name[64];
  std::snprintf(name, sizeof name, "keyframe_%06lld.png", static_cast<long long>(keyframe.id));
  return name;
}

ColmapExportSummary exportColmap(const TexturedModel& model, const std::string& directory) {
  std::error_code error;
  fs::create_directories(fs::path(directory) / "images", error);
  if (error) failWriting(directory, "cannot create the directory: " + error.message());
  ColmapExportSummary summary;

  // Cameras: one per distinct intrinsics, numbered from 1.
  std::vector<CameraIntrinsics> cameras;
  std::vector<size_t> camera_of_keyframe;
  for (const Keyframe& keyframe : model.keyframes) {
    auto it = std::find(cameras.begin(), cameras.end(), keyframe.intrinsics);
    if (it == cameras.end()) it = cameras.insert(cameras.end(), keyframe.intrinsics);
    camera_of_keyframe.push_back(size_t(it - cameras.begin()) + 1);
  }
  const std::string cameras_path = (fs::path(directory) / "cameras.txt").string();
  std::ofstream cameras_out = openOutput(cameras_path);
  cameras_out << "# Camera list with one line of data per camera:\n"
              << "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n# Number of cameras: " << cameras.size() << "\n";
  for (size_t i = 0; i < cameras.size(); ++i) cameras_out << i + 1 << " " << colmapCamera(cameras[i]) << "\n";
  finish(cameras_out, cameras_path);
  summary.cameras = cameras.size();

  // Images and their observations; tracks[v] collects (image id, index of the 2D point).
  std::vector<std::vector<std::pair<int64_t, size_t>>> tracks(model.vertices.size());
  const std::string images_path = (fs::path(directory) / "images.txt").string();
  std::ofstream images_out = openOutput(images_path);
  images_out << "# Image list with two lines of data per image:\n"
             << "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
             << "#   POINTS2D[] as (X, Y, POINT3D_ID)\n# Number of images: " << model.keyframes.size() << "\n";
  for (size_t k = 0; k < model.keyframes.size(); ++k) {
    const Keyframe& keyframe = model.keyframes[k];
    Eigen::Quaterniond q(keyframe.pose.rotation);
    if (q.w() < 0) q.coeffs() *= -1;  // one of the two equivalent signs, always the same
    const Eigen::Vector3d& t = keyframe.pose.translation;
    images_out << keyframe.id << " " << q.w() << " " << q.x() << " " << q.y() << " " << q.z() << " " << t.x() << " "
               << t.y() << " " << t.z() << " " << camera_of_keyframe[k] << " " << colmapImageName(keyframe) << "\n";
    size_t point_index = 0;
    for (size_t v = 0; v < model.vertices.size(); ++v) {
      const std::optional<Eigen::Vector2d> pixel = projectIntoKeyframe(keyframe, model.vertices[v]);
      if (!pixel) continue;
      if (point_index > 0) images_out << " ";
      images_out << pixel->x() + 0.5 << " " << pixel->y() + 0.5 << " " << v + 1;
      tracks[v].emplace_back(keyframe.id, point_index++);
    }
    images_out << "\n";
    summary.observations += point_index;
    const std::string image_path = (fs::path(directory) / "images" / colmapImageName(keyframe)).string();
    if (!cv::imwrite(image_path, keyframe.image)) failWriting(image_path, "cannot be written");
  }
  finish(images_out, images_path);
  summary.images = model.keyframes.size();

  // Points: vertex v is point v + 1; observations are exact projections, so the error is 0.
  const std::string points_path = (fs::path(directory) / "points3D.txt").string();
  std::ofstream points_out = openOutput(points_path);
  points_out << "# 3D point list with one line of data per point:\n"
             << "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
             << "# Number of points: " << model.vertices.size() << "\n";
  for (size_t v = 0; v < model.vertices.size(); ++v) {
    const Eigen::Vector3f& p = model.vertices[v];
    const std::array<uint8_t, 3> rgb = vertexColour(model, p).value_or(std::array<uint8_t, 3>{128, 128, 128});
    points_out << v + 1 << " " << p.x() << " " << p.y() << " " << p.z() << " " << int(rgb[0]) << " " << int(rgb[1])
               << " " << int(rgb[2]) << " 0";
    for (const auto& [image_id, index] : tracks[v]) points_out << " " << image_id << " " << index;
    points_out << "\n";
  }
  finish(points_out, points_path);
  summary.points = model.vertices.size();
  return summary;
}

}  // namespace diminish
