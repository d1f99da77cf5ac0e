#include "algo/diminish/roi.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <iomanip>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <vector>

#include <Eigen/Geometry>
#include <opencv2/imgproc.hpp>

#include "algo/core/numbers.h"

namespace diminish {

namespace {

constexpr int kPrismSides = 64;
constexpr int kDepthNeighbourhood = 2;  // pixels each side: a 5 x 5 median

void checkPlacementInputs(const cv::Mat& depth, const CameraIntrinsics& view, const Eigen::Vector3d& up) {
  if (const std::string error = view.validationError(); !error.empty())
    throw std::invalid_argument("ROI placement: bad view intrinsics: " + error);
  if (depth.type() != CV_32F) throw std::invalid_argument("ROI placement: the depth map must be CV_32F camera z");
  if (depth.cols != view.width || depth.rows != view.height)
    throw std::invalid_argument("ROI placement: the depth map is " + std::to_string(depth.cols) + "x" +
                                std::to_string(depth.rows) + " but the view is " + std::to_string(view.width) + "x" +
                                std::to_string(view.height));
  if (!up.allFinite() || !(up.norm() > 0)) throw std::invalid_argument("ROI placement: the up axis must be finite and non-zero");
}

struct SurfacePoint {
  Eigen::Vector3d world;
  double z = 0;  // camera depth
};

// The surface under `pixel`: the median of the valid depths around it, back-projected.
std::optional<SurfacePoint> backProject(cv::Point2f pixel, const cv::Mat& depth, const CameraIntrinsics& view,
                                        const WorldToCamera& pose) {
  if (!std::isfinite(pixel.x) || !std::isfinite(pixel.y)) return std::nullopt;
  const int px = cvRound(pixel.x), py = cvRound(pixel.y);
  if (px < 0 || py < 0 || px >= depth.cols || py >= depth.rows) return std::nullopt;
  float values[(2 * kDepthNeighbourhood + 1) * (2 * kDepthNeighbourhood + 1)];
  int count = 0;
  for (int y = std::max(0, py - kDepthNeighbourhood); y <= std::min(depth.rows - 1, py + kDepthNeighbourhood); ++y)
    for (int x = std::max(0, px - kDepthNeighbourhood); x <= std::min(depth.cols - 1, px + kDepthNeighbourhood); ++x) {
      const float z = depth.at<float>(y, x);
      if (std::isfinite(z) && z > 0) values[count++] = z;
    }
  if (count == 0) return std::nullopt;
  std::nth_element(values, values + count / 2, values + count);
  const double z = values[count / 2];
  const Eigen::Vector3d in_camera = view.unproject(Eigen::Vector2d(pixel.x, pixel.y)) * z;
  return SurfacePoint{pose.inverse().apply(in_camera), z};
}

Roi makeRoi(const Eigen::Vector3d& base, const Eigen::Vector3d& up, double radius, double height) {
  Roi roi;
  roi.base_centre = base;
  roi.axis = up.normalized();
  roi.radius = radius;
  roi.height = height;
  return roi;
}

void checkSize(double value, const char* what) {
  if (!std::isfinite(value) || !(value > 0))
    throw std::invalid_argument(std::string("ROI placement: the ") + what + " must be finite and positive");
}

// A clip plane in camera coordinates: inside when normal . p + offset >= 0.
struct ClipPlane {
  Eigen::Vector3d normal;
  double offset;
  double distance(const Eigen::Vector3d& p) const { return normal.dot(p) + offset; }
};

// Sutherland-Hodgman: `polygon` clipped by `plane` into `out`.
void clipPolygon(const std::vector<Eigen::Vector3d>& polygon, const ClipPlane& plane, std::vector<Eigen::Vector3d>& out) {
  out.clear();
  const size_t n = polygon.size();
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d& a = polygon[i];
    const Eigen::Vector3d& b = polygon[(i + 1) % n];
    const double da = plane.distance(a), db = plane.distance(b);
    if (da >= 0) out.push_back(a);
    if ((da >= 0) != (db >= 0)) out.push_back(a + (b - a) * (da / (da - db)));
  }
}

double cross(const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
}

// Andrew's monotone chain; `points` is sorted in place, the hull (counter-clockwise) goes to `hull`.
void convexHull(std::vector<Eigen::Vector2d>& points, std::vector<Eigen::Vector2d>& hull) {
  hull.clear();
  std::sort(points.begin(), points.end(),
            [](const Eigen::Vector2d& a, const Eigen::Vector2d& b) { return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y()); });
  if (points.size() < 3) {
    hull = points;
    return;
  }
  hull.resize(2 * points.size());
  size_t k = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    while (k >= 2 && cross(hull[k - 2], hull[k - 1], points[i]) <= 0) --k;
    hull[k++] = points[i];
  }
  for (size_t i = points.size() - 1, lower = k + 1; i-- > 0;) {
    while (k >= lower && cross(hull[k - 2], hull[k - 1], points[i]) <= 0) --k;
    hull[k++] = points[i];
  }
  hull.resize(k - 1);
}

