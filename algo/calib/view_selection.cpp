#include "algo/calib/view_selection.h"

#include <algorithm>
#include <cmath>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

namespace diminish::calib {

namespace {
constexpr double kDeg = 180.0 / M_PI;
}

bool viewGeometry(const std::vector<cv::Point2f>& image_points, const std::vector<cv::Point3f>& board_points,
                  cv::Size size, ViewGeometry& out) {
  if (image_points.size() < 4 || image_points.size() != board_points.size() || size.area() <= 0) return false;
  std::vector<cv::Point2f> plane;
  plane.reserve(board_points.size());
  for (const cv::Point3f& p : board_points) plane.emplace_back(p.x, p.y);
  const cv::Mat H = cv::findHomography(plane, image_points, 0);
  if (H.empty()) return false;
  std::vector<cv::Point2f> hull;
  cv::convexHull(image_points, hull);
  const double area = cv::contourArea(hull);
  if (area <= 1) return false;
  cv::Point2d c(0, 0);
  for (const cv::Point2f& p : image_points) c += cv::Point2d(p);
  c *= 1.0 / double(image_points.size());
  out.centre = {c.x / size.width, c.y / size.height};
  out.scale = std::sqrt(area / size.area());

  // H ~ K [r1 r2 t]: the board's axes in the camera are K^-1 times H's first two columns.
  const double f = std::hypot(size.width, size.height);
  const cv::Matx33d K_inv(1 / f, 0, -(size.width - 1) / (2 * f), 0, 1 / f, -(size.height - 1) / (2 * f), 0, 0, 1);
  const cv::Matx33d h(H);
  cv::Vec3d r1 = K_inv * cv::Vec3d(h(0, 0), h(1, 0), h(2, 0));
  cv::Vec3d r2 = K_inv * cv::Vec3d(h(0, 1), h(1, 1), h(2, 1));
  cv::Vec3d n = r1.cross(r2);
  const double norm = cv::norm(n);
  if (!(norm > 0)) return false;
  n *= 1.0 / norm;
  if (n[2] < 0) n = -n;  // facing the camera, whichever way the board's axes run
  out.normal = n;
  out.tilt_deg = std::acos(std::clamp(n[2], -1.0, 1.0)) * kDeg;
  out.tilt_x_deg = std::atan2(n[0], n[2]) * kDeg;
  out.tilt_y_deg = std::atan2(n[1], n[2]) * kDeg;
  return true;
}

double normalSpreadDeg(const std::vector<ViewGeometry>& views) {
  double widest = 0;
  for (size_t i = 0; i < views.size(); ++i)
    for (size_t j = i + 1; j < views.size(); ++j)
      widest = std::max(widest, std::acos(std::clamp(views[i].normal.dot(views[j].normal), -1.0, 1.0)) * kDeg);
  return widest;
}

CoverageMap::CoverageMap(cv::Size size, int across) : image_size_(size) {
  const int cols = std::max(3, across);
  const int rows = std::max(3, int(std::lround(cols * double(size.height) / std::max(1, size.width))));
  cells_ = cv::Mat::zeros(rows, cols, CV_8U);
}

void CoverageMap::add(const std::vector<cv::Point2f>& image_points) {
  if (image_points.size() < 3 || image_size_.area() <= 0) return;
  std::vector<cv::Point2f> hull;
  cv::convexHull(image_points, hull);
  // A cell counts when its centre is inside the hull: rasterise the hull at cell resolution.
  std::vector<cv::Point> scaled;
  const double sx = double(cells_.cols) / image_size_.width, sy = double(cells_.rows) / image_size_.height;
  constexpr int kShift = 4;
  for (const cv::Point2f& p : hull)
    scaled.emplace_back(int(std::lround((p.x * sx - 0.5) * 16)), int(std::lround((p.y * sy - 0.5) * 16)));
  hull_mask_.create(cells_.size(), CV_8U);
  hull_mask_.setTo(0);
  cv::fillConvexPoly(hull_mask_, scaled, 255, cv::LINE_8, kShift);
  cells_ |= hull_mask_;
}

double CoverageMap::fraction() const { return cells_.empty() ? 0 : double(cv::countNonZero(cells_)) / double(cells_.total()); }

std::vector<std::string> CoverageMap::emptyRegions() const {
  static const char* const names[3][3] = {{"top-left", "top", "top-right"},
                                          {"left", "centre", "right"},
                                          {"bottom-left", "bottom", "bottom-right"}};
  std::vector<std::string> empty;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      const cv::Rect part(c * cells_.cols / 3, r * cells_.rows / 3, (c + 1) * cells_.cols / 3 - c * cells_.cols / 3,
                          (r + 1) * cells_.rows / 3 - r * cells_.rows / 3);
      const cv::Mat region = cells_(part);
      if (cv::countNonZero(region) * 2 < int(region.total())) empty.push_back(names[r][c]);
    }
  return empty;
}

ViewSelector::ViewSelector(cv::Size size, const SelectionOptions& options) : options_(options), coverage_(size) {}

std::string ViewSelector::noveltyProblem(const ViewGeometry& v) const {
  for (const ViewGeometry& k : views_) {
    const double move = std::hypot(v.centre.x - k.centre.x, v.centre.y - k.centre.y);
    const double scale_change = std::abs(v.scale - k.scale) / std::max(1e-9, std::max(v.scale, k.scale));
    const double tilt_change = std::acos(std::clamp(v.normal.dot(k.normal), -1.0, 1.0)) * kDeg;
    if (move < options_.min_move && scale_change < options_.min_scale_change && tilt_change < options_.min_tilt_change_deg)
      return "like a view already kept (move, resize or tilt the board)";
  }
  return "";
}

void ViewSelector::keep(const ViewGeometry& v, const std::vector<cv::Point2f>& image_points) {
  views_.push_back(v);
  coverage_.add(image_points);
}

bool ViewSelector::enough() const {
  return int(views_.size()) >= options_.enough_views && coverage() >= options_.enough_coverage &&
         tiltSpreadDeg() >= options_.enough_tilt_spread_deg;
}

std::string ViewSelector::hint() const {
  if (enough()) return "";
  std::vector<std::string> todo;
  if (int(views_.size()) < options_.enough_views)
    todo.push_back(std::to_string(options_.enough_views - int(views_.size())) + " more views");
  if (tiltSpreadDeg() < options_.enough_tilt_spread_deg) todo.push_back("tilt the board more (left, right, up, down)");
  if (coverage() < options_.enough_coverage) {
    std::string where;
    for (const std::string& r : coverage_.emptyRegions()) where += (where.empty() ? "" : ", ") + r;
    todo.push_back("bring the board to the image's " + (where.empty() ? std::string("edges") : where));
  }
  std::string text;
  for (const std::string& t : todo) text += (text.empty() ? "" : "; ") + t;
  return text;
}

}  // namespace diminish::calib
