#include "algo/eval/lighting.h"

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

#include <opencv2/imgproc.hpp>

namespace diminish::eval {

namespace {

// Per-thread buffers: applyLighting is a free function called once per held-out frame.
struct LightingScratch {
  CameraIntrinsics rays_for;  // the view `rays` were made for (distorted views only)
  cv::Mat rays;               // CV_32FC2: normalised (x, y) of each pixel's ray
  cv::Mat points;             // CV_32FC3: camera-frame point of each pixel, z = 0 when unknown
  cv::Mat normals;            // CV_32FC3: unit normal facing the camera, 0 when unknown
  cv::Mat smoothed;
};

LightingScratch& scratch() {
  thread_local LightingScratch s;
  return s;
}

// Normalised ray of every pixel of a distorted view, made once per view.
const cv::Mat& distortedRays(const CameraIntrinsics& view, LightingScratch& s) {
  if (!s.rays.empty() && s.rays_for == view) return s.rays;
  std::vector<cv::Point2f> pixels;
  pixels.reserve(size_t(view.width) * view.height);
  for (int v = 0; v < view.height; ++v)
    for (int u = 0; u < view.width; ++u) pixels.emplace_back(float(u), float(v));
  const std::vector<cv::Point2f> ideal = view.undistortPixels(pixels);
  s.rays.create(view.height, view.width, CV_32FC2);
  for (int v = 0; v < view.height; ++v) {
    auto* row = s.rays.ptr<cv::Vec2f>(v);
    for (int u = 0; u < view.width; ++u) {
      const cv::Point2f& p = ideal[size_t(v) * view.width + u];
      row[u] = {float((p.x - view.cx) / view.fx), float((p.y - view.cy) / view.fy)};
    }
  }
  s.rays_for = view;
  return s.rays;
}

// Camera-frame points from depth, then normals from their central differences (one-sided where a
// neighbour is unknown), turned to face the camera and smoothed.
void surfaceFromDepth(const cv::Mat& depth, const CameraIntrinsics& view, LightingScratch& s) {
  const int w = depth.cols, h = depth.rows;
  const cv::Mat* rays = view.hasDistortion() ? &distortedRays(view, s) : nullptr;
  s.points.create(h, w, CV_32FC3);
  for (int v = 0; v < h; ++v) {
    const auto* z_row = depth.ptr<float>(v);
    auto* p_row = s.points.ptr<cv::Vec3f>(v);
    const auto* ray_row = rays ? rays->ptr<cv::Vec2f>(v) : nullptr;
    for (int u = 0; u < w; ++u) {
      const float z = z_row[u];
      if (!(z > 0) || !std::isfinite(z)) {
        p_row[u] = {0, 0, 0};
        continue;
      }
      const float x = ray_row ? ray_row[u][0] : float((u - view.cx) / view.fx);
      const float y = ray_row ? ray_row[u][1] : float((v - view.cy) / view.fy);
      p_row[u] = {x * z, y * z, z};
    }
  }
  s.normals.create(h, w, CV_32FC3);
  auto known = [&](int u, int v) { return s.points.at<cv::Vec3f>(v, u)[2] > 0; };
  for (int v = 0; v < h; ++v) {
    auto* n_row = s.normals.ptr<cv::Vec3f>(v);
    for (int u = 0; u < w; ++u) {
      n_row[u] = {0, 0, 0};
      if (!known(u, v)) continue;
      const int left = (u > 0 && known(u - 1, v)) ? u - 1 : u, right = (u + 1 < w && known(u + 1, v)) ? u + 1 : u;
      const int up = (v > 0 && known(u, v - 1)) ? v - 1 : v, down = (v + 1 < h && known(u, v + 1)) ? v + 1 : v;
      if (left == right || up == down) continue;
      const cv::Vec3f du = s.points.at<cv::Vec3f>(v, right) - s.points.at<cv::Vec3f>(v, left);
      const cv::Vec3f dv = s.points.at<cv::Vec3f>(down, u) - s.points.at<cv::Vec3f>(up, u);
      cv::Vec3f n = du.cross(dv);
      const float length = float(cv::norm(n));
      if (!(length > 0)) continue;
      n /= length;
      if (n.dot(s.points.at<cv::Vec3f>(v, u)) > 0) n = -n;  // face the camera
      n_row[u] = n;
    }
  }
  // Unknown normals are zero, so they drop out of the blur; renormalising undoes the weights.
  cv::GaussianBlur(s.normals, s.smoothed, cv::Size(7, 7), 2.0, 2.0, cv::BORDER_REPLICATE);
  for (int v = 0; v < h; ++v) {
    auto* n_row = s.normals.ptr<cv::Vec3f>(v);
    const auto* m_row = s.smoothed.ptr<cv::Vec3f>(v);
    for (int u = 0; u < w; ++u) {
      if (n_row[u] == cv::Vec3f(0, 0, 0)) continue;
      const float length = float(cv::norm(m_row[u]));
      n_row[u] = length > 0 ? m_row[u] / length : cv::Vec3f(0, 0, 0);
    }
  }
}

}  // namespace

std::string LightingChange::validationError() const {
  std::ostringstream why;
  if (!gain_start.allFinite() || !gain_end.allFinite() || gain_start.minCoeff() < 0 || gain_end.minCoeff() < 0)
    why << "gains must be finite and >= 0; ";
  if (!std::isfinite(ambient) || ambient < 0) why << "ambient " << ambient << " is not finite and >= 0; ";
  if (!std::isfinite(strength) || strength < 0) why << "strength " << strength << " is not finite and >= 0; ";
  if (strength != 0) {
    if (!std::isfinite(falloff) || falloff <= 0) why << "falloff " << falloff << " is not finite and positive; ";
    if (!light_start.allFinite() || !light_end.allFinite()) why << "the light positions are not finite; ";
  }
  std::string s = why.str();
  if (s.size() >= 2) s.resize(s.size() - 2);
  return s;
}

void applyLighting(cv::Mat& frame, double t, const LightingChange& change, const cv::Mat& depth,
                   const WorldToCamera& pose, const CameraIntrinsics& view) {
  if (frame.empty() || (frame.type() != CV_8UC1 && frame.type() != CV_8UC3))
    throw std::invalid_argument("applyLighting: the frame must be a non-empty CV_8UC1 or CV_8UC3 image");
  if (!std::isfinite(t) || t < 0 || t > 1)
    throw std::invalid_argument("applyLighting: t = " + std::to_string(t) + " is outside [0, 1]");
  if (const std::string why = change.validationError(); !why.empty())
    throw std::invalid_argument("applyLighting: bad lighting change: " + why);

  const Eigen::Vector3d gain = change.gain(t);
  const bool grey = frame.channels() == 1;
  const double grey_gain = 0.114 * gain[0] + 0.587 * gain[1] + 0.299 * gain[2];
  const int w = frame.cols, h = frame.rows;

  if (change.strength == 0) {
    const Eigen::Vector3d factor = gain * change.ambient;
    const double grey_factor = grey_gain * change.ambient;
    for (int v = 0; v < h; ++v) {
      auto* row = frame.ptr<uint8_t>(v);
      if (grey) {
        for (int u = 0; u < w; ++u) row[u] = cv::saturate_cast<uint8_t>(row[u] * grey_factor);
      } else {
        for (int u = 0; u < w; ++u)
          for (int c = 0; c < 3; ++c) row[3 * u + c] = cv::saturate_cast<uint8_t>(row[3 * u + c] * factor[c]);
      }
    }
    return;
  }

  if (depth.type() != CV_32FC1 || depth.size() != frame.size())
    throw std::invalid_argument("applyLighting: a point light needs a CV_32F depth image of the frame's size");
  if (const std::string why = view.validationError(); !why.empty())
    throw std::invalid_argument("applyLighting: bad view: " + why);
  if (view.width != w || view.height != h)
    throw std::invalid_argument("applyLighting: the view is " + std::to_string(view.width) + "x" +
                                std::to_string(view.height) + " but the frame is " + std::to_string(w) + "x" +
                                std::to_string(h));
  if (!pose.isFinite()) throw std::invalid_argument("applyLighting: the pose is not finite");

  LightingScratch& s = scratch();
  surfaceFromDepth(depth, view, s);
  const Eigen::Vector3d light = pose.apply(change.lightPosition(t));  // camera frame, like the points
  for (int v = 0; v < h; ++v) {
    auto* row = frame.ptr<uint8_t>(v);
    const auto* p_row = s.points.ptr<cv::Vec3f>(v);
    const auto* n_row = s.normals.ptr<cv::Vec3f>(v);
    for (int u = 0; u < w; ++u) {
      double term = change.ambient;
      if (n_row[u] != cv::Vec3f(0, 0, 0)) {
        const Eigen::Vector3d to_light = light - Eigen::Vector3d(p_row[u][0], p_row[u][1], p_row[u][2]);
        const double d = to_light.norm();
        if (d > 0) {
          const double facing = std::max(0.0, (n_row[u][0] * to_light[0] + n_row[u][1] * to_light[1] +
                                               n_row[u][2] * to_light[2]) / d);
          const double r = d / change.falloff;
          term += change.strength * facing / (1 + r * r);
        }
      }
      if (grey) {
        row[u] = cv::saturate_cast<uint8_t>(row[u] * grey_gain * term);
      } else {
        for (int c = 0; c < 3; ++c) row[3 * u + c] = cv::saturate_cast<uint8_t>(row[3 * u + c] * gain[c] * term);
      }
    }
  }
}

}  // namespace diminish::eval