// Per-thread scratch, so that the per-frame call allocates nothing once it has grown.
struct RasterScratch {
  std::vector<Eigen::Vector3d> bottom, top, face, clipped;
  std::vector<Eigen::Vector2d> projected, hull;
  std::vector<double> crossings;
};

constexpr int kSubPixelShift = 8;  // sub-pixel vertices for cv::line

cv::Point subPixel(const Eigen::Vector2d& p) {
  return {static_cast<int>(std::lround(p.x() * (1 << kSubPixelShift))), static_cast<int>(std::lround(p.y() * (1 << kSubPixelShift)))};
}

// The view frustum, one pixel wider than the image so that a polygon's edges fall outside it,
// and a near plane at `near`.
std::array<ClipPlane, 5> frustumPlanes(const CameraIntrinsics& view, double near) {
  return {{
      {{0, 0, 1}, -near},
      {{view.fx, 0, view.cx + 1}, 0},
      {{-view.fx, 0, view.width - view.cx}, 0},
      {{0, view.fy, view.cy + 1}, 0},
      {{0, -view.fy, view.height - view.cy}, 0},
  }};
}

// Sets to 255 the pixels of `mask` inside `bounds` whose centres lie inside `outline` (even-odd, so
// concave outlines too): a scanline fill on kept buffers, where cv::fillPoly and
// cv::fillConvexPoly allocate their edge tables on every call.
void fillCentresInside(const std::vector<Eigen::Vector2d>& outline, const cv::Rect& bounds, std::vector<double>& crossings,
                       cv::Mat& mask) {
  const size_t n = outline.size();
  for (int y = bounds.y; y < bounds.y + bounds.height; ++y) {
    crossings.clear();
    for (size_t i = 0; i < n; ++i) {
      const Eigen::Vector2d& a = outline[i];
      const Eigen::Vector2d& b = outline[(i + 1) % n];
      if ((a.y() <= y) != (b.y() <= y)) crossings.push_back(a.x() + (y - a.y()) * (b.x() - a.x()) / (b.y() - a.y()));
    }
    std::sort(crossings.begin(), crossings.end());
    uint8_t* row = mask.ptr<uint8_t>(y);
    for (size_t i = 0; i + 1 < crossings.size(); i += 2) {
      const int x0 = std::max(bounds.x, int(std::ceil(crossings[i])));
      const int x1 = std::min(bounds.x + bounds.width - 1, int(std::floor(crossings[i + 1])));
      if (x0 <= x1) std::fill(row + x0, row + x1 + 1, uint8_t(255));
    }
  }
}

bool rasterizeRegion(const Roi& roi, const WorldToCamera& pose, const CameraIntrinsics& view, cv::Mat& mask, cv::Rect& filled) {
  thread_local RasterScratch s;
  s.face.clear();
  double reach = 0;
  for (const Eigen::Vector3d& p : roi.outline) {
    s.face.push_back(pose.apply(p));
    reach = std::max(reach, s.face.back().norm());
  }
  for (const ClipPlane& plane : frustumPlanes(view, 1e-6 * reach)) {
    clipPolygon(s.face, plane, s.clipped);
    std::swap(s.face, s.clipped);
    if (s.face.size() < 3) return false;
  }
  s.projected.clear();
  Eigen::Vector2d low(INFINITY, INFINITY), high(-INFINITY, -INFINITY);
  for (const Eigen::Vector3d& p : s.face) {
    s.projected.emplace_back(view.fx * p.x() / p.z() + view.cx, view.fy * p.y() / p.z() + view.cy);
    low = low.cwiseMin(s.projected.back()), high = high.cwiseMax(s.projected.back());
  }
  const cv::Rect image(0, 0, view.width, view.height);
  filled = cv::Rect(cv::Point(int(std::floor(low.x())) - 1, int(std::floor(low.y())) - 1),
                    cv::Point(int(std::ceil(high.x())) + 2, int(std::ceil(high.y())) + 2)) & image;
  if (filled.empty()) return false;
  // The outline may be concave: the pixel centres inside, then its edges, which add the pixels it
  // crosses.
  fillCentresInside(s.projected, filled, s.crossings, mask);
  const size_t n = s.projected.size();
  for (size_t i = 0; i < n; ++i)
    cv::line(mask, subPixel(s.projected[i]), subPixel(s.projected[(i + 1) % n]), cv::Scalar(255), 1, cv::LINE_8, kSubPixelShift);
  return true;
}

}  // namespace

