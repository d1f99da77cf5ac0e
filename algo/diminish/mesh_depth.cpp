#include "algo/diminish/mesh_depth.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

namespace diminish {

namespace {

struct ScreenVertex {
  double u, v, inv_z;  // pinhole pixel and 1 / camera z (which interpolates linearly on screen)
};

// Scan-converts one triangle at the pixel centres inside it, keeping the nearest depth.
void rasterize(const ScreenVertex& a, const ScreenVertex& b, const ScreenVertex& c, cv::Mat& depth) {
  const double area = (b.u - a.u) * (c.v - a.v) - (c.u - a.u) * (b.v - a.v);
  if (!(std::abs(area) > 1e-12)) return;
  const double w = depth.cols, h = depth.rows;
  // Clamped in floating point first: a vertex just past the near plane can project very far.
  const double min_u = std::max(0.0, std::ceil(std::min({a.u, b.u, c.u})));
  const double max_u = std::min(w - 1, std::floor(std::max({a.u, b.u, c.u})));
  const double min_v = std::max(0.0, std::ceil(std::min({a.v, b.v, c.v})));
  const double max_v = std::min(h - 1, std::floor(std::max({a.v, b.v, c.v})));
  if (min_u > max_u || min_v > max_v) return;
  const ScreenVertex* p[3] = {&a, &b, &c};
  for (int y = int(min_v); y <= int(max_v); ++y) {
    float* row = depth.ptr<float>(y);
    for (int x = int(min_u); x <= int(max_u); ++x) {
      double inv_z = 0;
      bool inside = true;
      for (int k = 0; k < 3 && inside; ++k) {
        const ScreenVertex& s = *p[(k + 1) % 3];
        const ScreenVertex& t = *p[(k + 2) % 3];
        const double l = ((t.u - s.u) * (y - s.v) - (t.v - s.v) * (x - s.u)) / area;
        inside = l >= 0;
        inv_z += l * p[k]->inv_z;
      }
      if (!inside || !(inv_z > 0)) continue;
      const float z = float(1.0 / inv_z);
      if (row[x] == 0 || z < row[x]) row[x] = z;
    }
  }
}

}  // namespace

cv::Mat renderMeshDepth(const TexturedModel& model, const WorldToCamera& pose, const CameraIntrinsics& pinhole) {
  if (const std::string why = pinhole.validationError(); !why.empty())
    throw std::invalid_argument("mesh depth view: " + why);
  if (pinhole.hasDistortion())
    throw std::invalid_argument("mesh depth view must be a pinhole camera (pass intrinsics.withoutDistortion())");
  cv::Mat depth(pinhole.height, pinhole.width, CV_32F, cv::Scalar(0));
  std::vector<Eigen::Vector3d> camera(model.vertices.size());
  double max_z = 0;
  for (size_t i = 0; i < model.vertices.size(); ++i) {
    camera[i] = pose.apply(model.vertices[i].cast<double>());
    max_z = std::max(max_z, camera[i].z());
  }
  if (!(max_z > 0)) return depth;  // everything is behind the camera
  // Near plane relative to the scene's depth, so that any model scale works.
  const double near = max_z * 1e-4;
  auto project = [&](const Eigen::Vector3d& c) {
    return ScreenVertex{pinhole.fx * c.x() / c.z() + pinhole.cx, pinhole.fy * c.y() / c.z() + pinhole.cy, 1.0 / c.z()};
  };
  std::array<Eigen::Vector3d, 4> clipped;
  std::array<ScreenVertex, 4> screen;
  for (size_t t = 0; t < model.triangles.size(); ++t) {
    const Triangle& tri = model.triangles[t];
    for (uint32_t v : tri)
      if (v >= camera.size())
        throw std::invalid_argument("triangle " + std::to_string(t) + " indexes vertex " + std::to_string(v) + " of " +
                                    std::to_string(camera.size()));
    // Sutherland-Hodgman against z >= near: a triangle becomes at most a quad.
    int n = 0;
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d& cur = camera[tri[k]];
      const Eigen::Vector3d& next = camera[tri[(k + 1) % 3]];
      const bool cur_in = cur.z() >= near, next_in = next.z() >= near;
      if (cur_in) clipped[n++] = cur;
      if (cur_in != next_in) clipped[n++] = cur + (next - cur) * ((near - cur.z()) / (next.z() - cur.z()));
    }
    if (n < 3) continue;
    for (int k = 0; k < n; ++k) screen[k] = project(clipped[k]);
    for (int k = 1; k + 1 < n; ++k) rasterize(screen[0], screen[k], screen[k + 1], depth);
  }
  return depth;
}

float surfaceDepthAt(const cv::Mat& depth, const cv::Point2f& p, double max_step) {
  if (!(p.x >= 0 && p.y >= 0)) return 0;  // also rejects NaN
  const int x = int(std::lround(p.x)), y = int(std::lround(p.y));
  if (x < 1 || y < 1 || x >= depth.cols - 1 || y >= depth.rows - 1) return 0;
  float lo = depth.at<float>(y, x), hi = lo;
  for (int dy = -1; dy <= 1; ++dy) {
    const float* row = depth.ptr<float>(y + dy);
    for (int dx = -1; dx <= 1; ++dx) {
      const float d = row[x + dx];
      if (!(d > 0)) return 0;
      lo = std::min(lo, d);
      hi = std::max(hi, d);
    }
  }
  if (hi > lo * float(1 + max_step)) return 0;
  // The four neighbours of the sub-pixel position all lie in the 3x3 above.
  const int x0 = int(std::floor(p.x)), y0 = int(std::floor(p.y));
  const float ax = p.x - float(x0), ay = p.y - float(y0);
  const float* r0 = depth.ptr<float>(y0);
  const float* r1 = depth.ptr<float>(y0 + 1);
  return (1 - ay) * ((1 - ax) * r0[x0] + ax * r0[x0 + 1]) + ay * ((1 - ax) * r1[x0] + ax * r1[x0 + 1]);
}

}  // namespace diminish
