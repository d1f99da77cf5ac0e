#include "algo/eval/occluder.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

#include <opencv2/imgproc.hpp>

namespace diminish::eval {

namespace {

constexpr double kAxisTolerance = 1e-6;

// The face a ray crosses when it enters (or, from inside, leaves) the box, and where.
struct BoxHit {
  BoxFace face = BoxFace::Top;
  Eigen::Vector3d local;  // hit point in box coordinates (forward, side, up), base centre at 0
};

// Slab test in box coordinates: x in [-w/2, w/2], y in [-d/2, d/2], z in [0, h]. `direction`
// need not be unit; hits at parameter t <= 0 (behind the camera) do not count.
bool intersectBox(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction, const Eigen::Vector3d& lo,
                  const Eigen::Vector3d& hi, BoxHit& hit) {
  // Entering through the low side of axis k means the face whose normal is -axis k.
  static constexpr BoxFace kLowFace[3] = {BoxFace::MinusForward, BoxFace::MinusSide, BoxFace::Bottom};
  static constexpr BoxFace kHighFace[3] = {BoxFace::PlusForward, BoxFace::PlusSide, BoxFace::Top};
  double t_near = -std::numeric_limits<double>::infinity(), t_far = std::numeric_limits<double>::infinity();
  BoxFace near_face = BoxFace::Top, far_face = BoxFace::Top;
  for (int k = 0; k < 3; ++k) {
    if (std::abs(direction[k]) < 1e-15) {
      if (origin[k] < lo[k] || origin[k] > hi[k]) return false;
      continue;
    }
    const double t_lo = (lo[k] - origin[k]) / direction[k], t_hi = (hi[k] - origin[k]) / direction[k];
    const bool forwards = direction[k] > 0;
    const double t_enter = forwards ? t_lo : t_hi, t_leave = forwards ? t_hi : t_lo;
    if (t_enter > t_near) {
      t_near = t_enter;
      near_face = forwards ? kLowFace[k] : kHighFace[k];
    }
    if (t_leave < t_far) {
      t_far = t_leave;
      far_face = forwards ? kHighFace[k] : kLowFace[k];
    }
  }
  if (t_near > t_far || t_far <= 0) return false;
  // A camera inside the box sees the inside of the face it looks through.
  const bool outside = t_near > 0;
  hit.face = outside ? near_face : far_face;
  hit.local = origin + (outside ? t_near : t_far) * direction;
  return true;
}

// Texture coordinates in [0, 1]^2 of a hit: (right, down) as seen from outside the face, so the
// texture is upright and not mirrored. Right = outward normal x down; sides: down = -up; top and
// bottom: down = +forward.
Eigen::Vector2d faceCoordinates(const BoxHit& hit, double w, double d, double h) {
  const double x = hit.local.x(), y = hit.local.y(), z = hit.local.z();
  switch (hit.face) {
    case BoxFace::PlusForward: return {(y + d / 2) / d, (h - z) / h};
    case BoxFace::MinusForward: return {(d / 2 - y) / d, (h - z) / h};
    case BoxFace::PlusSide: return {(w / 2 - x) / w, (h - z) / h};
    case BoxFace::MinusSide: return {(x + w / 2) / w, (h - z) / h};
    case BoxFace::Top: return {(y + d / 2) / d, (x + w / 2) / w};
    case BoxFace::Bottom: return {(d / 2 - y) / d, (x + w / 2) / w};
  }
  return {0, 0};
}

// Bilinear BGR lookup at texture coordinates (a, b) in [0, 1], pixel centres at (i + 0.5) / size
// (cv::resize's INTER_LINEAR convention), clamped at the border.
cv::Vec3d sampleBilinear(const cv::Mat& texture, double a, double b) {
  const double x = std::clamp(a * texture.cols - 0.5, 0.0, texture.cols - 1.0);
  const double y = std::clamp(b * texture.rows - 0.5, 0.0, texture.rows - 1.0);
  const int x0 = int(x), y0 = int(y);
  const int x1 = std::min(x0 + 1, texture.cols - 1), y1 = std::min(y0 + 1, texture.rows - 1);
  const double fx = x - x0, fy = y - y0;
  const auto* row0 = texture.ptr<cv::Vec3b>(y0);
  const auto* row1 = texture.ptr<cv::Vec3b>(y1);
  cv::Vec3d c;
  for (int ch = 0; ch < 3; ++ch) {
    const double top = row0[x0][ch] + fx * (row0[x1][ch] - row0[x0][ch]);
    const double bottom = row1[x0][ch] + fx * (row1[x1][ch] - row1[x0][ch]);
    c[ch] = top + fy * (bottom - top);
  }
  return c;
}

const cv::Mat& defaultTexture() {
  static const cv::Mat texture = makeOccluderTexture();
  return texture;
}

// The pixel rectangle that can hold the box: the bounding box of its edges projected with
// distortion, plus a margin for the curve between samples. The whole image when that is not
// safe: a corner behind (or on) the camera plane, or an edge point so far outside the view that
// the distortion polynomial may fold it back into the image.
cv::Rect candidateRegion(const std::array<Eigen::Vector3d, 8>& corners_in_camera, const CameraIntrinsics& intrinsics) {
  const cv::Rect image(0, 0, intrinsics.width, intrinsics.height);
  double scale = 0;
  for (const auto& c : corners_in_camera) scale = std::max(scale, c.norm());
  for (const auto& c : corners_in_camera)
    if (c.z() <= 1e-9 * scale) return image;

  // The widest normalised radius any image pixel unprojects to (at the image corners).
  double safe_radius = 0;
  if (intrinsics.hasDistortion()) {
    for (double u : {-0.5, intrinsics.width - 0.5})
      for (double v : {-0.5, intrinsics.height - 0.5})
        safe_radius = std::max(safe_radius, intrinsics.unproject({u, v}).head<2>().norm());
    safe_radius *= 1.5;
  }
  static constexpr int kEdges[12][2] = {{0, 1}, {1, 2}, {2, 3}, {3, 0}, {4, 5}, {5, 6},
                                        {6, 7}, {7, 4}, {0, 4}, {1, 5}, {2, 6}, {3, 7}};
  // A pinhole maps edges to straight lines: the corners suffice.
  const int samples = intrinsics.hasDistortion() ? 64 : 1;
  double min_u = std::numeric_limits<double>::infinity(), min_v = min_u, max_u = -min_u, max_v = -min_u;
  for (const auto& edge : kEdges) {
    for (int i = 0; i <= samples; ++i) {
      const double s = double(i) / samples;
      const Eigen::Vector3d p = (1 - s) * corners_in_camera[edge[0]] + s * corners_in_camera[edge[1]];
      if (intrinsics.hasDistortion() && (p.head<2>() / p.z()).norm() > safe_radius) return image;
      const Eigen::Vector2d uv = intrinsics.project(p);
      min_u = std::min(min_u, uv.x());
      max_u = std::max(max_u, uv.x());
      min_v = std::min(min_v, uv.y());
      max_v = std::max(max_v, uv.y());
    }
  }
  const double margin = 2;
  const int u0 = int(std::floor(std::max(min_u - margin, -1.0))), v0 = int(std::floor(std::max(min_v - margin, -1.0)));
  const int u1 = int(std::ceil(std::min(max_u + margin, double(intrinsics.width))));
  const int v1 = int(std::ceil(std::min(max_v + margin, double(intrinsics.height))));
  if (u1 <= u0 || v1 <= v0) return {};
  return cv::Rect(u0, v0, u1 - u0 + 1, v1 - v0 + 1) & image;
}

}  // namespace

std::array<Eigen::Vector3d, 8> BoxOccluder::corners() const {
  const Eigen::Vector3d f = forward * (width / 2), s = side() * (depth / 2), u = up * height;
  const Eigen::Vector3d& b = base_centre;
  return {b - f - s, b + f - s, b + f + s, b - f + s, b - f - s + u, b + f - s + u, b + f + s + u, b - f + s + u};
}

std::string BoxOccluder::validationError() const {
  std::ostringstream why;
  if (!base_centre.allFinite()) why << "base_centre is not finite; ";
  if (!up.allFinite() || std::abs(up.norm() - 1) > kAxisTolerance) why << "up is not a unit vector; ";
  if (!forward.allFinite() || std::abs(forward.norm() - 1) > kAxisTolerance) why << "forward is not a unit vector; ";
  if (std::abs(up.dot(forward)) > kAxisTolerance) why << "forward is not orthogonal to up; ";
  if (!(std::isfinite(width) && std::isfinite(depth) && std::isfinite(height) && width > 0 && depth > 0 && height > 0))
    why << "width, depth and height must be finite and positive (" << width << ", " << depth << ", " << height << "); ";
  if (!texture.empty() && texture.type() != CV_8UC3) why << "texture is not CV_8UC3; ";
  for (double shade : face_shade)
    if (!std::isfinite(shade) || shade < 0) {
      why << "face_shade holds a negative or non-finite factor; ";
      break;
    }
  std::string s = why.str();
  if (s.size() >= 2) s.resize(s.size() - 2);
  return s;
}

cv::Mat makeOccluderTexture(int size, uint32_t seed) {
  if (size < 16 || size > 8192)
    throw std::invalid_argument("makeOccluderTexture: size " + std::to_string(size) + " is outside 16..8192");
  cv::RNG rng(seed);
  // An 8x8 board of saturated colours whose brightness alternates like a chessboard, so it stays
  // high-contrast once converted to grey.
  cv::Mat hsv(size, size, CV_8UC3);
  const int cells = 8;
  for (int cy = 0; cy < cells; ++cy)
    for (int cx = 0; cx < cells; ++cx) {
      const cv::Rect cell(cx * size / cells, cy * size / cells, (cx + 1) * size / cells - cx * size / cells,
                          (cy + 1) * size / cells - cy * size / cells);
      const int hue = rng.uniform(0, 180);
      hsv(cell).setTo(cv::Scalar(hue, 255, (cx + cy) % 2 ? 110 : 255));
    }
  cv::Mat texture;
  cv::cvtColor(hsv, texture, cv::COLOR_HSV2BGR);
  // Black and white blobs and strokes across the cells give corners for trackers at any scale.
  const int thickness = std::max(1, size / 96);
  for (int i = 0; i < 24; ++i) {
    const cv::Scalar ink = i % 2 ? cv::Scalar(255, 255, 255) : cv::Scalar(0, 0, 0);
    // One draw per statement: the order in which a constructor's arguments are evaluated is
    // unspecified (GCC goes right to left, clang left to right), and with the draws inside one
    // call the "deterministic" texture differed between compilers. GCC's order is kept, so that
    // the figures measured with it stay as they were.
    const int ay = rng.uniform(0, size);
    const int ax = rng.uniform(0, size);
    const int by = rng.uniform(0, size);
    const int bx = rng.uniform(0, size);
    const cv::Point a(ax, ay), b(bx, by);
    if (i % 3 == 0)
      cv::circle(texture, a, rng.uniform(size / 40 + 1, size / 12 + 2), ink, cv::FILLED, cv::LINE_8);
    else
      cv::line(texture, a, b, ink, thickness, cv::LINE_8);
  }
  return texture;
}

void renderOccluder(const BoxOccluder& box, const WorldToCamera& pose, const CameraIntrinsics& intrinsics,
                    cv::Mat& frame, cv::Mat& mask) {
  if (const std::string why = box.validationError(); !why.empty())
    throw std::invalid_argument("renderOccluder: bad box: " + why);
  if (frame.empty() || (frame.type() != CV_8UC1 && frame.type() != CV_8UC3))
    throw std::invalid_argument("renderOccluder: the frame must be a non-empty CV_8UC1 or CV_8UC3 image");
  if (const std::string why = intrinsics.validationError(); !why.empty())
    throw std::invalid_argument("renderOccluder: bad intrinsics: " + why);
  if (intrinsics.width != frame.cols || intrinsics.height != frame.rows)
    throw std::invalid_argument("renderOccluder: intrinsics are for " + std::to_string(intrinsics.width) + "x" +
                                std::to_string(intrinsics.height) + " but the frame is " + std::to_string(frame.cols) +
                                "x" + std::to_string(frame.rows));
  if (!pose.isFinite()) throw std::invalid_argument("renderOccluder: the pose is not finite");

  mask.create(frame.size(), CV_8UC1);
  mask.setTo(0);

  std::array<Eigen::Vector3d, 8> corners = box.corners();
  bool any_in_front = false;
  for (auto& c : corners) {
    c = pose.apply(c);
    any_in_front |= c.z() > 0;
  }
  if (!any_in_front) return;
  const cv::Rect region = candidateRegion(corners, intrinsics);
  if (region.empty()) return;

  // Rays in box coordinates: origin = the camera centre, direction = M * (x, y, 1).
  Eigen::Matrix3d box_axes;
  box_axes.col(0) = box.forward;
  box_axes.col(1) = box.side();
  box_axes.col(2) = box.up;
  const Eigen::Matrix3d to_box = box_axes.transpose() * pose.rotation.transpose();
  const Eigen::Vector3d origin = box_axes.transpose() * (pose.cameraCentre() - box.base_centre);
  const Eigen::Vector3d lo(-box.width / 2, -box.depth / 2, 0), hi(box.width / 2, box.depth / 2, box.height);

  const cv::Mat& texture = box.texture.empty() ? defaultTexture() : box.texture;
  const bool grey = frame.channels() == 1;
  BoxHit hit;
  for (int v = region.y; v < region.y + region.height; ++v) {
    auto* mask_row = mask.ptr<uint8_t>(v);
    auto* frame_row = frame.ptr<uint8_t>(v);
    for (int u = region.x; u < region.x + region.width; ++u) {
      const Eigen::Vector3d ray = intrinsics.unproject({double(u), double(v)});
      if (!intersectBox(origin, to_box * ray, lo, hi, hit)) continue;
      const Eigen::Vector2d ab = faceCoordinates(hit, box.width, box.depth, box.height);
      const cv::Vec3d colour = sampleBilinear(texture, ab.x(), ab.y()) * box.face_shade[size_t(hit.face)];
      mask_row[u] = 255;
      if (grey) {
        frame_row[u] = cv::saturate_cast<uint8_t>(0.114 * colour[0] + 0.587 * colour[1] + 0.299 * colour[2]);
      } else {
        for (int ch = 0; ch < 3; ++ch) frame_row[3 * u + ch] = cv::saturate_cast<uint8_t>(colour[ch]);
      }
    }
  }
}

Roi boundingCylinder(const BoxOccluder& box, double margin) {
  if (const std::string why = box.validationError(); !why.empty())
    throw std::invalid_argument("boundingCylinder: bad box: " + why);
  if (!std::isfinite(margin) || margin < 0)
    throw std::invalid_argument("boundingCylinder: margin " + std::to_string(margin) + " is not a finite value >= 0");
  Roi roi;
  roi.base_centre = box.base_centre;
  roi.axis = box.up;
  roi.radius = 0.5 * std::hypot(box.width, box.depth) * (1 + margin);
  roi.height = box.height * (1 + margin);
  return roi;
}

}  // namespace diminish::eval