std::optional<Roi> placeRoiAtPixel(cv::Point2f pixel, const cv::Mat& depth, const CameraIntrinsics& view,
                                           const WorldToCamera& pose, const Eigen::Vector3d& up, double radius,
                                           double height) {
  checkPlacementInputs(depth, view, up);
  checkSize(radius, "radius");
  checkSize(height, "height");
  const auto surface = backProject(pixel, depth, view, pose);
  if (!surface) return std::nullopt;
  return makeRoi(surface->world, up, radius, height);
}

std::optional<Roi> placeRoiAtPixelSized(cv::Point2f pixel, double radius_px, double height_px, const cv::Mat& depth,
                                                const CameraIntrinsics& view, const WorldToCamera& pose,
                                                const Eigen::Vector3d& up) {
  checkPlacementInputs(depth, view, up);
  checkSize(radius_px, "radius in pixels");
  checkSize(height_px, "height in pixels");
  const auto surface = backProject(pixel, depth, view, pose);
  if (!surface) return std::nullopt;
  return makeRoi(surface->world, up, radius_px * surface->z / view.fx, height_px * surface->z / view.fy);
}

std::optional<Roi> placeRegionRoi(const std::vector<cv::Point2f>& outline, const cv::Mat& depth, const CameraIntrinsics& view,
                                  const WorldToCamera& pose) {
  checkPlacementInputs(depth, view, Eigen::Vector3d::UnitZ());
  if (outline.size() < 3 || outline.size() > kMaxRoiOutlinePoints)
    throw std::invalid_argument("an image region needs 3 to " + std::to_string(kMaxRoiOutlinePoints) + " points (got " +
                                std::to_string(outline.size()) + ")");
  std::vector<cv::Point2f> inside;
  inside.reserve(outline.size());
  for (const cv::Point2f& p : outline) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y)) throw std::invalid_argument("an image region's points must be finite");
    inside.emplace_back(std::clamp(p.x, 0.f, float(view.width - 1)), std::clamp(p.y, 0.f, float(view.height - 1)));
  }
  if (cv::contourArea(inside) < 1) throw std::invalid_argument("the image region encloses no area inside the picture");

  std::vector<std::optional<SurfacePoint>> surface;
  std::vector<double> depths;
  for (const cv::Point2f& p : inside) {
    surface.push_back(backProject(p, depth, view, pose));
    if (surface.back()) depths.push_back(surface.back()->z);
  }
  if (depths.empty()) return std::nullopt;
  const double median_depth = medianInPlace(depths);
  const CameraToWorld to_world = pose.inverse();
  Roi roi;
  for (size_t i = 0; i < inside.size(); ++i)
    roi.outline.push_back(surface[i] ? surface[i]->world
                                     : to_world.apply(view.unproject(Eigen::Vector2d(inside[i].x, inside[i].y)) * median_depth));
  return roi;
}

std::vector<cv::Point2f> ellipseOutline(cv::Point2f centre, cv::Size2f radii, double angle_deg, int points) {
  if (!std::isfinite(centre.x) || !std::isfinite(centre.y) || !std::isfinite(angle_deg))
    throw std::invalid_argument("an ellipse's centre and angle must be finite");
  if (!std::isfinite(radii.width) || !std::isfinite(radii.height) || !(radii.width > 0) || !(radii.height > 0))
    throw std::invalid_argument("an ellipse's radii must be finite and positive");
  if (points < 8) throw std::invalid_argument("an ellipse needs at least 8 points");
  const double angle = angle_deg * M_PI / 180, c = std::cos(angle), s = std::sin(angle);
  // The polygon circumscribes the ellipse (vertices at r / cos(pi / n)), so that it never cuts into it.
  const double grow = 1 / std::cos(M_PI / points);
  std::vector<cv::Point2f> outline;
  for (int i = 0; i < points; ++i) {
    const double t = 2 * M_PI * i / points;
    const double x = grow * radii.width * std::cos(t), y = grow * radii.height * std::sin(t);
    outline.emplace_back(float(centre.x + c * x - s * y), float(centre.y + s * x + c * y));
  }
  return outline;
}

