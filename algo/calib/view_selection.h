// Where a view puts the board: position, size and tilt, and which part of the image its points
// cover. Live calibration keeps a view only when it adds one of these, and says when the kept
// views are enough.
#pragma once

#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace diminish::calib {

struct ViewGeometry {
  cv::Point2d centre;    // centroid of the points, as a fraction of the image width and height
  double scale = 0;      // sqrt(area of the points' convex hull / image area)
  // The board's normal from a rough camera (focal = image diagonal, centre in the middle): its
  // angle from the optical axis, and that angle's horizontal and vertical parts (degrees).
  double tilt_deg = 0, tilt_x_deg = 0, tilt_y_deg = 0;
  cv::Vec3d normal{0, 0, 1};
};

// Needs at least 4 points, not all on one line; returns false otherwise.
bool viewGeometry(const std::vector<cv::Point2f>& image_points, const std::vector<cv::Point3f>& board_points,
                  cv::Size image_size, ViewGeometry& out);

// The largest angle between the board normals of any two views (degrees). Zhang's method needs
// the board at different angles: views whose normals agree leave the focal length undetermined.
double normalSpreadDeg(const std::vector<ViewGeometry>& views);

// The image divided into cells; a cell counts as covered when it lies inside some view's convex
// hull of points. Edges and corners of the image are where distortion shows, so they matter.
class CoverageMap {
 public:
  explicit CoverageMap(cv::Size image_size, int cells_across = 16);
  void add(const std::vector<cv::Point2f>& image_points);
  double fraction() const;  // of the cells, 0..1
  // The parts of the image (of a 3 x 3 split: "top-left", "centre", ...) less than half covered.
  std::vector<std::string> emptyRegions() const;
  const cv::Mat& cells() const { return cells_; }  // CV_8U, 255 = covered

 private:
  cv::Size image_size_;
  cv::Mat cells_;
  cv::Mat hull_mask_;  // scratch
};

struct SelectionOptions {
  // A view is new when, against every kept view, one of these differs by at least this much.
  double min_move = 0.12;       // centre, fraction of the image
  double min_scale_change = 0.15;  // relative change of the scale
  double min_tilt_change_deg = 8;
  // "Enough": at least this many views, this much coverage and this spread of board angles.
  int enough_views = 12;
  double enough_coverage = 0.6;
  double enough_tilt_spread_deg = 30;
};

// The kept views' geometry and coverage; decides whether a new view adds anything.
class ViewSelector {
 public:
  ViewSelector(cv::Size image_size, const SelectionOptions& options);
  // Empty when the view adds position, scale or tilt; otherwise why it was not taken.
  std::string noveltyProblem(const ViewGeometry& view) const;
  void keep(const ViewGeometry& view, const std::vector<cv::Point2f>& image_points);
  size_t kept() const { return views_.size(); }
  double coverage() const { return coverage_.fraction(); }
  double tiltSpreadDeg() const { return normalSpreadDeg(views_); }
  bool enough() const;
  // What to do next: "" when enough, else e.g. "tilt the board more; cover top-left, bottom-right".
  std::string hint() const;
  const CoverageMap& coverageMap() const { return coverage_; }

 private:
  SelectionOptions options_;
  std::vector<ViewGeometry> views_;
  CoverageMap coverage_;
};

}  // namespace diminish::calib
