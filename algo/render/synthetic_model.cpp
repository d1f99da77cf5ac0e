#include "algo/render/synthetic_model.h"

#include <algorithm>
#include <cmath>
#include <random>

namespace diminish::synthetic {

WorldToCamera lookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, const Eigen::Vector3d& up) {
  const Eigen::Vector3d z = (target - eye).normalized();
  const Eigen::Vector3d x = z.cross(up).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d r;
  r.row(0) = x.transpose();
  r.row(1) = y.transpose();
  r.row(2) = z.transpose();
  return WorldToCamera::fromRt(r, -r * eye);
}

cv::Mat renderMesh(const std::vector<Eigen::Vector3f>& vertices, const std::vector<Triangle>& triangles,
                   const SurfaceColour& colour, const WorldToCamera& pose, const CameraIntrinsics& in, const cv::Vec3f& gain,
                   cv::Mat* depth_out) {
  const int w = in.width, h = in.height;
  cv::Mat image(h, w, CV_8UC3, cv::Scalar::all(0));
  cv::Mat depth(h, w, CV_32F, cv::Scalar(0));
  std::vector<Eigen::Vector3d> cam(vertices.size());
  for (size_t i = 0; i < vertices.size(); ++i) cam[i] = pose.apply(vertices[i].cast<double>());
  for (const Triangle& t : triangles) {
    Eigen::Vector3d c[3];
    double u[3], v[3];
    bool behind = false;
    for (int k = 0; k < 3; ++k) {
      c[k] = cam[t[k]];
      if (c[k].z() <= 1e-6) behind = true;
      u[k] = in.fx * c[k].x() / c[k].z() + in.cx;
      v[k] = in.fy * c[k].y() / c[k].z() + in.cy;
    }
    if (behind) continue;
    const double area = (u[1] - u[0]) * (v[2] - v[0]) - (u[2] - u[0]) * (v[1] - v[0]);
    if (std::abs(area) < 1e-12) continue;
    const int x0 = std::max(0, static_cast<int>(std::ceil(std::min({u[0], u[1], u[2]}))));
    const int x1 = std::min(w - 1, static_cast<int>(std::floor(std::max({u[0], u[1], u[2]}))));
    const int y0 = std::max(0, static_cast<int>(std::ceil(std::min({v[0], v[1], v[2]}))));
    const int y1 = std::min(h - 1, static_cast<int>(std::floor(std::max({v[0], v[1], v[2]}))));
    for (int y = y0; y <= y1; ++y) {
      for (int x = x0; x <= x1; ++x) {
        // Screen-space barycentrics, then perspective-correct ones.
        double l[3];
        for (int k = 0; k < 3; ++k) {
          const int a = (k + 1) % 3, b = (k + 2) % 3;
          l[k] = ((u[b] - u[a]) * (y - v[a]) - (v[b] - v[a]) * (x - u[a])) / area;
        }
        if (l[0] < 0 || l[1] < 0 || l[2] < 0) continue;
        const double inv_z = l[0] / c[0].z() + l[1] / c[1].z() + l[2] / c[2].z();
        const double z = 1.0 / inv_z;
        float& zbuf = depth.at<float>(y, x);
        if (zbuf > 0 && zbuf <= z) continue;
        zbuf = static_cast<float>(z);
        Eigen::Vector3f p = Eigen::Vector3f::Zero();
        for (int k = 0; k < 3; ++k) p += static_cast<float>(l[k] / c[k].z() * z) * vertices[t[k]];
        const cv::Vec3f bgr = colour(p);
        cv::Vec3b& px = image.at<cv::Vec3b>(y, x);
        for (int ch = 0; ch < 3; ++ch) px[ch] = cv::saturate_cast<uint8_t>(255.0f * bgr[ch] * gain[ch]);
      }
    }
  }
  if (depth_out) *depth_out = depth;
  return image;
}

namespace {

// A smooth pattern with some detail: misplaced texture shows, bilinear sampling stays accurate.
cv::Vec3f heightFieldColour(const Eigen::Vector3f& p) {
  const float b = 0.5f + 0.3f * std::sin(5.0f * p.x() + 2.0f * std::sin(3.0f * p.y()));
  const float g = 0.5f + 0.3f * std::sin(4.0f * p.y() + 1.3f) * std::cos(2.0f * p.x());
  const float r = 0.45f + 0.25f * std::cos(3.0f * (p.x() + p.y())) + 0.1f * std::sin(14.0f * p.x()) * std::sin(11.0f * p.y());
  return {b, g, r};
}

void addGrid(TexturedModel& model, int nx, int ny, float x0, float x1, float y0, float y1,
             const std::function<float(float, float)>& height) {
  const uint32_t base = static_cast<uint32_t>(model.vertices.size());
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      const float x = x0 + (x1 - x0) * i / (nx - 1), y = y0 + (y1 - y0) * j / (ny - 1);
      model.vertices.emplace_back(x, y, height(x, y));
    }
  for (int j = 0; j + 1 < ny; ++j)
    for (int i = 0; i + 1 < nx; ++i) {
      const uint32_t a = base + j * nx + i, b = a + 1, c = a + nx, d = c + 1;
      model.triangles.push_back({a, b, d});
      model.triangles.push_back({a, d, c});
    }
}

}  // namespace