Roi adjustRoi(const Roi& roi, const RoiAdjustment& adjustment) {
  Roi out = roi;
  if (roi.isRegion()) {
    if (adjustment.move.allFinite())
      for (Eigen::Vector3d& p : out.outline) p += adjustment.move;
    return out;
  }
  const double angle = adjustment.tilt.norm();
  if (angle > 0 && std::isfinite(angle))
    out.axis = (Eigen::AngleAxisd(angle, adjustment.tilt / angle) * roi.axis).normalized();
  if (adjustment.move.allFinite()) out.base_centre += adjustment.move;
  const double floor = std::max(adjustment.min_size, std::numeric_limits<double>::min());
  if (std::isfinite(adjustment.radius_delta)) out.radius = std::max(roi.radius + adjustment.radius_delta, floor);
  if (std::isfinite(adjustment.height_delta)) out.height = std::max(roi.height + adjustment.height_delta, floor);
  return out;
}

std::string regionAdjustmentError(const RoiAdjustment& adjustment) {
  if (adjustment.radius_delta != 0 || adjustment.height_delta != 0 || !adjustment.tilt.isZero())
    return "it is an image region: it can only be moved (draw it again to change its shape)";
  return {};
}

std::string roiValidationError(const Roi& roi) {
  if (roi.isRegion()) return roiOutlineError(roi.outline);
  if (!roi.base_centre.allFinite()) return "the base centre is not finite";
  if (!roi.axis.allFinite()) return "the axis is not finite";
  if (std::abs(roi.axis.norm() - 1.0) > 1e-6) return "the axis is not a unit vector (length " + std::to_string(roi.axis.norm()) + ")";
  if (!std::isfinite(roi.radius) || !(roi.radius > 0)) return "the radius must be finite and positive";
  if (!std::isfinite(roi.height) || !(roi.height > 0)) return "the height must be finite and positive";
  return {};
}

RoiBounds roiBoundsOf(const TexturedModel& model) {
  Eigen::AlignedBox3d box;
  for (const Eigen::Vector3f& v : model.vertices)
    if (v.allFinite()) box.extend(v.cast<double>());
  for (const Keyframe& k : model.keyframes)
    if (k.pose.isFinite()) box.extend(k.pose.cameraCentre());
  RoiBounds bounds;
  if (box.isEmpty()) return bounds;
  bounds.centre = box.center();
  bounds.extent = box.diagonal().norm();
  return bounds;
}

std::string roiBoundsError(const Roi& roi, const RoiBounds& bounds) {
  if (std::string why = roiValidationError(roi); !why.empty()) return why;
  if (!(bounds.extent > 0)) return {};
  const double reach = RoiBounds::kReach * bounds.extent;
  const auto number = [](double v) {
    std::ostringstream s;
    s << std::setprecision(4) << v;
    return s.str();
  };
  const std::string limit = " (the model spans " + number(bounds.extent) + " units; the limit is " + number(reach) + ")";
  if (roi.isRegion()) {
    for (const Eigen::Vector3d& p : roi.outline)
      if ((p - bounds.centre).norm() > reach)
        return "an outline point is " + number((p - bounds.centre).norm()) + " units from the model" + limit;
    return {};
  }
  if ((roi.base_centre - bounds.centre).norm() > reach)
    return "the base centre is " + number((roi.base_centre - bounds.centre).norm()) + " units from the model" + limit;
  if (roi.radius > reach) return "the radius " + number(roi.radius) + " is far larger than the model" + limit;
  if (roi.height > reach) return "the height " + number(roi.height) + " is far larger than the model" + limit;
  return {};
}

bool rasterizeRoi(const Roi& roi, const WorldToCamera& pose, const CameraIntrinsics& view, cv::Mat& mask) {
  cv::Rect filled;
  return rasterizeRoi(roi, pose, view, mask, filled);
}

