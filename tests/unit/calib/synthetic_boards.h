// Calibration boards seen through a known camera: the board picture (calib::drawPattern) is the
// texture of one quad of the project's synthetic generator (tools/synth), ray cast through the
// camera with its distortion, from poses around the board.
#pragma once

#include <cmath>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "algo/calib/calibration_pattern.h"
#include "tools/synth/synthetic_scene.h"

namespace diminish::calib::test {

// The camera the synthetic tests calibrate: 640x480, moderate barrel distortion, a principal
// point off the centre, slightly non-square pixels.
inline CameraIntrinsics syntheticCamera() {
  CameraIntrinsics c = CameraIntrinsics::pinhole(640, 480, 610.0, 604.0, 327.5, 236.0);
  c.distortion = {-0.21, 0.06, 0.0007, -0.0005, 0, 0, 0, 0};
  return c;
}

// The board as a scene, in millimetres: board point (X, Y) of the spec is world (X, Y, 0) minus
// the board's middle, so that poses can aim at the origin.
struct BoardScene {
  synth::Scene scene;
  cv::Point3d middle;  // world position of the board's middle (always the origin)
};

inline BoardScene boardScene(const PatternSpec& spec, double pixels_per_mm = 6) {
  cv::Point2d origin_px;
  cv::Mat picture = drawPattern(spec, pixels_per_mm, int(std::lround(spec.spacing_mm * pixels_per_mm)), &origin_px);
  cv::Mat bgr;
  cv::cvtColor(picture, bgr, cv::COLOR_GRAY2BGR);
  // The ray caster maps texture (s, t) in [0, 1] to pixel (s (cols - 1), t (rows - 1)).
  const double width_mm = (bgr.cols - 1) / pixels_per_mm, height_mm = (bgr.rows - 1) / pixels_per_mm;
  // Board point (0, 0) sits at origin_px: put the board's middle at the world origin.
  std::vector<cv::Point3f> points = spec.boardPoints();
  cv::Point2d centre(0, 0);
  for (const auto& p : points) centre += cv::Point2d(p.x, p.y);
  centre *= 1.0 / double(points.size());
  const Eigen::Vector3d corner(-(origin_px.x / pixels_per_mm + centre.x), -(origin_px.y / pixels_per_mm + centre.y), 0);
  BoardScene b;
  b.scene.background = {60, 60, 60};
  b.scene.quads.push_back({corner, Eigen::Vector3d(width_mm, 0, 0), Eigen::Vector3d(0, height_mm, 0), bgr});
  b.middle = {0, 0, 0};
  return b;
}

// A camera `distance_mm` from the board's middle, turned `tilt_x_deg` about the board's y axis
// and `tilt_y_deg` about its x axis, aiming at (aim_x, aim_y) on the board (the board then sits
// off the image centre).
inline WorldToCamera boardPose(double distance_mm, double tilt_x_deg, double tilt_y_deg, double aim_x_mm = 0,
                               double aim_y_mm = 0) {
  const double a = tilt_x_deg * M_PI / 180, b = tilt_y_deg * M_PI / 180;
  const Eigen::Vector3d direction(std::sin(a) * std::cos(b), std::sin(b), -std::cos(a) * std::cos(b));
  const Eigen::Vector3d target(aim_x_mm, aim_y_mm, 0);
  return synth::lookAt(target + distance_mm * direction, target, Eigen::Vector3d(0, -1, 0));
}

// A spread of poses a careful installer would take: tilted both ways, near and far, the board
// in the middle and towards each side.
inline std::vector<WorldToCamera> installerPoses(double distance_mm) {
  std::vector<WorldToCamera> poses;
  // (tilt x, tilt y, aim x, aim y): the aim is a fraction of the board's reach towards the image
  // edges, so that its points come near every edge and corner, where distortion is largest.
  const double views[][4] = {{0, 0, 0, 0},       {30, 0, 0.3, 0},    {-30, 0, -0.3, 0},  {0, 30, 0, 0.3},
                             {0, -30, 0, -0.3},  {25, 20, 1, 1},     {-25, 20, -1, 1},   {25, -20, 1, -1},
                             {-25, -20, -1, -1}, {35, 10, 1, 0},     {-35, -10, -1, 0},  {10, 35, 0, 1},
                             {-10, -35, 0, -1},  {20, -30, 0.6, -1}, {-20, 30, -0.6, 1}};
  const double reach_x = distance_mm * 0.36, reach_y = distance_mm * 0.27;
  for (size_t i = 0; i < std::size(views); ++i)
    poses.push_back(boardPose(distance_mm * (i % 4 == 3 ? 1.25 : 1.0), views[i][0], views[i][1], views[i][2] * reach_x,
                              views[i][3] * reach_y));
  return poses;
}

// The same picture as synth::renderView of a board scene, made with OpenCV warps instead of one
// ray per pixel (~100x faster, so that the tests can afford many views): the board is warped by
// its homography into an ideal pinhole image at twice the size, that image is distorted by a
// remap through the camera's distortion, and shrunk by area averaging (the anti-aliasing).
class WarpRenderer {
 public:
  explicit WarpRenderer(const CameraIntrinsics& camera) : camera_(camera), double_(camera.resized(2 * camera.width, 2 * camera.height)) {
    // For each pixel of the distorted (double-size) image, where it is in the pinhole image.
    std::vector<cv::Point2f> pixels;
    pixels.reserve(size_t(double_.width) * size_t(double_.height));
    for (int v = 0; v < double_.height; ++v)
      for (int u = 0; u < double_.width; ++u) pixels.emplace_back(float(u), float(v));
    const std::vector<cv::Point2f> ideal = double_.undistortPixels(pixels);
    map_.create(double_.height, double_.width, CV_32FC2);
    for (int v = 0; v < double_.height; ++v)
      for (int u = 0; u < double_.width; ++u) map_.at<cv::Vec2f>(v, u) = ideal[size_t(v) * size_t(double_.width) + size_t(u)];
  }