CameraIntrinsics heightFieldIntrinsics(const HeightFieldOptions& o) {
  const double f = o.focal > 0 ? o.focal : o.image_width;
  return CameraIntrinsics::pinhole(o.image_width, o.image_height, f, f, (o.image_width - 1) / 2.0, (o.image_height - 1) / 2.0);
}

WorldToCamera capPose(double distance, double tilt_degrees, double azimuth_degrees) {
  const double t = tilt_degrees * M_PI / 180, a = azimuth_degrees * M_PI / 180;
  const Eigen::Vector3d eye = distance * Eigen::Vector3d(std::sin(t) * std::cos(a), std::sin(t) * std::sin(a), std::cos(t));
  return lookAt(eye, Eigen::Vector3d::Zero());
}

Scene makeHeightField(const HeightFieldOptions& o) {
  Scene scene;
  scene.colour = heightFieldColour;
  TexturedModel& model = scene.model;
  const float amp = o.amplitude;
  addGrid(model, o.grid, o.grid, -o.extent, o.extent, -o.extent, o.extent,
          [amp](float x, float y) { return amp * std::sin(2.5f * x) * std::cos(2.0f * y); });
  model.fans = buildTriangleFans(model.triangles, model.vertices.size());
  model.metadata.scale_convention = "dataset";

  std::mt19937 rng(o.seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const CameraIntrinsics intrinsics = heightFieldIntrinsics(o);
  const double max_tilt = o.max_tilt_degrees * M_PI / 180;
  std::vector<cv::Mat> shared;
  for (int i = 0; i < o.cameras; ++i) {
    // Uniform on the cap's area.
    const double cos_t = 1.0 - unit(rng) * (1.0 - std::cos(max_tilt));
    const double tilt = std::acos(cos_t), azimuth = 2 * M_PI * unit(rng);
    const Eigen::Vector3d eye =
        o.distance * Eigen::Vector3d(std::sin(tilt) * std::cos(azimuth), std::sin(tilt) * std::sin(azimuth), std::cos(tilt));
    // One draw per statement (argument order is unspecified; GCC's right-to-left order kept, so
    // that the models it made stay the same and clang builds make the same ones).
    const double target_y = o.aim_jitter * (2 * unit(rng) - 1);
    const double target_x = o.aim_jitter * (2 * unit(rng) - 1);
    const Eigen::Vector3d target(target_x, target_y, 0.0);
    Keyframe kf;
    kf.id = i;
    kf.intrinsics = intrinsics;
    kf.pose = lookAt(eye, target);
    kf.timestamp_ns = static_cast<int64_t>(i) * 33'000'000;
    cv::Vec3f gain(1, 1, 1);
    if (o.per_camera_gain)
      for (int c = 0; c < 3; ++c) gain[c] = static_cast<float>(0.7 + 0.3 * unit(rng));
    scene.gains.push_back(gain);
    if (!o.render_images) {
      // left empty
    } else if (o.distinct_images > 0 && static_cast<int>(shared.size()) >= o.distinct_images) {
      kf.image = shared[i % o.distinct_images];
    } else {
      kf.image = renderMesh(model.vertices, model.triangles, scene.colour, kf.pose, intrinsics, gain);
      if (o.distinct_images > 0) shared.push_back(kf.image);
    }
    model.keyframes.push_back(std::move(kf));
  }
  return scene;
}

Scene makeOccluderScene(int image_width, int image_height) {
  Scene scene;
  scene.colour = [](const Eigen::Vector3f& p) -> cv::Vec3f {
    if (p.z() > 0.3f) return {0.1f, 0.1f, 0.9f};  // the red square
    return {0.65f + 0.2f * std::sin(6.0f * p.x()), 0.55f + 0.2f * std::cos(5.0f * p.y()), 0.15f};
  };
  TexturedModel& model = scene.model;
  addGrid(model, 11, 11, -1, 1, -1, 1, [](float, float) { return 0.0f; });
  addGrid(model, 4, 4, -0.3f, 0.3f, -0.3f, 0.3f, [](float, float) { return 0.6f; });
  model.fans = buildTriangleFans(model.triangles, model.vertices.size());
  const double f = 0.8 * image_width;
  const CameraIntrinsics intrinsics =
      CameraIntrinsics::pinhole(image_width, image_height, f, f, (image_width - 1) / 2.0, (image_height - 1) / 2.0);
  const Eigen::Vector3d eyes[] = {{-1.6, 0, 2.2}, {1.6, 0, 2.2}, {0, -1.6, 2.2}};
  for (int i = 0; i < 3; ++i) {
    Keyframe kf;
    kf.id = i;
    kf.intrinsics = intrinsics;
    kf.pose = lookAt(eyes[i], Eigen::Vector3d::Zero());
    kf.image = renderMesh(model.vertices, model.triangles, scene.colour, kf.pose, intrinsics);
    scene.gains.push_back({1, 1, 1});
    model.keyframes.push_back(std::move(kf));
  }
  return scene;
}

}  // namespace diminish::synthetic
