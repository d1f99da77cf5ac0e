// Pre-observation as a frame-by-frame state machine (paper 3.1-3.3): bootstrap, then track the
// camera against the model being built (LK of model points, EPnP + RANSAC, refined on the
// inliers) and insert view-dependent images (keyframes) automatically when tracking is good,
// the camera is far enough from every stored keyframe and the image is sharp. Optionally grows
// the map as the camera explores. The daemon and `diminish capture` feed it frames; each new
// keyframe goes to a sink so that it can be stored while capturing.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "algo/capture/bootstrapper.h"
#include "algo/capture/bundle_adjustment.h"
#include "algo/capture/capture_options.h"
#include "algo/capture/feature_tracking.h"
#include "algo/capture/local_adjustment.h"
#include "algo/capture/map_growth.h"
#include "algo/capture/mesh_builder.h"
#include "algo/capture/rotation_sweep.h"
#include "algo/capture/spare_image.h"
#include "algo/capture/still_camera.h"
#include "algo/core/image_frame.h"
#include "algo/core/pnp_ransac.h"
#include "algo/model/textured_model.h"

namespace diminish {

enum class CaptureState { Bootstrapping, Tracking, Lost };
const char* toString(CaptureState state);

// Where a frame's time went, in ms (0 for a step that did not run): `diminish bench capture`
// prints their medians and p99s.
struct CaptureStageTimes {
  double pyramid = 0;     // grey image and LK pyramid
  double lk = 0;          // the model points tracked (forward and backward)
  double candidates = 0;  // map growth's candidates tracked, sharpness
  double reacquire = 0;   // lost points matched again against the keyframes
  double pose = 0;        // EPnP + RANSAC, refinement, errors
  double keyframe = 0;    // keyframe insertion: image, pyramid, sink, map growth (local BA when in line)
  double local_ba = 0;    // taking the local adjustment up: the wait for the worker, if any, and the write-back
  double coverage = 0;    // the mesh's image coverage
  double total = 0;       // the whole feed()
};

struct CaptureProgress {
  CaptureState state = CaptureState::Bootstrapping;
  bool state_changed = false;
  bool keyframe_inserted = false;
  int64_t frame_index = -1;
  size_t keyframes = 0, vertices = 0, triangles = 0;
  size_t tracked_points = 0, inliers = 0, candidates = 0;
  double coverage = 0;           // fraction of the image the mesh covers from this pose
  double view_range_deg = 0;     // largest angle between two keyframes' optical axes
  double median_error_px = 0;    // over all tracked model points this frame, outliers included
  double mean_inlier_error_px = 0, std_inlier_error_px = 0;
  double median_flow_px = 0;     // image motion since the previous frame
  std::string message;           // bootstrap status, why tracking was lost, what happened
  std::string keyframe_refusal;  // why this tracked frame did not become a keyframe
  // How the camera moves: "parallax" once bootstrapped; before that "rotation" once it has turned
  // min_rotation_sweep_deg without translating (rotation_sweep_deg), "still" while the still run
  // is long enough for a still-camera model (still_frames), else "moving".
  std::string camera_motion = "moving";
  int still_frames = 0;
  double rotation_sweep_deg = 0;
  std::optional<WorldToCamera> pose;
  CaptureStageTimes stage_ms;
};

struct TrackedPose {
  int64_t frame_index = -1;
  int64_t timestamp_ns = 0;
  WorldToCamera pose;
};

struct CaptureSummary {
  BundleReport bundle;
  size_t vertices = 0, triangles = 0, keyframes = 0;
  std::string message;
};

class CaptureSession {
 public:
  // Called for each keyframe as it is inserted (index into model().keyframes).
  using KeyframeSink = std::function<void(const Keyframe& keyframe, size_t index)>;

  // `intrinsics` must be valid and match the frames' size (see validationError()).
  CaptureSession(const CameraIntrinsics& intrinsics, const CaptureOptions& options, KeyframeSink sink = {});

  CaptureProgress feed(const ImageFrame& frame);
  // Why finish() would give no model, in words; empty when it gives one (the capture bootstrapped,
  // the camera only turned: a rotation-only model, or it ended still: a still-camera model).
  std::string noModelReason() const;
  // Bundle adjustment (when enabled), then the fans and metadata; for a capture that never
  // bootstrapped, the rotation-only model (buildRotationModel) when the camera turned, else the
  // still-camera model (buildStillModel) when it ended still. Call once, at the end,
  // and only when noModelReason() is empty (else std::logic_error).
  CaptureSummary finish();

