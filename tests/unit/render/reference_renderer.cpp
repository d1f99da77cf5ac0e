#include "tests/unit/render/reference_renderer.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace diminish::reference {

namespace {

struct Hit {
  bool found = false;
  double t = std::numeric_limits<double>::infinity();
  int triangle = -1;
  double b[3] = {0, 0, 0};
};

// Nearest triangle along origin + t dir (t > 0), Moller-Trumbore, both faces.
Hit castRay(const TexturedModel& model, const Eigen::Vector3d& origin, const Eigen::Vector3d& dir) {
  Hit best;
  for (size_t i = 0; i < model.triangles.size(); ++i) {
    const Triangle& tri = model.triangles[i];
    const Eigen::Vector3d a = model.vertices[tri[0]].cast<double>();
    const Eigen::Vector3d e1 = model.vertices[tri[1]].cast<double>() - a;
    const Eigen::Vector3d e2 = model.vertices[tri[2]].cast<double>() - a;
    const Eigen::Vector3d p = dir.cross(e2);
    const double det = e1.dot(p);
    if (std::abs(det) < 1e-14) continue;
    const Eigen::Vector3d s = origin - a;
    const double u = s.dot(p) / det;
    if (u < 0 || u > 1) continue;
    const Eigen::Vector3d q = s.cross(e1);
    const double v = dir.dot(q) / det;
    if (v < 0 || u + v > 1) continue;
    const double t = e2.dot(q) / det;
    if (t <= 1e-9 || t >= best.t) continue;
    best = {true, t, static_cast<int>(i), {1 - u - v, u, v}};
  }
  return best;
}

Eigen::Vector3d pixelRay(const WorldToCamera& pose, const CameraIntrinsics& in, double u, double v) {
  const Eigen::Vector3d in_camera((u - in.cx) / in.fx, (v - in.cy) / in.fy, 1.0);
  return pose.rotation.transpose() * in_camera;
}

Eigen::Vector3d centreOf(const WorldToCamera& pose) { return -pose.rotation.transpose() * pose.translation; }

// Camera z of the surface at each texel centre of a (W / downscale) map, 0 where none.
cv::Mat depthMap(const TexturedModel& model, const Keyframe& kf, int downscale) {
  const CameraIntrinsics& in = kf.intrinsics;
  const int w = (in.width + downscale - 1) / downscale, h = (in.height + downscale - 1) / downscale;
  cv::Mat map(h, w, CV_64F, cv::Scalar(0));
  const Eigen::Vector3d origin = centreOf(kf.pose);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const double u = (x + 0.5) / w * in.width - 0.5, v = (y + 0.5) / h * in.height - 0.5;
      const Hit hit = castRay(model, origin, pixelRay(kf.pose, in, u, v));
      if (hit.found) map.at<double>(y, x) = kf.pose.apply(origin + hit.t * pixelRay(kf.pose, in, u, v)).z();
    }
  return map;
}

struct Projection {
  bool sees = false;
  double s = 0, t = 0, z = 0;  // texture coordinates and camera depth
};

// Where camera `kf` sees world point x: in front and inside its image (pixels -0.5..size-0.5).
Projection projectTo(const Keyframe& kf, const Eigen::Vector3d& x) {
  const Eigen::Vector3d c = kf.pose.rotation * x + kf.pose.translation;
  Projection p;
  p.z = c.z();
  if (p.z <= 0) return p;
  const CameraIntrinsics& in = kf.intrinsics;
  const double u = in.fx * c.x() / c.z() + in.cx, v = in.fy * c.y() / c.z() + in.cy;
  p.s = (u + 0.5) / in.width;
  p.t = (v + 0.5) / in.height;
  p.sees = p.s >= 0 && p.t >= 0 && p.s <= 1 && p.t <= 1;
  return p;
}

bool occludedIn(const cv::Mat& map, const Projection& p, double tolerance) {
  if (map.empty()) return false;
  const int x = std::min(static_cast<int>(p.s * map.cols), map.cols - 1);
  const int y = std::min(static_cast<int>(p.t * map.rows), map.rows - 1);
  const double d = map.at<double>(y, x);
  return d > 0 && p.z > d * (1 + tolerance);
}

