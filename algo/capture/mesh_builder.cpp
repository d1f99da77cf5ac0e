#include "algo/capture/mesh_builder.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <unordered_map>

#include <opencv2/imgproc.hpp>

namespace diminish {

namespace {

constexpr double kDegree = M_PI / 180.0;

struct Projected {
  Eigen::Vector3d camera;  // camera-frame position
  cv::Point2f pixel;
  bool in_front = false;
};

Projected projectVertex(const Eigen::Vector3f& v, const WorldToCamera& pose, const CameraIntrinsics& camera) {
  Projected p;
  p.camera = pose.apply(v.cast<double>());
  p.in_front = p.camera.z() > 1e-6;
  if (p.in_front)
    p.pixel = cv::Point2f(float(camera.fx * p.camera.x() / p.camera.z() + camera.cx),
                          float(camera.fy * p.camera.y() / p.camera.z() + camera.cy));
  return p;
}

uint64_t pointKey(const cv::Point2f& p) {
  uint32_t x, y;
  std::memcpy(&x, &p.x, 4);
  std::memcpy(&y, &p.y, 4);
  return (uint64_t(x) << 32) | y;
}

double smallestAngle(const cv::Point2f& a, const cv::Point2f& b, const cv::Point2f& c) {
  const auto angle = [](cv::Point2f u, cv::Point2f v) {
    const double nu = cv::norm(u), nv = cv::norm(v);
    if (nu <= 0 || nv <= 0) return 0.0;
    return std::acos(std::clamp(double(u.dot(v)) / (nu * nv), -1.0, 1.0));
  };
  return std::min({angle(b - a, c - a), angle(a - b, c - b), angle(a - c, b - c)});
}

// Signed area, positive when (a, b, c) turn clockwise as displayed (image y points down).
double signedArea(const cv::Point2f& a, const cv::Point2f& b, const cv::Point2f& c) {
  return 0.5 * (double(b.x - a.x) * (c.y - a.y) - double(b.y - a.y) * (c.x - a.x));
}

bool drawable(const cv::Point2f& p) { return std::abs(p.x) < 1e5f && std::abs(p.y) < 1e5f; }

void fillTriangle(cv::Mat& mask, const cv::Point2f* p, double scale, const cv::Point2f& offset = {0, 0}) {
  constexpr int kShift = 4;
  cv::Point pts[3];
  for (int i = 0; i < 3; ++i)
    pts[i] = cv::Point(int(std::lround((p[i].x * scale - offset.x) * (1 << kShift))),
                       int(std::lround((p[i].y * scale - offset.y) * (1 << kShift))));
  cv::fillConvexPoly(mask, pts, 3, cv::Scalar(255), cv::LINE_8, kShift);
}

}  // namespace

MeshCulling MeshCulling::from(const CaptureOptions& options, const CameraIntrinsics& camera) {
  MeshCulling c;
  c.min_angle_deg = options.min_triangle_angle_deg;
  c.max_edge_px = options.max_edge_fraction * std::hypot(camera.width, camera.height);
  c.max_depth_ratio = options.max_depth_ratio;
  c.max_grazing_angle_deg = options.max_grazing_angle_deg;
  return c;
}

MeshStats& MeshStats::operator+=(const MeshStats& o) {
  delaunay += o.delaunay;
  kept += o.kept;
  degenerate += o.degenerate;
  long_edge += o.long_edge;
  depth_discontinuity += o.depth_discontinuity;
  overlapping += o.overlapping;
  return *this;
}

void rasteriseMesh(const std::vector<Triangle>& triangles, const std::vector<Eigen::Vector3f>& vertices,
                   const WorldToCamera& pose, const CameraIntrinsics& camera, cv::Mat& mask, int downscale) {
  mask.create((camera.height + downscale - 1) / downscale, (camera.width + downscale - 1) / downscale, CV_8U);
  mask.setTo(0);
  const double scale = 1.0 / downscale;
  for (const Triangle& t : triangles) {
    cv::Point2f p[3];
    bool ok = true;
    for (int i = 0; i < 3 && ok; ++i) {
      const Projected pr = projectVertex(vertices[t[i]], pose, camera);
      ok = pr.in_front && drawable(pr.pixel);
      p[i] = pr.pixel;
    }
    if (ok) fillTriangle(mask, p, scale);
  }
}

double meshCoverage(const std::vector<Triangle>& triangles, const std::vector<Eigen::Vector3f>& vertices,
                    const WorldToCamera& pose, const CameraIntrinsics& camera, cv::Mat& mask, int downscale) {
  rasteriseMesh(triangles, vertices, pose, camera, mask, downscale);
  return mask.empty() ? 0.0 : double(cv::countNonZero(mask)) / double(mask.total());
}

MeshStats extendMeshInView(std::vector<Triangle>& triangles, const std::vector<Eigen::Vector3f>& vertices,
                           const std::vector<uint32_t>& new_vertices, const WorldToCamera& pose,
                           const CameraIntrinsics& camera, const MeshCulling& culling,
                           const std::vector<char>* seen) {
  MeshStats stats;
  const auto is_seen = [&](uint32_t v) { return !seen || (*seen)[v]; };
  if (new_vertices.empty()) return stats;
  std::vector<char> is_new(vertices.size(), 0);
  for (uint32_t v : new_vertices) is_new[v] = 1;

  const cv::Rect2f bounds(-1.0f, -1.0f, float(camera.width) + 2, float(camera.height) + 2);
  cv::Subdiv2D subdiv(cv::Rect(-1, -1, camera.width + 2, camera.height + 2));
  std::vector<Projected> projected(vertices.size());
  std::unordered_map<int, uint32_t> model_vertex_of;  // Subdiv2D vertex id -> model vertex
  const auto insert = [&](uint32_t v) {
    projected[v] = projectVertex(vertices[v], pose, camera);
    const Projected& p = projected[v];
    if (!is_seen(v)) return;
    if (!p.in_front || !p.pixel.inside(bounds)) return;
    const int id = subdiv.insert(p.pixel);
    model_vertex_of.emplace(id, v);  // a duplicate position keeps the vertex inserted first
  };
  // Existing vertices first, so that a new vertex at the same position never replaces one.
  for (uint32_t v = 0; v < vertices.size(); ++v)
    if (!is_new[v]) insert(v);
  for (uint32_t v : new_vertices) insert(v);

  std::unordered_map<uint64_t, uint32_t> vertex_at;
  for (const auto& [id, v] : model_vertex_of) vertex_at.emplace(pointKey(subdiv.getVertex(id)), v);

  cv::Mat existing;
  const bool check_overlap = !triangles.empty();
  if (check_overlap) {
    if (!seen) {
      rasteriseMesh(triangles, vertices, pose, camera, existing, 1);
    } else {
      std::vector<Triangle> visible;
      for (const Triangle& t : triangles)
        if (is_seen(t[0]) && is_seen(t[1]) && is_seen(t[2])) visible.push_back(t);
      rasteriseMesh(visible, vertices, pose, camera, existing, 1);
    }
  }
  cv::Mat scratch;

  std::vector<cv::Vec6f> list;
  subdiv.getTriangleList(list);
  const double cos_grazing = std::cos(culling.max_grazing_angle_deg * kDegree);
  for (const cv::Vec6f& t : list) {
    cv::Point2f p[3] = {{t[0], t[1]}, {t[2], t[3]}, {t[4], t[5]}};
    uint32_t id[3];
    bool known = true;
    for (int i = 0; i < 3 && known; ++i) {
      const auto it = vertex_at.find(pointKey(p[i]));
      known = it != vertex_at.end();
      if (known) id[i] = it->second;
    }
    if (!known || id[0] == id[1] || id[1] == id[2] || id[0] == id[2]) continue;
    if (!is_new[id[0]] && !is_new[id[1]] && !is_new[id[2]]) continue;
    ++stats.delaunay;
    for (int i = 0; i < 3; ++i) p[i] = projected[id[i]].pixel;

    if (smallestAngle(p[0], p[1], p[2]) < culling.min_angle_deg * kDegree) {
      ++stats.degenerate;
      continue;
    }
    const double longest = std::max({cv::norm(p[1] - p[0]), cv::norm(p[2] - p[1]), cv::norm(p[0] - p[2])});
    if (longest > culling.max_edge_px) {
      ++stats.long_edge;
      continue;
    }
    const Eigen::Vector3d& a = projected[id[0]].camera;
    const Eigen::Vector3d& b = projected[id[1]].camera;
    const Eigen::Vector3d& c = projected[id[2]].camera;
    const double z_min = std::min({a.z(), b.z(), c.z()}), z_max = std::max({a.z(), b.z(), c.z()});
    const Eigen::Vector3d normal = (b - a).cross(c - a);
    const Eigen::Vector3d ray = (a + b + c) / 3.0;
    const double cos_view = std::abs(normal.normalized().dot(ray.normalized()));
    if (z_max > culling.max_depth_ratio * z_min || !(cos_view >= cos_grazing)) {
      ++stats.depth_discontinuity;
      continue;
    }
    if (check_overlap) {
      // Shared edges with the existing mesh are fine; interiors must not cover it.
      const cv::Point2f centroid = (p[0] + p[1] + p[2]) / 3.0f;
      cv::Point2f inset[3];
      for (int i = 0; i < 3; ++i) {
        const cv::Point2f d = centroid - p[i];
        const float len = float(cv::norm(d));
        inset[i] = len > 2.5f ? p[i] + d * (2.0f / len) : centroid;
      }
      cv::Rect box = cv::boundingRect(std::vector<cv::Point2f>(inset, inset + 3)) & cv::Rect(0, 0, existing.cols, existing.rows);
      if (box.area() > 0) {
        scratch.create(box.size(), CV_8U);
        scratch.setTo(0);
        fillTriangle(scratch, inset, 1.0, cv::Point2f(float(box.x), float(box.y)));
        cv::bitwise_and(scratch, existing(box), scratch);
        if (cv::countNonZero(scratch) > 0) {
          ++stats.overlapping;
          continue;
        }
      }
    }
    // Counter-clockwise as displayed: negative signed area in y-down coordinates.
    if (signedArea(p[0], p[1], p[2]) > 0) std::swap(id[1], id[2]);
    triangles.push_back({id[0], id[1], id[2]});
    ++stats.kept;
  }
  return stats;
}

std::vector<Triangle> meshFromView(const std::vector<Eigen::Vector3f>& vertices, const WorldToCamera& pose,
                                   const CameraIntrinsics& camera, const MeshCulling& culling, MeshStats* stats) {
  std::vector<Triangle> triangles;
  std::vector<uint32_t> all(vertices.size());
  for (uint32_t i = 0; i < all.size(); ++i) all[i] = i;
  const MeshStats s = extendMeshInView(triangles, vertices, all, pose, camera, culling);
  if (stats) *stats = s;
  return triangles;
}

}  // namespace diminish