  cv::Mat render(const synth::Scene& scene, const WorldToCamera& pose, double noise_sigma = 0, unsigned seed = 1) const {
    const synth::TexturedQuad& q = scene.quads.front();
    const Eigen::Matrix3d R = pose.rotation;
    const Eigen::Vector3d a = R * q.u_edge / double(q.texture.cols - 1), b = R * q.v_edge / double(q.texture.rows - 1);
    const Eigen::Vector3d c = R * q.origin + pose.translation;
    Eigen::Matrix3d M;
    M << a, b, c;
    const Eigen::Matrix3d H = double_.K() * M;
    cv::Matx33d h;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) h(i, j) = H(i, j);
    const cv::Scalar background(scene.background[0], scene.background[1], scene.background[2]);
    cv::warpPerspective(q.texture, pinhole_, h, cv::Size(double_.width, double_.height), cv::INTER_LINEAR, cv::BORDER_CONSTANT,
                        background);
    cv::remap(pinhole_, distorted_, map_, cv::noArray(), cv::INTER_LINEAR, cv::BORDER_CONSTANT, background);
    cv::Mat out;
    cv::resize(distorted_, out, cv::Size(camera_.width, camera_.height), 0, 0, cv::INTER_AREA);
    if (noise_sigma > 0) {
      cv::Mat noise(out.size(), CV_32FC3), f;
      cv::theRNG().state = seed;
      cv::randn(noise, 0, noise_sigma);
      out.convertTo(f, CV_32FC3);
      f += noise;
      f.convertTo(out, CV_8UC3);
    }
    return out;
  }

 private:
  CameraIntrinsics camera_, double_;
  cv::Mat map_;
  mutable cv::Mat pinhole_, distorted_;
};

// The largest pixel distance, over a grid of the image, between where `truth` and `estimate`
// put the same ray: the whole camera model's error in pixels, whatever mix of k1, k2 and focal.
// With `covered` (a CoverageMap's cells), only where the board was seen: beyond it the
// distortion polynomial is extrapolated, which no calibration can vouch for.
inline double maxModelErrorPx(const CameraIntrinsics& truth, const CameraIntrinsics& estimate, const cv::Mat& covered = {}) {
  double worst = 0;
  for (int j = 0; j <= 24; ++j)
    for (int i = 0; i <= 32; ++i) {
      const Eigen::Vector2d pixel((i + 0.5) * (truth.width - 1) / 33.0, (j + 0.5) * (truth.height - 1) / 25.0);
      if (!covered.empty() &&
          !covered.at<uint8_t>(int(pixel.y() * covered.rows / truth.height), int(pixel.x() * covered.cols / truth.width)))
        continue;
      const Eigen::Vector2d again = estimate.project(truth.unproject(pixel));
      worst = std::max(worst, (again - pixel).norm());
    }
  return worst;
}

}  // namespace diminish::calib::test
