// Intrinsics and distortion from views of a calibration board (OpenCV's calibrateCamera, Zhang's
// method), with what tells whether to trust them: the reprojection error of each view (outlier
// views dropped and named), the image area the board covered, the standard deviations of focal
// length and principal point, and a verdict.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "algo/calib/view_selection.h"
#include "algo/core/camera_intrinsics.h"

namespace diminish::calib {

struct CalibrationView {
  std::string name;                        // file name or frame number, for the report
  std::vector<cv::Point2f> image_points;
  std::vector<cv::Point3f> board_points;   // millimetres, z = 0
};

struct CalibrationOptions {
  int min_views = 4;  // fewer views (after dropping outliers) are refused
  // The board normals must spread over at least this angle, else the focal length is not
  // determined ("the views all look alike").
  double min_tilt_spread_deg = 4;
  // k3 (the r^6 term) is fitted only from this many views on: with few views it soaks up noise.
  int views_for_k3 = 12;
  // A view whose RMS error exceeds outlier_factor x the median view's and min_outlier_px is
  // dropped (at most a quarter of the views), and the camera is calibrated again without it.
  double outlier_factor = 2.5;
  double min_outlier_px = 0.5;
  // Verdict thresholds. Uncertainties are one standard deviation.
  double good_rms_px = 0.5, usable_rms_px = 1.0;
  double good_coverage = 0.5, usable_coverage = 0.2;
  double good_focal_sigma = 0.005, usable_focal_sigma = 0.02;  // relative to the focal length
  double good_centre_sigma_px = 4, usable_centre_sigma_px = 12;
  int good_views = 10;
  int max_views_for_jackknife = 20;  // each view costs one more calibration
};

enum class Verdict { Good, Usable, Redo };
const char* toString(Verdict verdict);
std::optional<Verdict> verdictFromName(const std::string& name);

struct ViewError {
  std::string name;
  double rms_px = 0;
  size_t points = 0;
  bool dropped = false;  // an outlier: not in the final calibration
};

struct CalibrationReport {
  CameraIntrinsics intrinsics;
  double rms_px = 0;                 // over every point of the views used
  std::vector<ViewError> views;      // every view given, in order; rms of dropped ones from the first pass
  std::vector<std::string> dropped;  // names of the outlier views
  size_t views_used = 0, points_used = 0;
  double coverage = 0;               // fraction of the image inside some used view's board hull
  std::vector<std::string> uncovered;  // parts of the image the board never reached
  double tilt_spread_deg = 0;        // widest angle between two used views' boards
  // One standard deviation (OpenCV's, from the residuals): pixels for fx fy cx cy.
  double sigma_fx = 0, sigma_fy = 0, sigma_cx = 0, sigma_cy = 0;
  std::vector<double> sigma_distortion;  // k1 k2 p1 p2 [k3]
  // Leave-one-out (jackknife) standard errors of fx fy cx cy, from calibrating once without each
  // view: with few views OpenCV's figures above are optimistic (they trust the model and take the
  // residuals as independent noise), this one shows how much one view moves the result. Zero when
  // not computed (more than CalibrationOptions::max_views_for_jackknife views).
  double jackknife_fx = 0, jackknife_fy = 0, jackknife_cx = 0, jackknife_cy = 0;
  bool fitted_k3 = false;
  Verdict verdict = Verdict::Redo;
  std::string reason;                // why the verdict (each criterion that kept it from "good")

  // The larger of OpenCV's and the jackknife's figure, relative to the focal length / in pixels.
  double relativeFocalSigma() const;
  double centreSigmaPx() const;
  // The report as the command prints it, several lines.
  std::string text() const;
};

enum class CalibrationError { None, PatternNotFound, TooFewViews, ViewsAlike, Failed };
const char* toString(CalibrationError error);

struct CalibrationOutcome {
  CalibrationError error = CalibrationError::None;
  std::string message;                    // what went wrong and what to do; empty on success
  std::optional<CalibrationReport> report;
  bool ok() const { return error == CalibrationError::None; }
};

// Calibrates from views of one board, all at `image_size`. Views with fewer than 4 points are
// ignored. Never throws for bad input: the outcome says what is wrong.
CalibrationOutcome calibrateViews(const std::vector<CalibrationView>& views, cv::Size image_size,
                                  const CalibrationOptions& options = {});

}  // namespace diminish::calib