bool rasterizeRoi(const Roi& roi, const WorldToCamera& pose, const CameraIntrinsics& view, cv::Mat& mask,
                  cv::Rect& filled) {
  filled = cv::Rect();
  if (const std::string error = roiValidationError(roi); !error.empty())
    throw std::invalid_argument("rasterizing a ROI: " + error);
  if (const std::string error = view.validationError(); !error.empty())
    throw std::invalid_argument("rasterizing a ROI: bad view intrinsics: " + error);
  if (view.hasDistortion()) throw std::invalid_argument("rasterizing a ROI: the view must be a pinhole camera (no distortion)");
  if (mask.empty()) mask = cv::Mat::zeros(view.height, view.width, CV_8U);
  if (mask.type() != CV_8U || mask.cols != view.width || mask.rows != view.height)
    throw std::invalid_argument("rasterizing a ROI: the mask must be CV_8U of the view's size");
  if (roi.isRegion()) return rasterizeRegion(roi, pose, view, mask, filled);

  thread_local RasterScratch s;
  // The prism circumscribing the cylinder, in camera coordinates.
  const Eigen::Vector3d axis = pose.rotation * roi.axis;
  const Eigen::Vector3d centre = pose.apply(roi.base_centre);
  const Eigen::Vector3d e1 = axis.unitOrthogonal(), e2 = axis.cross(e1);
  const double r = roi.radius / std::cos(M_PI / kPrismSides);
  s.bottom.resize(kPrismSides);
  s.top.resize(kPrismSides);
  for (int i = 0; i < kPrismSides; ++i) {
    const double theta = 2 * M_PI * i / kPrismSides;
    s.bottom[i] = centre + r * (std::cos(theta) * e1 + std::sin(theta) * e2);
    s.top[i] = s.bottom[i] + roi.height * axis;
  }

  // A near plane far closer than anything the cylinder's size could make visible.
  const std::array<ClipPlane, 5> planes = frustumPlanes(view, 1e-6 * (centre.norm() + roi.radius + roi.height));
  bool all_inside = true;
  for (int i = 0; i < kPrismSides && all_inside; ++i)
    for (const ClipPlane& plane : planes)
      if (plane.distance(s.bottom[i]) < 0 || plane.distance(s.top[i]) < 0) {
        all_inside = false;
        break;
      }

  s.projected.clear();
  auto project = [&](const Eigen::Vector3d& p) {
    s.projected.emplace_back(view.fx * p.x() / p.z() + view.cx, view.fy * p.y() / p.z() + view.cy);
  };
  if (all_inside) {
    for (int i = 0; i < kPrismSides; ++i) project(s.bottom[i]), project(s.top[i]);
  } else {
    // The clipped solid is convex: its projection is the hull of its clipped faces' vertices.
    auto addClippedFace = [&]() {
      for (const ClipPlane& plane : planes) {
        clipPolygon(s.face, plane, s.clipped);
        std::swap(s.face, s.clipped);
        if (s.face.empty()) return;
      }
      for (const auto& p : s.face) project(p);
    };
    s.face.assign(s.bottom.begin(), s.bottom.end());
    addClippedFace();
    s.face.assign(s.top.begin(), s.top.end());
    addClippedFace();
    for (int i = 0; i < kPrismSides; ++i) {
      const int j = (i + 1) % kPrismSides;
      s.face.clear();
      s.face.push_back(s.bottom[i]);
      s.face.push_back(s.bottom[j]);
      s.face.push_back(s.top[j]);
      s.face.push_back(s.top[i]);
      addClippedFace();
    }
  }
  if (s.projected.empty()) return false;

  // Conservative: a pixel is in when its square touches the projection, i.e. when its centre is
  // in the hull grown by half a pixel each way (the hull of the hull's corners +-0.5).
  convexHull(s.projected, s.hull);
  s.projected.clear();
  for (const auto& p : s.hull)
    for (const Eigen::Vector2d& corner : {Eigen::Vector2d(-0.5, -0.5), Eigen::Vector2d(0.5, -0.5), Eigen::Vector2d(0.5, 0.5),
                                         Eigen::Vector2d(-0.5, 0.5)})
      s.projected.push_back(p + corner);
  convexHull(s.projected, s.hull);
  Eigen::Vector2d low = s.hull[0], high = s.hull[0];
  for (const auto& p : s.hull) low = low.cwiseMin(p), high = high.cwiseMax(p);
  // Pixel centres the grown hull can contain; none inside the image: nothing of it is in view.
  const int x0 = std::max(0, static_cast<int>(std::ceil(low.x())));
  const int y0 = std::max(0, static_cast<int>(std::ceil(low.y())));
  const int x1 = std::min(view.width - 1, static_cast<int>(std::floor(high.x())));
  const int y1 = std::min(view.height - 1, static_cast<int>(std::floor(high.y())));
  if (x0 > x1 || y0 > y1) return false;

  filled = cv::Rect(cv::Point(x0, y0), cv::Point(x1 + 1, y1 + 1));
  fillCentresInside(s.hull, filled, s.crossings, mask);
  return true;
}

}  // namespace diminish
