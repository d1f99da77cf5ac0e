#include "algo/calib/calibration_pattern.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <map>
#include <sstream>

#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

namespace diminish::calib {

namespace {

// A ChArUco board needs at least this many corners in a view to be used: fewer give a poor
// homography and almost nothing to the calibration.
constexpr int kMinCharucoCorners = 6;

const std::map<std::string, int>& dictionaries() {
  static const std::map<std::string, int> names = {
      {"DICT_4X4_50", cv::aruco::DICT_4X4_50},       {"DICT_4X4_100", cv::aruco::DICT_4X4_100},
      {"DICT_4X4_250", cv::aruco::DICT_4X4_250},     {"DICT_4X4_1000", cv::aruco::DICT_4X4_1000},
      {"DICT_5X5_50", cv::aruco::DICT_5X5_50},       {"DICT_5X5_100", cv::aruco::DICT_5X5_100},
      {"DICT_5X5_250", cv::aruco::DICT_5X5_250},     {"DICT_5X5_1000", cv::aruco::DICT_5X5_1000},
      {"DICT_6X6_50", cv::aruco::DICT_6X6_50},       {"DICT_6X6_100", cv::aruco::DICT_6X6_100},
      {"DICT_6X6_250", cv::aruco::DICT_6X6_250},     {"DICT_6X6_1000", cv::aruco::DICT_6X6_1000},
      {"DICT_7X7_50", cv::aruco::DICT_7X7_50},       {"DICT_7X7_100", cv::aruco::DICT_7X7_100},
      {"DICT_7X7_250", cv::aruco::DICT_7X7_250},     {"DICT_7X7_1000", cv::aruco::DICT_7X7_1000},
      {"DICT_ARUCO_ORIGINAL", cv::aruco::DICT_ARUCO_ORIGINAL},
      {"DICT_APRILTAG_36h11", cv::aruco::DICT_APRILTAG_36h11}};
  return names;
}

double markerSide(const PatternSpec& s) { return s.marker_mm > 0 ? s.marker_mm : 0.75 * s.spacing_mm; }

cv::Ptr<cv::aruco::CharucoBoard> charucoBoard(const PatternSpec& s) {
  const auto dictionary = cv::aruco::getPredefinedDictionary(dictionaries().at(s.dictionary));
  return cv::aruco::CharucoBoard::create(s.columns, s.rows, float(s.spacing_mm), float(markerSide(s)), dictionary);
}

cv::Mat grey(const cv::Mat& image) {
  if (image.channels() == 1) return image;
  cv::Mat g;
  cv::cvtColor(image, g, image.channels() == 4 ? cv::COLOR_BGRA2GRAY : cv::COLOR_BGR2GRAY);
  return g;
}

// Dark dots of any size the grid can have in this image: OpenCV's default blob detector stops at
// 5000 pixels, which a close-up board exceeds.
cv::Ptr<cv::FeatureDetector> dotDetector(const cv::Mat& image, const PatternSpec& s) {
  cv::SimpleBlobDetector::Params p;
  p.minArea = 8;
  p.maxArea = float(image.total()) / float(std::max<size_t>(4, s.pointCount()));
  p.filterByColor = true;
  p.blobColor = 0;
  p.minDistBetweenBlobs = 3;
  p.filterByCircularity = false;  // a tilted dot is an ellipse
  p.filterByConvexity = true;
  p.minConvexity = 0.8f;
  p.filterByInertia = true;
  p.minInertiaRatio = 0.05f;
  return cv::SimpleBlobDetector::create(p);
}

void fillDetection(PatternDetection& d, std::vector<cv::Point2f> corners, const PatternSpec& s) {
  d.found = corners.size() == s.pointCount();
  if (!d.found) return;
  d.image_points = std::move(corners);
  d.board_points = s.boardPoints();
}

}  // namespace

const char* toString(PatternKind kind) {
  switch (kind) {
    case PatternKind::Chessboard: return "chessboard";
    case PatternKind::Charuco: return "charuco";
    case PatternKind::Circles: return "circles";
    case PatternKind::AsymmetricCircles: return "acircles";
  }
  return "unknown";
}

std::optional<PatternKind> patternKindFromName(const std::string& name) {
  for (PatternKind k : {PatternKind::Chessboard, PatternKind::Charuco, PatternKind::Circles, PatternKind::AsymmetricCircles})
    if (name == toString(k)) return k;
  return std::nullopt;
}

std::optional<cv::Size> parsePatternSize(const std::string& text) {
  const size_t x = text.find_first_of("xX");
  if (x == std::string::npos || x == 0 || x + 1 >= text.size()) return std::nullopt;
  try {
    size_t used_w = 0, used_h = 0;
    const int w = std::stoi(text.substr(0, x), &used_w);
    const int h = std::stoi(text.substr(x + 1), &used_h);
    if (used_w != x || used_h != text.size() - x - 1 || w <= 0 || h <= 0) return std::nullopt;
    return cv::Size(w, h);
  } catch (const std::exception&) {
    return std::nullopt;
  }
}

Result<PatternSpec> parsePatternSpec(const std::string& text) {
  const std::string usage =
      "a pattern is KIND:COLUMNSxROWS:SPACING_MM (chessboard, charuco, circles, acircles; e.g. chessboard:9x6:25), got '" + text + "'";
  const size_t first = text.find(':');
  const size_t second = first == std::string::npos ? std::string::npos : text.find(':', first + 1);
  if (second == std::string::npos) return Failure{usage};
  const auto kind = patternKindFromName(text.substr(0, first));
  const auto size = parsePatternSize(text.substr(first + 1, second - first - 1));
  const std::string spacing_text = text.substr(second + 1);
  char* end = nullptr;
  const double spacing = spacing_text.empty() ? 0 : std::strtod(spacing_text.c_str(), &end);
  if (!kind || !size || spacing_text.empty() || *end != '\0') return Failure{usage};
  PatternSpec spec;
  spec.kind = *kind;
  spec.columns = size->width;
  spec.rows = size->height;
  spec.spacing_mm = spacing;
  if (const std::string why = spec.validationError(); !why.empty()) return Failure{why};
  return spec;
}

std::string PatternSpec::validationError() const {
  if (!std::isfinite(spacing_mm) || spacing_mm <= 0) return "the square or dot spacing must be a positive number of millimetres";
  switch (kind) {
    case PatternKind::Chessboard:
      if (columns < 2 || rows < 2) return "a chessboard needs at least 2 x 2 inner corners (a board of 3 x 3 squares)";
      break;
    case PatternKind::Charuco:
      if (columns < 3 || rows < 3) return "a ChArUco board needs at least 3 x 3 squares";
      if (!dictionaries().count(dictionary)) return "unknown ArUco dictionary '" + dictionary + "'";
      if (!std::isfinite(marker_mm) || marker_mm < 0 || markerSide(*this) >= spacing_mm)
        return "the ChArUco marker must be smaller than the square";
      if (size_t(columns * rows / 2) > size_t(cv::aruco::getPredefinedDictionary(dictionaries().at(dictionary))->bytesList.rows))
        return "the dictionary " + dictionary + " has fewer markers than a " + std::to_string(columns) + "x" +
               std::to_string(rows) + " board needs";
      break;
    case PatternKind::Circles:
    case PatternKind::AsymmetricCircles:
      if (columns < 3 || rows < 3) return "a circle grid needs at least 3 x 3 dots";
      break;
  }
  return "";
}

size_t PatternSpec::pointCount() const {
  if (kind == PatternKind::Charuco) return size_t(std::max(0, columns - 1) * std::max(0, rows - 1));
  return size_t(std::max(0, columns) * std::max(0, rows));
}

std::vector<cv::Point3f> PatternSpec::boardPoints() const {
  std::vector<cv::Point3f> points;
  const float s = float(spacing_mm);
  switch (kind) {
    case PatternKind::Chessboard:
    case PatternKind::Circles:
      for (int i = 0; i < rows; ++i)
        for (int j = 0; j < columns; ++j) points.emplace_back(j * s, i * s, 0.f);
      break;
    case PatternKind::AsymmetricCircles:
      for (int i = 0; i < rows; ++i)
        for (int j = 0; j < columns; ++j) points.emplace_back((2 * j + i % 2) * s, i * s, 0.f);
      break;
    case PatternKind::Charuco:
      points = charucoBoard(*this)->chessboardCorners;
      break;
  }
  return points;
}

std::string PatternSpec::describe() const {
  std::ostringstream text;
  text << toString(kind) << " " << columns << "x" << rows << ", ";
  switch (kind) {
    case PatternKind::Chessboard: text << spacing_mm << " mm squares"; break;
    case PatternKind::Charuco: text << spacing_mm << " mm squares, " << markerSide(*this) << " mm " << dictionary << " markers"; break;
    case PatternKind::Circles: text << spacing_mm << " mm between dots"; break;
    case PatternKind::AsymmetricCircles: text << spacing_mm << " mm between rows"; break;
  }
  return text.str();
}

PatternDetection detectPattern(const cv::Mat& image, const PatternSpec& spec) {
  PatternDetection d;
  if (image.empty() || !spec.validationError().empty()) return d;
  const cv::Mat g = grey(image);
  const cv::Size size(spec.columns, spec.rows);
  std::vector<cv::Point2f> corners;
  switch (spec.kind) {
    case PatternKind::Chessboard: {
      // The classic detector with its fast check rejects a frame without a board in ~25 ms
      // (640x480) and is accurate after sub-pixel refinement; the sector-based detector finds
      // boards it misses (blurred, small, partly shadowed) at ~160 ms a frame.
      if (cv::findChessboardCorners(g, size, corners,
                                    cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE | cv::CALIB_CB_FAST_CHECK)) {
        // The refinement window must stay inside one square: about 0.4 of the corner spacing.
        double spacing = 1e9;
        for (int r = 0; r < spec.rows; ++r)
          for (int c = 0; c + 1 < spec.columns; ++c)
            spacing = std::min<double>(spacing, cv::norm(corners[size_t(r * spec.columns + c + 1)] - corners[size_t(r * spec.columns + c)]));
        const int half = std::clamp(int(spacing * 0.4), 2, 10);
        cv::cornerSubPix(g, corners, {half, half}, {-1, -1},
                         cv::TermCriteria(cv::TermCriteria::EPS | cv::TermCriteria::COUNT, 40, 0.01));
        fillDetection(d, std::move(corners), spec);
        break;
      }
      corners.clear();
      if (cv::findChessboardCornersSB(g, size, corners, cv::CALIB_CB_NORMALIZE_IMAGE)) fillDetection(d, std::move(corners), spec);
      break;
    }
    case PatternKind::Circles:
    case PatternKind::AsymmetricCircles: {
      const int flags = spec.kind == PatternKind::Circles ? cv::CALIB_CB_SYMMETRIC_GRID : cv::CALIB_CB_ASYMMETRIC_GRID;
      if (cv::findCirclesGrid(g, size, corners, flags, dotDetector(g, spec))) fillDetection(d, std::move(corners), spec);
      break;
    }
    case PatternKind::Charuco: {
      const auto board = charucoBoard(spec);
      std::vector<std::vector<cv::Point2f>> marker_corners;
      std::vector<int> marker_ids;
      cv::aruco::detectMarkers(g, board->dictionary, marker_corners, marker_ids);
      if (marker_ids.size() < 2) break;
      std::vector<int> ids;
      cv::aruco::interpolateCornersCharuco(marker_corners, marker_ids, g, board, corners, ids);
      if (int(ids.size()) < kMinCharucoCorners) break;
      d.found = true;
      d.image_points = corners;
      for (int id : ids) d.board_points.push_back(board->chessboardCorners[size_t(id)]);
      break;
    }
  }
  return d;
}

cv::Mat drawPattern(const PatternSpec& spec, double ppm, int margin, cv::Point2d* origin) {
  const double s = spec.spacing_mm * ppm;
  cv::Mat out;
  cv::Point2d first;
  auto px = [](double v) { return int(std::lround(v)); };
  switch (spec.kind) {
    case PatternKind::Chessboard: {
      const int w = px((spec.columns + 1) * s), h = px((spec.rows + 1) * s);
      out.create(h + 2 * margin, w + 2 * margin, CV_8UC1);
      out.setTo(255);
      for (int r = 0; r <= spec.rows; ++r)
        for (int c = 0; c <= spec.columns; ++c)
          if ((r + c) % 2 == 0) {
            const cv::Point a(margin + px(c * s), margin + px(r * s)), b(margin + px((c + 1) * s), margin + px((r + 1) * s));
            cv::rectangle(out, cv::Rect(a, b), 0, cv::FILLED);
          }
      first = {margin + s, margin + s};
      break;
    }
    case PatternKind::Circles:
    case PatternKind::AsymmetricCircles: {
      const bool asym = spec.kind == PatternKind::AsymmetricCircles;
      const double radius = (asym ? 0.35 : 0.3) * s;
      const double w = asym ? (2 * (spec.columns - 1) + 1) * s + 2 * s : (spec.columns + 1) * s;
      const double h = (spec.rows + 1) * s;
      out.create(px(h) + 2 * margin, px(w) + 2 * margin, CV_8UC1);
      out.setTo(255);
      first = {margin + s, margin + s};
      // Drawn at 16x sub-pixel precision so that the dot centres are where the board says.
      constexpr int kShift = 4;
      for (const cv::Point3f& p : spec.boardPoints())
        cv::circle(out, cv::Point(px((first.x + p.x * ppm) * 16), px((first.y + p.y * ppm) * 16)), px(radius * 16), 0,
                   cv::FILLED, cv::LINE_AA, kShift);
      break;
    }
    case PatternKind::Charuco: {
      const int w = px(spec.columns * s), h = px(spec.rows * s);
      charucoBoard(spec)->draw(cv::Size(w + 2 * margin, h + 2 * margin), out, margin, 1);
      // Board (0, 0) is the board's outer corner; chessboardCorners are measured from it.
      first = {double(margin), double(margin)};
      break;
    }
  }
  if (origin) *origin = first;
  return out;
}

}  // namespace diminish::calib
