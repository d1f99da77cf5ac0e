// Calibration targets: what a board looks like (its points on the board plane, in millimetres),
// finding it in an image, and drawing it (to print it, and for the synthetic tests).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "algo/core/result.h"

namespace diminish::calib {

enum class PatternKind {
  Chessboard,         // black and white squares; its inner corners are the points
  Charuco,            // a chessboard with ArUco markers in its white squares: partly hidden boards still count
  Circles,            // a symmetric grid of dark dots on white
  AsymmetricCircles,  // OpenCV's asymmetric grid: every other row shifted by half a spacing
};
const char* toString(PatternKind kind);  // "chessboard", "charuco", "circles", "acircles"
std::optional<PatternKind> patternKindFromName(const std::string& name);

struct PatternSpec {
  PatternKind kind = PatternKind::Chessboard;
  // Chessboard: inner corners across x down (a board of 10 x 7 squares has 9 x 6 corners).
  // ChArUco: squares across x down. Circles: dots across x down. Asymmetric circles: OpenCV's
  // convention, dots per row (counting both staggered rows' dots in a 2-row band) x rows.
  int columns = 0, rows = 0;
  // Chessboard and ChArUco: the side of a square. Circles: the distance between neighbouring
  // centres. Asymmetric circles: the distance between neighbouring rows (the centres in one row
  // are twice this apart), as in OpenCV's sample.
  double spacing_mm = 0;
  double marker_mm = 0;                   // ChArUco marker side; 0 = 0.75 of the square
  std::string dictionary = "DICT_4X4_50";  // ChArUco: an OpenCV predefined ArUco dictionary

  // Empty when the spec can be used; otherwise what is wrong with it.
  std::string validationError() const;
  // Every point of the board (z = 0, millimetres), in the order a full detection gives them.
  std::vector<cv::Point3f> boardPoints() const;
  size_t pointCount() const;
  // "chessboard 9x6, 25 mm squares" and the like.
  std::string describe() const;
};

// Parses "9x6" into columns x rows; nullopt when it is not two positive integers.
std::optional<cv::Size> parsePatternSize(const std::string& text);

// Parses the one-string form "KIND:COLUMNSxROWS:SPACING_MM" ("chessboard:9x6:25") the daemon's
// settings and commands use; the spec is validated (validationError) as well.
Result<PatternSpec> parsePatternSpec(const std::string& text);

struct PatternDetection {
  bool found = false;
  std::vector<cv::Point2f> image_points;   // sub-pixel, in OpenCV pixel coordinates
  std::vector<cv::Point3f> board_points;   // the matching board points (ChArUco: only those seen)
};

// Finds the board in an 8-bit grey or BGR image. ChArUco needs at least 6 corners to count as
// found; every other kind needs all of its points.
PatternDetection detectPattern(const cv::Mat& image, const PatternSpec& spec);

// The board as an 8-bit grey picture at `pixels_per_mm`, with a white margin of `margin_px`
// around it. `board_origin_px` gets the pixel position of board point (0, 0, 0); board x runs
// along image x and board y along image y, so a board point (X, Y) is at origin + (X, Y) * scale.
cv::Mat drawPattern(const PatternSpec& spec, double pixels_per_mm, int margin_px, cv::Point2d* board_origin_px = nullptr);

}  // namespace diminish::calib
