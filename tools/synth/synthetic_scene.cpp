#include "tools/synth/synthetic_scene.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <random>
#include <stdexcept>

#include <Eigen/Geometry>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace diminish::synth {

namespace {

TexturedQuad quad(const Eigen::Vector3d& origin, const Eigen::Vector3d& u, const Eigen::Vector3d& v,
                  const cv::Mat& texture) {
  return {origin, u, v, texture};
}

cv::Vec3b sampleBilinear(const cv::Mat& tex, double x, double y) {
  x = std::clamp(x, 0.0, tex.cols - 1.001);
  y = std::clamp(y, 0.0, tex.rows - 1.001);
  const int x0 = int(x), y0 = int(y);
  const double fx = x - x0, fy = y - y0;
  const cv::Vec3b& a = tex.at<cv::Vec3b>(y0, x0);
  const cv::Vec3b& b = tex.at<cv::Vec3b>(y0, x0 + 1);
  const cv::Vec3b& c = tex.at<cv::Vec3b>(y0 + 1, x0);
  const cv::Vec3b& d = tex.at<cv::Vec3b>(y0 + 1, x0 + 1);
  cv::Vec3b out;
  for (int k = 0; k < 3; ++k)
    out[k] = cv::saturate_cast<uint8_t>((a[k] * (1 - fx) + b[k] * fx) * (1 - fy) + (c[k] * (1 - fx) + d[k] * fx) * fy);
  return out;
}

// Precomputed per-quad data for ray-parallelogram intersection.
struct QuadHit {
  Eigen::Vector3d normal;
  double offset;                 // normal . origin
  Eigen::Vector3d u_dual, v_dual;  // s = u_dual . (x - origin), t = v_dual . (x - origin)
};

QuadHit prepare(const TexturedQuad& q) {
  QuadHit h;
  h.normal = q.u_edge.cross(q.v_edge).normalized();
  h.offset = h.normal.dot(q.origin);
  // Dual basis of (u, v) in the quad's plane.
  const double uu = q.u_edge.dot(q.u_edge), uv = q.u_edge.dot(q.v_edge), vv = q.v_edge.dot(q.v_edge);
  const double det = uu * vv - uv * uv;
  h.u_dual = (vv * q.u_edge - uv * q.v_edge) / det;
  h.v_dual = (uu * q.v_edge - uv * q.u_edge) / det;
  return h;
}

}  // namespace

Scene tabletopScene(const std::vector<cv::Mat>& photographs) {
  if (photographs.empty()) throw std::invalid_argument("tabletopScene needs at least one photograph");
  auto photo = [&](size_t i) -> const cv::Mat& { return photographs[i % photographs.size()]; };
  using V = Eigen::Vector3d;
  Scene s;
  s.quads.push_back(quad(V(-1, -1, 0), V(2, 0, 0), V(0, 2, 0), photo(0)));            // floor
  s.quads.push_back(quad(V(-1, 1, 1.2), V(2, 0, 0), V(0, 0, -1.2), photo(1)));        // back wall
  // A 0.4 m box standing on the floor left of centre (four sides and the top).
  const V b(-0.55, 0.0, 0.0);
  const double e = 0.4;
  s.quads.push_back(quad(b + V(0, 0, e), V(e, 0, 0), V(0, 0, -e), photo(2)));          // front (-y)
  s.quads.push_back(quad(b + V(e, 0, e), V(0, e, 0), V(0, 0, -e), photo(3)));          // right (+x)
  s.quads.push_back(quad(b + V(0, e, e), V(0, -e, 0), V(0, 0, -e), photo(4)));         // left (-x)
  s.quads.push_back(quad(b + V(0, e, e), V(e, 0, 0), V(0, -e, 0), photo(5)));          // top
  // A board leaning back on the right, 0.6 x 0.5 m.
  s.quads.push_back(quad(V(0.2, 0.35, 0.55), V(0.6, 0, 0), V(0, -0.25, -0.55), photo(6)));
  return s;
}

std::vector<cv::Mat> defaultPhotographs(const std::string& shared_dir, const std::string& visp_dir) {
  std::vector<std::string> candidates = {
      visp_dir + "/Klimt/Klimt.png",
      visp_dir + "/Solvay/Solvay_conference_1927_Version2_1024x705.png",
      shared_dir + "/data/templeRing/templeR0001.png",
      visp_dir + "/cube/image.0000.pgm",
      shared_dir + "/data/templeRing/templeR0020.png",
      visp_dir + "/mire-2/image.0001.pgm",
      visp_dir + "/Klimt/Klimt.png",
  };
  std::vector<cv::Mat> photos;
  for (const auto& path : candidates) {
    cv::Mat img = cv::imread(path, cv::IMREAD_COLOR);
    if (!img.empty()) photos.push_back(img);
  }
  return photos;
}

WorldToCamera lookAt(const Eigen::Vector3d& centre, const Eigen::Vector3d& target, const Eigen::Vector3d& up) {
  const Eigen::Vector3d z = (target - centre).normalized();
  const Eigen::Vector3d x = z.cross(up).normalized();
  const Eigen::Vector3d y = z.cross(x);
  CameraToWorld c2w;
  c2w.rotation.col(0) = x;
  c2w.rotation.col(1) = y;
  c2w.rotation.col(2) = z;
  c2w.translation = centre;
  return c2w.inverse();
}

