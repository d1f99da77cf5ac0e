#include "algo/calib/calibration_session.h"

#include <stdexcept>

namespace diminish::calib {

CalibrationSession::CalibrationSession(const SessionOptions& options)
    : options_(options), selector_(cv::Size(1, 1), options.selection) {
  if (const std::string why = options.pattern.validationError(); !why.empty())
    throw std::invalid_argument("calibration pattern: " + why);
}

FeedResult CalibrationSession::feed(const ImageFrame& frame) {
  const long long index = frame.source_index >= 0 ? frame.source_index : static_cast<long long>(frame.sequence);
  return feed(frame.image, "frame " + std::to_string(index));
}

FeedResult CalibrationSession::feed(const cv::Mat& image, const std::string& name) {
  FeedResult r;
  ++progress_.frames;
  if (image.empty()) {
    r.reason = "empty image";
    return r;
  }
  if (size_.area() == 0) {
    size_ = image.size();
    selector_ = ViewSelector(size_, options_.selection);
  } else if (image.size() != size_) {
    r.reason = "image size " + std::to_string(image.cols) + "x" + std::to_string(image.rows) + " differs from the first (" +
               std::to_string(size_.width) + "x" + std::to_string(size_.height) + ")";
    return r;
  }
  PatternDetection d = detectPattern(image, options_.pattern);
  ViewGeometry g;
  if (!d.found || !viewGeometry(d.image_points, d.board_points, size_, g)) {
    r.reason = "board not found";
    return r;
  }
  r.found = true;
  ++progress_.found;
  if (options_.select_views) r.reason = selector_.noveltyProblem(g);
  if (r.reason.empty()) {
    r.accepted = true;
    selector_.keep(g, d.image_points);
    views_.push_back({name, std::move(d.image_points), std::move(d.board_points)});
  }
  progress_.accepted = views_.size();
  progress_.coverage = selector_.coverage();
  progress_.tilt_spread_deg = selector_.tiltSpreadDeg();
  progress_.enough = selector_.enough();
  progress_.hint = selector_.hint();
  return r;
}

CalibrationOutcome CalibrationSession::finish() const {
  if (progress_.found == 0) {
    CalibrationOutcome out;
    out.error = CalibrationError::PatternNotFound;
    out.message = "the board (" + options_.pattern.describe() + ") was found in none of the " +
                  std::to_string(progress_.frames) +
                  " images: check --pattern and --size (a chessboard counts inner corners: 10 x 7 squares are 9x6), "
                  "that the whole board is in view, and the lighting";
    return out;
  }
  CalibrationOutcome out = calibrateViews(views_, size_, options_.calibration);
  if (out.error == CalibrationError::TooFewViews && options_.select_views && progress_.found > views_.size())
    out.message += "; the board was found in " + std::to_string(progress_.found) + " frames, but only " +
                   std::to_string(views_.size()) + " of them differed from each other: move, turn and tilt it between views";
  return out;
}

}  // namespace diminish::calib
