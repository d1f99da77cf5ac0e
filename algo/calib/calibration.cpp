#include "algo/calib/calibration.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <sstream>

#include <opencv2/calib3d.hpp>

namespace diminish::calib {

namespace {

std::string format(const char* pattern, double a, double b = 0, double c = 0) {
  char text[160];
  std::snprintf(text, sizeof text, pattern, a, b, c);
  return text;
}

struct Fit {
  CameraIntrinsics intrinsics;
  double rms = 0;
  std::vector<double> view_rms;
  std::vector<double> sigma;  // OpenCV's stdDeviationsIntrinsics
  std::vector<ViewGeometry> boards;  // each view's board normal in the calibrated camera
};

Fit fit(const std::vector<const CalibrationView*>& views, cv::Size size, bool with_k3) {
  std::vector<std::vector<cv::Point3f>> board;
  std::vector<std::vector<cv::Point2f>> image;
  for (const CalibrationView* v : views) {
    board.push_back(v->board_points);
    image.push_back(v->image_points);
  }
  cv::Mat K, dist, std_intrinsics, std_extrinsics, per_view;
  std::vector<cv::Mat> rvecs, tvecs;
  const int flags = with_k3 ? 0 : cv::CALIB_FIX_K3;
  Fit f;
  f.rms = cv::calibrateCamera(board, image, size, K, dist, rvecs, tvecs, std_intrinsics, std_extrinsics, per_view, flags,
                              cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 100, 1e-12));
  f.intrinsics = CameraIntrinsics::pinhole(size.width, size.height, K.at<double>(0, 0), K.at<double>(1, 1),
                                           K.at<double>(0, 2), K.at<double>(1, 2));
  for (int i = 0; i < int(std::min<size_t>(dist.total(), 8)); ++i) f.intrinsics.distortion[size_t(i)] = dist.at<double>(i);
  for (int i = 0; i < int(per_view.total()); ++i) f.view_rms.push_back(per_view.at<double>(i));
  for (int i = 0; i < int(std_intrinsics.total()); ++i) f.sigma.push_back(std_intrinsics.at<double>(i));
  for (const cv::Mat& rvec : rvecs) {
    cv::Matx33d R;
    cv::Rodrigues(rvec, R);
    ViewGeometry g;
    g.normal = cv::Vec3d(R(0, 2), R(1, 2), R(2, 2));
    if (g.normal[2] < 0) g.normal = -g.normal;
    f.boards.push_back(g);
  }
  return f;
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + long(v.size() / 2), v.end());
  return v[v.size() / 2];
}

// The verdict and every reason it is not "good".
void judge(CalibrationReport& r, const CalibrationOptions& o) {
  std::vector<std::string> redo, fair;
  auto grade = [&](bool bad, bool not_good, const std::string& why) {
    if (bad)
      redo.push_back(why);
    else if (not_good)
      fair.push_back(why);
  };
  grade(r.rms_px > o.usable_rms_px, r.rms_px > o.good_rms_px,
        format("reprojection error %.2f px (good <= %.2f, usable <= %.2f): blur, a bent board or wrong corners", r.rms_px,
               o.good_rms_px, o.usable_rms_px));
  const double focal = r.relativeFocalSigma();
  grade(focal > o.usable_focal_sigma, focal > o.good_focal_sigma,
        format("focal length uncertain by %.2f%% (one sigma; good <= %.2f%%, usable <= %.2f%%)", 100 * focal,
               100 * o.good_focal_sigma, 100 * o.usable_focal_sigma) +
            ": more views with the board tilted");
  const double centre = r.centreSigmaPx();
  grade(centre > o.usable_centre_sigma_px, centre > o.good_centre_sigma_px,
        format("principal point uncertain by %.1f px (one sigma; good <= %.1f, usable <= %.1f)", centre,
               o.good_centre_sigma_px, o.usable_centre_sigma_px) +
            ": more views, tilted both ways");
  std::string where;
  for (const std::string& u : r.uncovered) where += (where.empty() ? "" : ", ") + u;
  grade(r.coverage < o.usable_coverage, r.coverage < o.good_coverage,
        format("the board covered %.0f%% of the image (good >= %.0f%%, usable >= %.0f%%)", 100 * r.coverage,
               100 * o.good_coverage, 100 * o.usable_coverage) +
            (where.empty() ? "" : "; never reached: " + where));
  grade(false, int(r.views_used) < o.good_views,
        std::to_string(r.views_used) + " views (good from " + std::to_string(o.good_views) + ")");
  r.verdict = !redo.empty() ? Verdict::Redo : !fair.empty() ? Verdict::Usable : Verdict::Good;
  const auto& reasons = !redo.empty() ? redo : fair;
  r.reason.clear();
  for (const std::string& why : reasons) r.reason += (r.reason.empty() ? "" : "; ") + why;
  if (r.reason.empty()) r.reason = "every criterion met";
}

}  // namespace