// Bilinear, clamped to the edge, at texture coordinates (s, t); RGB in [0, 1] as B, G, R.
Eigen::Vector3d sampleBilinear(const cv::Mat& image, double s, double t) {
  const double px = s * image.cols - 0.5, py = t * image.rows - 0.5;
  const int x0 = static_cast<int>(std::floor(px)), y0 = static_cast<int>(std::floor(py));
  const double fx = px - x0, fy = py - y0;
  const auto at = [&](int x, int y) {
    x = std::clamp(x, 0, image.cols - 1);
    y = std::clamp(y, 0, image.rows - 1);
    if (image.channels() == 1) {
      const double g = image.at<uint8_t>(y, x) / 255.0;
      return Eigen::Vector3d(g, g, g);
    }
    const cv::Vec3b& px3 = image.at<cv::Vec3b>(y, x);
    return Eigen::Vector3d(px3[0] / 255.0, px3[1] / 255.0, px3[2] / 255.0);
  };
  return (1 - fy) * ((1 - fx) * at(x0, y0) + fx * at(x0 + 1, y0)) + fy * ((1 - fx) * at(x0, y0 + 1) + fx * at(x0 + 1, y0 + 1));
}

std::vector<FanChoice> choose(const TexturedModel& model, const WorldToCamera& current, const Params& params,
                              const std::vector<cv::Mat>& maps) {
  const Eigen::Vector3d t_cur = centreOf(current);
  const Eigen::Vector3d r_cur = current.rotation.row(2).transpose();
  std::vector<FanChoice> fans(model.vertices.size());
  for (size_t v = 0; v < model.vertices.size(); ++v) {
    const Eigen::Vector3d p = model.vertices[v].cast<double>();
    std::vector<std::pair<double, int>> scored;
    for (size_t i = 0; i < model.keyframes.size(); ++i) {
      const Keyframe& kf = model.keyframes[i];
      const Projection pr = projectTo(kf, p);
      if (!pr.sees) continue;
      if (params.visibility && occludedIn(maps[i], pr, params.visibility_tolerance)) continue;
      const Eigen::Vector3d t_i = centreOf(kf.pose);
      const Eigen::Vector3d r_i = kf.pose.rotation.row(2).transpose();
      const double w_ang = (t_i - p).normalized().dot((t_cur - p).normalized());
      const double w_res = std::max(0.0, 1.0 - ((p - t_i).norm() - (p - t_cur).norm()) / (p - t_i).norm());
      const double w_fov = std::max(params.v_min, std::min(1.0, r_i.dot(r_cur)));
      const double w = (params.alpha * w_ang + params.beta * w_res) * params.gamma * w_fov;
      if (w > 0) scored.emplace_back(w, static_cast<int>(i));
    }
    std::stable_sort(scored.begin(), scored.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
    // Relative weights: how far each camera falls short of one at the current camera's place
    // (floored: 1e-4 counts as the same place), measured against the best camera left out.
    const double best_possible = (params.alpha + params.beta) * params.gamma;
    const auto shortfall = [&](double w) { return std::max(1e-4, 1.0 - w / best_possible); };
    const bool has_excluded = static_cast<int>(scored.size()) > params.k;
    const double excluded_shortfall = has_excluded ? shortfall(scored[params.k].first) : 0.0;
    if (static_cast<int>(scored.size()) > params.k) scored.resize(params.k);
    std::vector<double> blend;
    for (const auto& s : scored) {
      if (!params.relative_weights || best_possible <= 0) {
        blend.push_back(s.first);
        continue;
      }
      const double pi = shortfall(s.first);
      blend.push_back(has_excluded ? std::max(0.0, 1.0 - pi / excluded_shortfall) / pi : 1.0 / pi);
    }
    double sum = 0;
    for (double b : blend) sum += b;
    if (sum <= 0) {  // every chosen camera ties with the one left out: the paper's weights
      blend.clear();
      for (const auto& s : scored) blend.push_back(s.first);
      sum = 0;
      for (double b : blend) sum += b;
    }
    for (size_t j = 0; j < scored.size(); ++j) {
      fans[v].cameras.push_back(scored[j].second);
      fans[v].weights.push_back(blend[j] / sum);
    }
  }
  return fans;
}

std::vector<cv::Mat> depthMaps(const TexturedModel& model, const Params& params) {
  std::vector<cv::Mat> maps(model.keyframes.size());
  if (params.visibility)
    for (size_t i = 0; i < maps.size(); ++i) maps[i] = depthMap(model, model.keyframes[i], params.visibility_downscale);
  return maps;
}

}  // namespace