  CaptureState state() const { return state_; }
  const TexturedModel& model() const { return model_; }
  const std::vector<Observation>& observations() const { return observations_; }
  const std::vector<TrackedPose>& trajectory() const { return trajectory_; }
  const Bootstrapper& bootstrapper() const { return bootstrapper_; }
  // Median over every per-point error of every tracked frame (all tracked points, not only
  // the inliers), from a histogram with 0.01 px bins.
  double medianErrorAllFrames() const;
  size_t trackedFrames() const { return trajectory_.size(); }
  // Mean over tracked frames of the fraction of the image the mesh covers.
  double meanCoverage() const { return coverage_frames_ ? coverage_sum_ / double(coverage_frames_) : 0; }
  size_t lostFrames() const { return lost_frames_; }
  // Local adjustments run on the worker, and how many of them the frame path had to wait for
  // when it took them up (local_ba_lag_frames > 0).
  size_t localAdjustments() const { return local_adjustments_; }
  size_t localAdjustmentWaits() const { return local_adjustment_waits_; }
  int64_t bootstrapFrame() const { return bootstrap_frame_; }

 private:
  void initialiseModel(const BootstrapResult& result);
  void trackFrame(const ImageFrame& frame, const cv::Mat& grey, CaptureProgress& progress);
  bool estimatePose(CaptureProgress& progress);
  void reacquire(const WorldToCamera& pose);
  // Empty when this frame should become a keyframe, else why not.
  std::string keyframeRefusal(const CaptureProgress& progress) const;
  void insertKeyframe(const ImageFrame& frame, const cv::Mat& grey, CaptureProgress& progress);
  size_t addKeyframe(const cv::Mat& image, const cv::Mat& grey, const WorldToCamera& pose, int64_t timestamp_ns);
  void fillCounts(CaptureProgress& progress);
  // The local adjustment of the keyframes up to now: in line, or started on the worker.
  void adjustLocally();
  // Takes a local adjustment started on the worker up when it is due (or `now`), and starts the
  // one a later keyframe asked for meanwhile.
  void takeUpLocalAdjustment(bool now);
  void updateSharpness(const LkPyramid& pyramid);

  CameraIntrinsics intrinsics_, ideal_;
  cv::Matx33d k_;
  CaptureOptions options_;
  KeyframeSink sink_;
  MeshCulling culling_;
  Bootstrapper bootstrapper_;
  StillCameraMonitor still_;
  RotationSweepTracker rotation_;
  LkTracker tracker_;
  MapGrowth growth_;
  LocalAdjustmentJob local_ba_;
  SpareImage keyframe_images_;
  int64_t local_ba_due_frame_ = -1;     // frame_count_ at which the running adjustment is taken up
  size_t local_ba_keyframe_ = 0;        // the newest keyframe in it, and its pose before it
  WorldToCamera local_ba_keyframe_pose_;
  bool local_ba_wanted_ = false;        // a keyframe came while one ran: adjust again at take-up
  size_t local_adjustments_ = 0, local_adjustment_waits_ = 0;
  CaptureState state_ = CaptureState::Bootstrapping;

  LkPyramid pyramids_[2];
  int current_ = 0;
  cv::Mat grey_buffer_, coverage_mask_;
  int64_t frame_count_ = 0;

  TexturedModel model_;
  std::vector<Observation> observations_;
  std::vector<TrackedPose> trajectory_;
  std::map<size_t, LkPyramid> keyframe_pyramids_;  // the last few keyframes', for re-acquisition
  std::vector<double> keyframe_axes_angles_;

  // Model tracks: vertex id and position in the current frame (as seen, distorted).
  std::vector<uint32_t> track_vertex_;
  std::vector<cv::Point2f> track_pixels_, next_pixels_, ideal_pixels_;
  std::vector<cv::Point3f> object_points_;
  std::vector<uchar> ok_;
  std::vector<float> errors_;
  std::vector<int> inliers_;
  PnpRansac pnp_;
  std::vector<char> is_tracked_;
  // Per vertex: the keyframe that last observed it and where (distorted), for re-acquisition.
  std::vector<int32_t> vertex_keyframe_;
  std::vector<cv::Point2f> vertex_keyframe_pixel_;

  WorldToCamera pose_;
  bool have_pose_ = false;
  RelativePose velocity_{Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero()};  // last frame-to-frame motion
  bool have_velocity_ = false;
  std::vector<double> sharpness_history_;
  int64_t last_keyframe_frame_ = -1;
  int64_t bootstrap_frame_ = -1;
  size_t lost_frames_ = 0;
  double view_range_deg_ = 0;
  double coverage_sum_ = 0;
  size_t coverage_frames_ = 0;
  std::array<uint64_t, 2001> error_histogram_{};  // 0.01 px bins, the last one: >= 20 px
};

}  // namespace diminish