const char* toString(Verdict v) {
  switch (v) {
    case Verdict::Good: return "good";
    case Verdict::Usable: return "usable";
    case Verdict::Redo: return "redo";
  }
  return "unknown";
}

std::optional<Verdict> verdictFromName(const std::string& name) {
  for (Verdict v : {Verdict::Good, Verdict::Usable, Verdict::Redo})
    if (name == toString(v)) return v;
  return std::nullopt;
}

const char* toString(CalibrationError e) {
  switch (e) {
    case CalibrationError::None: return "none";
    case CalibrationError::PatternNotFound: return "pattern-not-found";
    case CalibrationError::TooFewViews: return "too-few-views";
    case CalibrationError::ViewsAlike: return "views-alike";
    case CalibrationError::Failed: return "failed";
  }
  return "unknown";
}

double CalibrationReport::relativeFocalSigma() const {
  if (intrinsics.fx <= 0 || intrinsics.fy <= 0) return INFINITY;
  return std::max(std::max(sigma_fx, jackknife_fx) / intrinsics.fx, std::max(sigma_fy, jackknife_fy) / intrinsics.fy);
}

double CalibrationReport::centreSigmaPx() const {
  return std::max(std::max(sigma_cx, jackknife_cx), std::max(sigma_cy, jackknife_cy));
}

std::string CalibrationReport::text() const {
  std::ostringstream t;
  const CameraIntrinsics& k = intrinsics;
  t << "intrinsics (" << k.width << "x" << k.height << ", one standard deviation after +-):\n";
  t << format("  fx %.2f +- %.2f px (%.2f%%)", k.fx, sigma_fx, 100 * sigma_fx / k.fx)
    << format("   fy %.2f +- %.2f px (%.2f%%)\n", k.fy, sigma_fy, 100 * sigma_fy / k.fy);
  t << format("  cx %.2f +- %.2f px", k.cx, sigma_cx) << format("   cy %.2f +- %.2f px\n", k.cy, sigma_cy);
  static const char* const names[] = {"k1", "k2", "p1", "p2", "k3"};
  if (jackknife_fx > 0)
    t << format("  leave-one-out: fx +- %.2f px (%.2f%%)", jackknife_fx, 100 * jackknife_fx / k.fx)
      << format("   fy +- %.2f px   cx +- %.2f px", jackknife_fy, jackknife_cx) << format("   cy +- %.2f px\n", jackknife_cy);
  t << "  distortion";
  for (size_t i = 0; i < 5; ++i) {
    if (i == 4 && !fitted_k3) {
      t << " (k3 not fitted: fewer views than it needs)";
      break;
    }
    t << " " << names[i] << " " << format("%.5f", k.distortion[i]);
    if (i < sigma_distortion.size()) t << format(" +- %.5f", sigma_distortion[i]);
  }
  t << "\n";
  t << format("reprojection error %.3f px RMS over ", rms_px) << views_used << " views (" << points_used << " points)\n";
  t << "per view:";
  for (const ViewError& v : views)
    t << " " << v.name << format(" %.3f", v.rms_px) << (v.dropped ? " (dropped)" : "");
  t << "\n";
  if (!dropped.empty()) {
    t << "dropped as outliers:";
    for (const std::string& d : dropped) t << " " << d;
    t << "\n";
  }
  t << format("coverage %.0f%% of the image", 100 * coverage);
  if (!uncovered.empty()) {
    t << "; never reached:";
    for (const std::string& u : uncovered) t << " " << u;
  }
  t << format("\nboard angles span %.1f deg\n", tilt_spread_deg);
  t << "verdict: " << toString(verdict) << " (" << reason << ")\n";
  return t.str();
}