std::vector<FanChoice> chooseCameras(const TexturedModel& model, const WorldToCamera& current, const Params& params) {
  return choose(model, current, params, depthMaps(model, params));
}

Image render(const TexturedModel& model, const WorldToCamera& pose, const CameraIntrinsics& view, const Params& params) {
  const std::vector<cv::Mat> maps = depthMaps(model, params);
  const std::vector<FanChoice> fans = choose(model, pose, params, maps);
  Image out;
  out.colour = cv::Mat(view.height, view.width, CV_8UC3, cv::Scalar::all(0));
  out.depth = cv::Mat(view.height, view.width, CV_32F, cv::Scalar(0));
  out.coverage = cv::Mat(view.height, view.width, CV_8U, cv::Scalar(0));
  const Eigen::Vector3d origin = centreOf(pose);
  for (int y = 0; y < view.height; ++y)
    for (int x = 0; x < view.width; ++x) {
      const Eigen::Vector3d dir = pixelRay(pose, view, x, y);
      const Hit hit = castRay(model, origin, dir);
      if (!hit.found) continue;
      const Eigen::Vector3d point = origin + hit.t * dir;
      out.depth.at<float>(y, x) = static_cast<float>(pose.apply(point).z());
      const Triangle& tri = model.triangles[hit.triangle];
      Eigen::Vector3d total = Eigen::Vector3d::Zero(), ratio = Eigen::Vector3d::Zero();
      double fan_weight = 0;
      for (int m = 0; m < 3; ++m) {
        const FanChoice& fan = fans[tri[m]];
        Eigen::Vector3d sum = Eigen::Vector3d::Zero();
        double weight = 0;
        for (size_t j = 0; j < fan.cameras.size(); ++j) {
          const Keyframe& kf = model.keyframes[fan.cameras[j]];
          const Projection pr = projectTo(kf, point);
          if (!pr.sees) continue;
          if (params.visibility && occludedIn(maps[fan.cameras[j]], pr, params.visibility_tolerance)) continue;
          sum += fan.weights[j] * sampleBilinear(kf.image, pr.s, pr.t);
          weight += fan.weights[j];
        }
        if (weight > 0) {
          total += hit.b[m] * sum / weight;
          fan_weight += hit.b[m];
        }
        const Eigen::Vector3f r = model.colour_ratios.empty() ? Eigen::Vector3f(1, 1, 1) : model.colour_ratios[tri[m]];
        // Ratios are R, G, B; colours here are B, G, R.
        ratio += hit.b[m] * Eigen::Vector3d(r[2], r[1], r[0]);
      }
      if (fan_weight <= 0) continue;
      const Eigen::Vector3d colour = (total / fan_weight).cwiseProduct(ratio);
      cv::Vec3b& px = out.colour.at<cv::Vec3b>(y, x);
      for (int c = 0; c < 3; ++c) px[c] = static_cast<uint8_t>(std::lround(std::clamp(colour[c], 0.0, 1.0) * 255));
      out.coverage.at<uint8_t>(y, x) = 255;
    }
  return out;
}

double psnr(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask) {
  double sum = 0;
  int64_t count = 0;
  for (int y = 0; y < a.rows; ++y)
    for (int x = 0; x < a.cols; ++x) {
      if (!mask.at<uint8_t>(y, x)) continue;
      for (int c = 0; c < a.channels(); ++c) {
        const double d = static_cast<double>(a.ptr<uint8_t>(y)[x * a.channels() + c]) - b.ptr<uint8_t>(y)[x * b.channels() + c];
        sum += d * d;
        ++count;
      }
    }
  if (count == 0) return 0;
  const double mse = sum / count;
  return mse == 0 ? 99.0 : 10 * std::log10(255.0 * 255.0 / mse);
}

}  // namespace diminish::reference
