// Pre-observation with a camera that does not move (a wall or mast camera): there is no parallax,
// so no structure from motion (issue 20). While a capture bootstraps, StillCameraMonitor follows
// corners of the first frame of a "still run"; as long as enough of them stay where they were, the
// camera is still and the frames are kept (an object moving in front only takes its own corners
// away). Any shift of the view (a knock, a pan) ends the run and starts a new one at that frame.
//
// A still run that ends the capture and is long enough becomes the model (buildStillModel): one
// keyframe, the per-pixel median of the kept frames (sensor noise averages out and whatever passed
// through is dropped), on a plane at depth 1. No depth is known and none is needed: drawn from its
// own pose the plane reproduces the keyframe exactly, and the tracker follows a small knock of the
// camera as the plane's homography.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "algo/capture/capture_options.h"
#include "algo/capture/feature_tracking.h"
#include "algo/core/camera_intrinsics.h"
#include "algo/model/textured_model.h"

namespace diminish {

class StillCameraMonitor {
 public:
  explicit StillCameraMonitor(const CaptureOptions& options);

  // One frame of the capture; `previous` is the last frame's pyramid (empty on the first call).
  void feed(const cv::Mat& image, const cv::Mat& grey, const LkPyramid& pyramid, const LkPyramid& previous,
            int64_t timestamp_ns);

  // Frames in the current still run (the frame it began with included).
  int runFrames() const { return run_frames_; }
  // The current run is long enough for a still-camera model.
  bool isStill() const { return run_frames_ >= options_.min_still_frames; }
  // Frames fed before the current run began (the camera moved, or a run was too short).
  int64_t framesBeforeRun() const { return frames_fed_ - run_frames_; }
  // Of the corners still tracked this frame, the fraction within still_max_shift_px of where
  // they were when the run began.
  double unmovedFraction() const { return unmoved_fraction_; }
  // The run's kept frames (deep copies, at most max_still_frames_kept, spread over the run).
  const std::vector<cv::Mat>& keptFrames() const { return kept_; }
  int64_t lastTimestampNs() const { return last_timestamp_ns_; }
  // Why the current run is not (yet) a still camera, in words; empty when isStill().
  std::string notStillReason() const;

 private:
  void startRun(const cv::Mat& image, const cv::Mat& grey);
  void keep(const cv::Mat& image);

  CaptureOptions options_;
  LkTracker tracker_;
  std::vector<cv::Point2f> reference_, current_, next_;
  std::vector<uchar> ok_;
  std::vector<cv::Mat> kept_, spare_;
  int keep_stride_ = 1;
  int run_frames_ = 0;
  int64_t frames_fed_ = 0;
  int64_t last_timestamp_ns_ = 0;
  double unmoved_fraction_ = 0;
  std::string last_reset_;  // why the last run ended
};

// The still-camera model of `frames` (same size and type, seen through `intrinsics`): one keyframe
// at the identity pose holding their per-pixel median, and a grid on the plane z = 1 of the camera
// frame reaching a little past the image on every side (so that a knocked camera still sees
// geometry at its borders). Scene up is the camera's up (-y): a still camera is mounted upright.
// metadata.camera_motion is "still". Throws std::invalid_argument on no frames or mixed sizes.
TexturedModel buildStillModel(const std::vector<cv::Mat>& frames, const CameraIntrinsics& intrinsics,
                              int64_t timestamp_ns);
// What the models of cameras without parallax (still, and rotation_sweep.h's) share once their
// keyframes, vertices and triangles are in: the fans, unit colour ratios, scene up -y, median-depth
// scale, the calibration and `camera_motion`.
void finishModelWithoutParallax(TexturedModel& model, const CameraIntrinsics& intrinsics, const std::string& camera_motion);

// How far the picture of a still camera's model has moved at `pose` (a knock): the mean distance,
// in pixels of the pinhole `view`, between five points of the image (its centre and the centres of
// its quarters) and where their points on the model's plane are seen at `pose`. A plane leaves
// the pose's rotation and translation partly interchangeable; what they do to the picture is not.
double stillViewShiftPx(const WorldToCamera& pose, const CameraIntrinsics& view);

// The per-pixel median of `frames` (CV_8UC1 or CV_8UC3, same size and type); the lower middle one
// for an even count.
cv::Mat perPixelMedian(const std::vector<cv::Mat>& frames);

}  // namespace diminish