CalibrationOutcome calibrateViews(const std::vector<CalibrationView>& views, cv::Size size, const CalibrationOptions& o) {
  CalibrationOutcome out;
  std::vector<const CalibrationView*> usable;
  std::vector<ViewGeometry> geometry;
  for (const CalibrationView& v : views) {
    ViewGeometry g;
    if (v.image_points.size() >= 4 && v.image_points.size() == v.board_points.size() && viewGeometry(v.image_points, v.board_points, size, g)) {
      usable.push_back(&v);
      geometry.push_back(g);
    }
  }
  if (usable.empty()) {
    out.error = CalibrationError::PatternNotFound;
    out.message = "the board was found in none of the " + std::to_string(views.size()) +
                  " views: check --pattern, --size (inner corners for a chessboard) and the lighting";
    return out;
  }
  if (int(usable.size()) < o.min_views) {
    out.error = CalibrationError::TooFewViews;
    out.message = "too few views: the board was found in " + std::to_string(usable.size()) + ", at least " +
                  std::to_string(o.min_views) + " are needed (more than 10 for a good calibration)";
    return out;
  }
  const double spread = normalSpreadDeg(geometry);
  if (spread < o.min_tilt_spread_deg) {
    out.error = CalibrationError::ViewsAlike;
    out.message = format("the views all look alike: the board faces the camera the same way in all of them (its angle "
                         "varies by %.1f deg, at least %.0f needed): tilt it left, right, up and down between views",
                         spread, o.min_tilt_spread_deg);
    return out;
  }

  const bool with_k3 = int(usable.size()) >= o.views_for_k3;
  Fit first;
  try {
    first = fit(usable, size, with_k3);
  } catch (const cv::Exception& e) {
    out.error = CalibrationError::Failed;
    out.message = std::string("OpenCV's calibration failed: ") + e.what();
    return out;
  }

  // The same test with the calibrated camera: a rough focal length makes boards slid across the
  // image look tilted, the calibrated one does not.
  if (const double calibrated_spread = normalSpreadDeg(first.boards); calibrated_spread < o.min_tilt_spread_deg) {
    out.error = CalibrationError::ViewsAlike;
    out.message = format("the views all look alike: the board faces the camera the same way in all of them (its angle "
                         "varies by %.1f deg, at least %.0f needed): tilt it left, right, up and down between views",
                         calibrated_spread, o.min_tilt_spread_deg);
    return out;
  }

  // Outliers: views much worse than the median, at most a quarter, never below min_views.
  CalibrationReport r;
  std::vector<ViewError> errors;
  for (size_t i = 0; i < usable.size(); ++i) errors.push_back({usable[i]->name, first.view_rms[i], usable[i]->image_points.size(), false});
  const double threshold = std::max(o.outlier_factor * median(first.view_rms), o.min_outlier_px);
  std::vector<size_t> order(usable.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return first.view_rms[a] > first.view_rms[b]; });
  const size_t max_drop = std::min(usable.size() / 4, usable.size() - size_t(o.min_views));
  size_t dropped = 0;
  for (size_t i : order) {
    if (dropped >= max_drop || first.view_rms[i] <= threshold) break;
    errors[i].dropped = true;
    r.dropped.push_back(errors[i].name);
    ++dropped;
  }
  Fit final_fit = first;
  std::vector<const CalibrationView*> kept;
  std::vector<ViewGeometry> kept_geometry;
  for (size_t i = 0; i < usable.size(); ++i)
    if (!errors[i].dropped) {
      kept.push_back(usable[i]);
      kept_geometry.push_back(geometry[i]);
    }
  if (dropped > 0) {
    try {
      final_fit = fit(kept, size, with_k3);
    } catch (const cv::Exception& e) {
      out.error = CalibrationError::Failed;
      out.message = std::string("OpenCV's calibration failed without the outlier views: ") + e.what();
      return out;
    }
    for (size_t i = 0, j = 0; i < usable.size(); ++i)
      if (!errors[i].dropped) errors[i].rms_px = final_fit.view_rms[j++];
  }

  r.intrinsics = final_fit.intrinsics;
  if (const std::string why = r.intrinsics.validationError(); !why.empty()) {
    out.error = CalibrationError::Failed;
    out.message = "the calibration gave an invalid camera (" + why + "): the views do not constrain it";
    return out;
  }
  r.rms_px = final_fit.rms;
  // Views not used at all (too few points) are listed too, so every name given appears.
  for (const CalibrationView& v : views)
    if (std::find(usable.begin(), usable.end(), &v) == usable.end()) r.views.push_back({v.name, 0, v.image_points.size(), true});
  for (const ViewError& e : errors) r.views.push_back(e);
  r.views_used = kept.size();
  for (const CalibrationView* v : kept) r.points_used += v->image_points.size();
  CoverageMap coverage(size);
  for (const CalibrationView* v : kept) coverage.add(v->image_points);
  r.coverage = coverage.fraction();
  r.uncovered = coverage.emptyRegions();
  r.tilt_spread_deg = normalSpreadDeg(kept_geometry);
  const auto& s = final_fit.sigma;
  if (s.size() >= 4) {
    r.sigma_fx = s[0];
    r.sigma_fy = s[1];
    r.sigma_cx = s[2];
    r.sigma_cy = s[3];
  }
  r.fitted_k3 = with_k3;
  // Jackknife: se = sqrt((n - 1) / n * sum (theta_i - mean)^2) over the leave-one-out fits.
  if (kept.size() > size_t(std::max(3, o.min_views - 1)) && int(kept.size()) <= o.max_views_for_jackknife) {
    std::vector<cv::Vec4d> thetas;
    for (size_t leave = 0; leave < kept.size(); ++leave) {
      std::vector<const CalibrationView*> subset;
      for (size_t i = 0; i < kept.size(); ++i)
        if (i != leave) subset.push_back(kept[i]);
      try {
        const Fit f = fit(subset, size, with_k3);
        thetas.emplace_back(f.intrinsics.fx, f.intrinsics.fy, f.intrinsics.cx, f.intrinsics.cy);
      } catch (const cv::Exception&) {
      }
    }
    if (thetas.size() == kept.size()) {
      cv::Vec4d mean(0, 0, 0, 0);
      for (const cv::Vec4d& t : thetas) mean += t;
      mean *= 1.0 / double(thetas.size());
      cv::Vec4d sum(0, 0, 0, 0);
      for (const cv::Vec4d& t : thetas) sum += (t - mean).mul(t - mean);
      const double n = double(thetas.size());
      r.jackknife_fx = std::sqrt((n - 1) / n * sum[0]);
      r.jackknife_fy = std::sqrt((n - 1) / n * sum[1]);
      r.jackknife_cx = std::sqrt((n - 1) / n * sum[2]);
      r.jackknife_cy = std::sqrt((n - 1) / n * sum[3]);
    }
  }
  for (size_t i = 4; i < std::min<size_t>(s.size(), with_k3 ? 9 : 8); ++i) r.sigma_distortion.push_back(s[i]);
  judge(r, o);
  out.report = std::move(r);
  return out;
}

}  // namespace diminish::calib
