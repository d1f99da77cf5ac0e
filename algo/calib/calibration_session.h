// A calibration in progress: frames go in one at a time, progress comes out after each, and
// finish() calibrates from the views kept. `diminish calibrate` drives it over an image folder,
// a recording or a live camera; the daemon's calibration mode drives it from its camera thread.
//
//   calib::SessionOptions options;
//   options.pattern = {calib::PatternKind::Chessboard, 9, 6, 25.0};
//   calib::CalibrationSession session(options);
//   while (camera delivers frame) {
//     const calib::FeedResult r = session.feed(frame);      // detection: tens of ms per frame
//     const calib::CalibrationProgress& p = session.progress();
//     emit progress event (p.accepted, p.coverage, p.tilt_spread_deg, p.hint); stop when p.enough
//   }
//   const calib::CalibrationOutcome outcome = session.finish();  // a second or so
//   outcome.ok() ? store outcome.report->intrinsics (calibration_store.h) : show outcome.message
//
// Not thread-safe: one thread feeds and finishes. feed() detects the board in the whole frame,
// which allocates: run it on frames set aside for it (every few frames live), not per display frame.
#pragma once

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "algo/calib/calibration.h"
#include "algo/calib/calibration_pattern.h"
#include "algo/calib/view_selection.h"
#include "algo/core/image_frame.h"

namespace diminish::calib {

struct SessionOptions {
  PatternSpec pattern;
  CalibrationOptions calibration;
  SelectionOptions selection;
  // true (live cameras, recordings): keep a view only when it adds position, scale or tilt, so a
  // steady stream of frames does not fill the calibration with copies of one view. false (a
  // folder of chosen pictures): keep every view the board is found in.
  bool select_views = true;
};

struct FeedResult {
  bool found = false;     // the board was found in this frame
  bool accepted = false;  // and the view was kept
  std::string reason;     // why it was not kept (empty when it was)
};

struct CalibrationProgress {
  size_t frames = 0;           // fed so far
  size_t found = 0;            // frames the board was found in
  size_t accepted = 0;         // views kept
  double coverage = 0;         // of the image by the kept views' boards, 0..1
  double tilt_spread_deg = 0;  // widest angle between two kept views' boards
  bool enough = false;         // SelectionOptions' targets met: finish() now
  std::string hint;            // what the views still lack ("" when enough)
};

class CalibrationSession {
 public:
  // Throws std::invalid_argument when the pattern spec is not usable (see PatternSpec).
  explicit CalibrationSession(const SessionOptions& options);

  // Looks for the board in an 8-bit grey or BGR image; every frame must have the first one's size.
  FeedResult feed(const cv::Mat& image, const std::string& name);
  FeedResult feed(const ImageFrame& frame);  // named "frame <source index or sequence>"

  const CalibrationProgress& progress() const { return progress_; }
  const std::vector<CalibrationView>& views() const { return views_; }
  cv::Size imageSize() const { return size_; }
  const SessionOptions& options() const { return options_; }

  // Calibrates from the kept views. The outcome's error says "pattern not found", "too few
  // views" or "views all alike" with a message an installer can act on. Can be called again
  // after more frames.
  CalibrationOutcome finish() const;

 private:
  SessionOptions options_;
  cv::Size size_;
  std::vector<CalibrationView> views_;
  ViewSelector selector_;
  CalibrationProgress progress_;
};

}  // namespace diminish::calib
