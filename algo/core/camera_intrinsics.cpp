#include "algo/core/camera_intrinsics.h"

#include <cmath>
#include <sstream>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "algo/core/remap_bilinear.h"

namespace diminish {

CameraIntrinsics CameraIntrinsics::pinhole(int width, int height, double fx, double fy, double cx,
                                           double cy) {
  CameraIntrinsics c;
  c.width = width;
  c.height = height;
  c.fx = fx;
  c.fy = fy;
  c.cx = cx;
  c.cy = cy;
  return c;
}

Eigen::Matrix3d CameraIntrinsics::K() const {
  Eigen::Matrix3d k;
  k << fx, 0, cx, 0, fy, cy, 0, 0, 1;
  return k;
}

cv::Matx33d CameraIntrinsics::cameraMatrix() const { return {fx, 0, cx, 0, fy, cy, 0, 0, 1}; }

std::vector<double> CameraIntrinsics::distortionCoefficients() const {
  const bool rational = distortion[5] != 0 || distortion[6] != 0 || distortion[7] != 0;
  return {distortion.begin(), distortion.begin() + (rational ? 8 : 5)};
}

bool CameraIntrinsics::hasDistortion() const {
  for (double d : distortion)
    if (d != 0) return true;
  return false;
}

std::string CameraIntrinsics::validationError() const {
  std::ostringstream why;
  if (width <= 0 || height <= 0) why << "image size " << width << "x" << height << " is not positive; ";
  if (!std::isfinite(fx) || !std::isfinite(fy) || fx <= 0 || fy <= 0)
    why << "focal length (" << fx << ", " << fy << ") is not finite and positive; ";
  if (!std::isfinite(cx) || !std::isfinite(cy)) why << "principal point is not finite; ";
  for (double d : distortion)
    if (!std::isfinite(d)) {
      why << "a distortion coefficient is not finite; ";
      break;
    }
  std::string s = why.str();
  if (s.size() >= 2) s.resize(s.size() - 2);
  return s;
}

Eigen::Vector2d CameraIntrinsics::project(const Eigen::Vector3d& p) const {
  const double x = p.x() / p.z(), y = p.y() / p.z();
  const auto& d = distortion;
  const double r2 = x * x + y * y, r4 = r2 * r2, r6 = r4 * r2;
  const double radial = (1 + d[0] * r2 + d[1] * r4 + d[4] * r6) / (1 + d[5] * r2 + d[6] * r4 + d[7] * r6);
  const double xd = x * radial + 2 * d[2] * x * y + d[3] * (r2 + 2 * x * x);
  const double yd = y * radial + d[2] * (r2 + 2 * y * y) + 2 * d[3] * x * y;
  return {fx * xd + cx, fy * yd + cy};
}

Eigen::Vector3d CameraIntrinsics::unproject(const Eigen::Vector2d& pixel) const {
  if (!hasDistortion()) return {(pixel.x() - cx) / fx, (pixel.y() - cy) / fy, 1.0};
  std::vector<cv::Point2d> in{{pixel.x(), pixel.y()}}, out;
  // Default criteria stop after 5 iterations: not enough for strong distortion near the corners.
  cv::undistortPoints(in, out, cameraMatrix(), distortionCoefficients(), cv::noArray(), cv::noArray(),
                      cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-12));
  return {out[0].x, out[0].y, 1.0};
}

std::vector<cv::Point2f> CameraIntrinsics::undistortPixels(const std::vector<cv::Point2f>& pixels) const {
  std::vector<cv::Point2f> out;
  if (pixels.empty()) return out;
  if (!hasDistortion()) return pixels;
  const cv::Matx33d k = cameraMatrix();
  cv::undistortPoints(pixels, out, k, distortionCoefficients(), cv::noArray(), k,
                      cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-12));
  return out;
}

CameraIntrinsics CameraIntrinsics::resized(int new_width, int new_height) const {
  const double sx = double(new_width) / width, sy = double(new_height) / height;
  CameraIntrinsics c = *this;
  c.width = new_width;
  c.height = new_height;
  c.fx = fx * sx;
  c.fy = fy * sy;
  // Pixel centres: continuous coordinate u maps to (u + 0.5) * s - 0.5.
  c.cx = (cx + 0.5) * sx - 0.5;
  c.cy = (cy + 0.5) * sy - 0.5;
  return c;
}

CameraIntrinsics CameraIntrinsics::withoutDistortion() const {
  CameraIntrinsics c = *this;
  c.distortion = {};
  return c;
}

CameraIntrinsics CameraIntrinsics::zoomed(double focal_scale) const {
  CameraIntrinsics c = *this;
  c.fx = fx * focal_scale;
  c.fy = fy * focal_scale;
  return c;
}

ImageUndistorter::ImageUndistorter(const CameraIntrinsics& intrinsics)
    : input_(intrinsics), output_(intrinsics.withoutDistortion()) {
  if (input_.hasDistortion()) {
    cv::initUndistortRectifyMap(input_.cameraMatrix(), input_.distortionCoefficients(), cv::noArray(),
                                output_.cameraMatrix(), cv::Size(input_.width, input_.height), CV_16SC2,
                                map1_, map2_);
  }
}

void ImageUndistorter::undistort(const cv::Mat& in, cv::Mat& out) const {
  if (map1_.empty()) {
    in.copyTo(out);
    return;
  }
  CV_Assert(in.cols == input_.width && in.rows == input_.height);
  if (in.depth() == CV_8U && in.channels() <= 4 && in.data != out.data) {
    remapBilinear(in, out, map1_, map2_);  // cv::remap's result, without its per-stripe buffers
  } else {
    cv::remap(in, out, map1_, map2_, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
  }
}

}  // namespace diminish