std::vector<WorldToCamera> orbitPath(const PathOptions& o) {
  std::vector<WorldToCamera> poses;
  const Eigen::Vector3d target(0, 0.2, 0.3);
  const int moving = std::max(1, o.frames - o.still_frames);
  for (int i = 0; i < o.frames; ++i) {
    const double s = std::clamp(double(i - o.still_frames) / std::max(1, moving - 1), 0.0, 1.0);
    const double eased = 0.5 - 0.5 * std::cos(M_PI * s);  // smooth start and stop
    const double azimuth = (-90 - o.sweep_degrees / 2 + o.sweep_degrees * eased) * M_PI / 180;
    const double height = o.height + o.height_swing * std::sin(2 * M_PI * eased);
    const Eigen::Vector3d centre(target.x() + o.radius * std::cos(azimuth),
                                 target.y() + o.radius * std::sin(azimuth), height);
    poses.push_back(lookAt(centre, target));
  }
  return poses;
}

cv::Mat renderView(const Scene& scene, const CameraIntrinsics& camera, const WorldToCamera& pose,
                   const RenderOptions& options) {
  std::vector<QuadHit> hits;
  for (const auto& q : scene.quads) hits.push_back(prepare(q));
  const CameraToWorld c2w = pose.inverse();
  const int ss = std::max(1, options.supersampling);
  cv::Mat out(camera.height, camera.width, CV_8UC3);
  cv::parallel_for_(cv::Range(0, camera.height), [&](const cv::Range& rows) {
    for (int v = rows.start; v < rows.end; ++v)
      for (int u = 0; u < camera.width; ++u) {
        cv::Vec3d sum(0, 0, 0);
        for (int sy = 0; sy < ss; ++sy)
          for (int sx = 0; sx < ss; ++sx) {
            const Eigen::Vector2d pixel(u + (sx + 0.5) / ss - 0.5, v + (sy + 0.5) / ss - 0.5);
            const Eigen::Vector3d dir = c2w.rotation * camera.unproject(pixel);
            double best = 1e30;
            cv::Vec3b colour = scene.background;
            for (size_t k = 0; k < hits.size(); ++k) {
              const double denom = hits[k].normal.dot(dir);
              if (std::abs(denom) < 1e-12) continue;
              const double depth = (hits[k].offset - hits[k].normal.dot(c2w.translation)) / denom;
              if (depth <= 1e-6 || depth >= best) continue;
              const Eigen::Vector3d rel = c2w.translation + depth * dir - scene.quads[k].origin;
              const double s = hits[k].u_dual.dot(rel), t = hits[k].v_dual.dot(rel);
              if (s < 0 || s > 1 || t < 0 || t > 1) continue;
              best = depth;
              const cv::Mat& tex = scene.quads[k].texture;
              colour = sampleBilinear(tex, s * (tex.cols - 1), t * (tex.rows - 1));
            }
            sum += cv::Vec3d(colour[0], colour[1], colour[2]);
          }
        sum /= double(ss * ss);
        out.at<cv::Vec3b>(v, u) = cv::Vec3b(cv::saturate_cast<uint8_t>(sum[0]), cv::saturate_cast<uint8_t>(sum[1]),
                                            cv::saturate_cast<uint8_t>(sum[2]));
      }
  });
  if (options.blur_sigma > 0) cv::GaussianBlur(out, out, cv::Size(), options.blur_sigma);
  if (options.noise_sigma > 0) {
    cv::Mat noise(out.size(), CV_32FC3);
    cv::theRNG().state = options.seed;
    cv::randn(noise, 0, options.noise_sigma);
    cv::Mat f;
    out.convertTo(f, CV_32FC3);
    f += noise;
    f.convertTo(out, CV_8UC3);
  }
  return out;
}

void writeTumSequence(const std::string& dir, const Scene& scene, const CameraIntrinsics& camera,
                      const std::vector<WorldToCamera>& poses, const RenderOptions& options, double fps) {
  namespace fs = std::filesystem;
  fs::create_directories(fs::path(dir) / "rgb");
  std::ofstream rgb(fs::path(dir) / "rgb.txt"), gt(fs::path(dir) / "groundtruth.txt"),
      intr(fs::path(dir) / "intrinsics.txt");
  rgb << "# synthetic sequence written by diminish synth\n# timestamp filename\n";
  gt << "# camera-to-world, TUM convention\n# timestamp tx ty tz qx qy qz qw\n";
  intr << "# fx fy cx cy k1 (pixels; " << camera.width << "x" << camera.height << ")\n"
       << std::setprecision(17) << camera.fx << " " << camera.fy << " " << camera.cx << " " << camera.cy << " "
       << camera.distortion[0] << "\n";
  rgb << std::fixed << std::setprecision(6);
  gt << std::fixed << std::setprecision(9);
  for (size_t i = 0; i < poses.size(); ++i) {
    RenderOptions frame_options = options;
    frame_options.seed = options.seed + unsigned(i);
    const cv::Mat image = renderView(scene, camera, poses[i], frame_options);
    char name[32];
    std::snprintf(name, sizeof name, "rgb/%06zu.png", i);
    if (!cv::imwrite((fs::path(dir) / name).string(), image))
      throw std::runtime_error("cannot write " + (fs::path(dir) / name).string());
    const double t = double(i) / fps;
    const CameraToWorld c2w = poses[i].inverse();
    const Eigen::Quaterniond q(c2w.rotation);
    rgb << t << " " << name << "\n";
    gt << t << " " << c2w.translation.x() << " " << c2w.translation.y() << " " << c2w.translation.z() << " "
       << q.x() << " " << q.y() << " " << q.z() << " " << q.w() << "\n";
  }
}

}  // namespace diminish::synth
