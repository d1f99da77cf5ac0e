// Diminish mode (paper sections 4 and 5): the per-frame loop that makes the objects inside the
// ROIs disappear. Each frame: undistort -> track the camera by synthesis against the previous
// IBR image (or relocalize against the keyframes when there is no pose) -> render the IBR image
// and depth at the new pose with the current colour ratios -> project the ROIs to a blended mask
// -> check that the model still matches the scene around the ROI -> update the colour ratios ->
// composite. The output is the live frame untouched whenever the pose or the model cannot be
// trusted: a misplaced overlay is worse than none.
//
// The output is drawn in the undistorted (pinhole) geometry of the live camera. One thread owns
// a pipeline and the GL context it renders with.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include <opencv2/core.hpp>

#include "algo/core/background_job.h"
#include "algo/core/camera_intrinsics.h"
#include "algo/core/image_frame.h"
#include "algo/diminish/compositor.h"
#include "algo/diminish/photometric_registration.h"
#include "algo/diminish/relocalizer.h"
#include "algo/diminish/synthesis_tracker.h"
#include "algo/diminish/tracking_options.h"
#include "algo/model/textured_model.h"
#include "algo/render/ibr_renderer.h"

namespace diminish {

enum class DiminishState {
  Off,           // diminishing disabled: output = live frame
  Relocalizing,  // no pose yet, or tracking was lost: searching the keyframes; output = live frame
  Tracking,      // pose tracked; the ROIs are diminished
  StaleModel,    // tracked, but the scene around the ROI no longer matches the model; output = live frame
};
const char* toString(DiminishState state);

struct DiminishOptions {
  TrackingOptions tracking;
  PhotometricOptions photometric;
  bool photometric_registration = true;  // section 5; off: the IBR is pasted as captured
  int blur_radius = 8;                   // box blur of the ROI mask (the soft border of 4.2)
  // Tracking by synthesis runs on the IBR image and the live frame shrunk by this factor (1, 2
  // or 4): LK and the corners cost a quarter at 2 (the paper tracked on quarter-size images).
  // 0: the largest factor that leaves at least kMinTrackingWidth pixels across (accuracy falls
  // below that: on the 384-pixel cube, half size lost 2 dB inside the ROI).
  int tracking_downscale = 0;
  static constexpr int kMinTrackingWidth = 320;
  // The IBR image is drawn at the view size divided by this (1 or 2) and scaled back up: a quarter
  // of llvmpipe's fragment work at 2, for a softer fill inside the ROI (docs/diminish.md; the
  // paper read back quarter-size images). 0: 2 from kHalfRenderWidth pixels across, else 1.
  int render_downscale = 0;
  static constexpr int kHalfRenderWidth = 640;
  // The colour ratios of frame t are estimated on a worker thread while frame t+1 is undistorted
  // and tracked (they are drawn from frame t+1 on either way); off: in line, after the composite.
  bool background_photometric = true;
  // Tracking frame t+1 starts from the IBR image drawn for frame t (its corners lifted to 3D, its
  // pyramid: SynthesisTracker::prepareReference). That part needs no live frame, so it runs on a
  // worker thread while frame t's mask, stale check and composite go on, and frame t+1 only
  // tracks; off: in line, right after frame t's mask.
  bool background_tracking_reference = true;
  // Without a pose, the frame is handed to a relocalization on a worker thread and passed
  // through, as is every frame that arrives while it runs; the first frame after it renders the
  // IBR at the pose found (for the frame it saw), still passing through, and the next one tracks
  // from there. A relocalization takes several frame intervals: in line, it holds the frame path
  // and the camera's frames are dropped meanwhile. Off (the default here; the daemon's setting
  // turns it on): in line, in the same frame, so that offline output (run, eval) does not depend
  // on timing. Live video only: it skips the doubtful-track check (a still far from the last).
  bool background_relocalization = false;
  // background_relocalization: when the IBR gives tracking too few corners (a model that covers
  // little of the frame: KITTI-07's street, a tenth of it), frames are tracked from the points
  // the last relocalization matched, each frame from the frame the relocalization saw
  // (SynthesisTracker::prepareFromPoints), until too few of them follow and the next
  // relocalization starts. Without it such a model is never diminished live: every frame fails
  // tracking and starts a relocalization whose pose is one frame late. In line, a relocalization
  // per frame is more accurate than these points (diminish eval, KITTI-07: 12.85 / 14.06 dB
  // against 12.60 / 13.65), and it is used instead.
  bool track_matches_when_sparse = true;
  // A relocalized frame joins the next relocalizations as one more keyframe
  // (Relocalizer::rememberRegisteredFrame): stills far from the model's keyframes chain from the
  // last view found, where the keyframes alone find nothing.
  bool remember_relocalized_frames = true;
  // Stale model: in the ring around the ROI, the fraction of textured pixels whose local
  // correlation with the IBR is lost (RoiCompositor::Residual::structure_change; blind to
  // lighting); above the stale bound for stale_frames frames in a row the model is declared stale,
  // and below it for as many frames it is trusted again. The bound is learned: the median of the
  // first stale_frames frames measured since a (re)start plus stale_margin, kept within
  // [stale_fraction, stale_ceiling] (stale_ceiling while it is being learned). A model coarser
  // than its scene never correlates well (KITTI-07's street, 1659 vertices: 0.6-0.8 on right poses,
  // the ViSP cube 0.1-0.3); a scene changed around the object reads ~0.9.
  double stale_fraction = 0.5;
  double stale_margin = 0.2;  // about the spread of one sequence's own residual (cube 0.05-0.27, KITTI 0.61-0.79)
  double stale_ceiling = 0.85;
  int stale_frames = 10;
  int stale_ring_px = 16;
};

struct DiminishStageTimes {  // milliseconds, this frame
  double undistort = 0, tracking = 0, relocalization = 0, render = 0, mask = 0, composite = 0;
  double photometric = 0;             // on the frame path: the update in line, or handing it to the worker
  double photometric_background = 0;  // the worker's last update (off the frame path), when it runs
  double tracking_reference = 0;      // preparing the tracking reference this frame tracked from (on the worker when background)
  double relocalization_background = 0;  // background_relocalization: the worker's relocalization this frame took the result of
  double total = 0;
};

struct DiminishFrameResult {
  DiminishState state = DiminishState::Relocalizing;
  bool state_changed = false;
  bool diminished = false;  // the output holds the IBR inside the ROI (else it is the live frame)
  bool relocalized = false; // the pose came from the keyframes this frame (background_relocalization:
                            // the pose found for an earlier frame was taken up; this one has none)
  bool relocalization_pending = false;  // background_relocalization: one runs on the worker after this frame
  bool tracked_matches = false;  // tracked from the last relocalization's matches (track_matches_when_sparse), not the IBR
  std::optional<WorldToCamera> pose;
  double focal_scale = 1;  // the live camera's focal length over the calibration's (a zoom: rotation-only models)
  TrackingResult tracking;
  RoiCompositor::Residual residual;
  size_t roi_pixels = 0;
  DiminishStageTimes times;
};

class DiminishPipeline {
 public:
  ~DiminishPipeline();
  // Needs the current GL context of the calling thread (the renderer draws in it). The pipeline
  // keeps `model` (not null) alive. `camera` is the live camera (with its distortion) and must be valid.
  DiminishPipeline(std::shared_ptr<const TexturedModel> model, const CameraIntrinsics& camera,
                   const DiminishOptions& options, const RenderSettings& render);
  DiminishPipeline(const DiminishPipeline&) = delete;
  DiminishPipeline& operator=(const DiminishPipeline&) = delete;

  void setRois(std::vector<Roi> rois);
  const std::vector<Roi>& rois() const { return rois_; }
  // Places an ROI where the user clicked (see placeRoiAtPixelSized), through the depth of the
  // last IBR frame; nullopt when there is no pose or no surface under the pixel.
  std::optional<Roi> placeRoi(cv::Point2f pixel, double radius_px, double height_px) const;
  // An image region drawn on the output (see placeRegionRoi), through the same depth; nullopt
  // when there is no pose or no surface under any of its points.
  std::optional<Roi> placeRegion(const std::vector<cv::Point2f>& outline) const;
  // The scene's up axis: the model's own, else estimated from its dominant plane.
  const std::optional<Eigen::Vector3d>& sceneUp() const { return up_; }

  // One frame in, one frame out (BGR, the undistorted view's size). Allocates nothing once the
  // buffers have their sizes.
  DiminishFrameResult process(const ImageFrame& frame, cv::Mat& output_bgr);
  // Forget the pose (the next frame relocalizes) and the colour ratios.
  void reset();
  // Disabled: process() only undistorts and passes the frame through (diminish off); enabling
  // again starts from a relocalization.
  void setEnabled(bool enabled);
  bool enabled() const { return enabled_; }

  DiminishState state() const { return state_; }
  // Pinhole geometry of the output: the calibration's without distortion, at the zoom tracked
  // (focalScale()).
  const CameraIntrinsics& view() const { return view_; }
  double focalScale() const { return focal_scale_; }
  const cv::Mat& undistorted() const { return live_bgr_; }  // the last live frame, undistorted
  const cv::Mat& mask() const { return compositor_.mask(); }
  const IbrFrame& ibr() const { return ibr_; }
  // Waits for the photometric worker first.
  const std::vector<ColourRatio>& colourRatios() {
    finishPhotometric();
    return photometric_.ratios();
  }
  IbrRenderer& renderer() { return renderer_; }
  // background_relocalization: returns once no relocalization runs on the worker (tests, and
  // before anything the worker reads changes).
  void waitRelocalization();

 private:
  // Tracks this frame from the reference prepared after the last render.
  bool track(TrackingResult& result);
  void renderAt(const WorldToCamera& pose);
  // The next frame's tracking reference from the IBR just drawn and the ROI mask at its pose:
  // started on the reference worker (background_tracking_reference), else made in line.
  void startTrackingReference();
  void prepareTrackingReference();  // the work itself
  // No pose for this frame: relocalizing from the next one.
  void losePose();
  // background_relocalization, on a frame without a pose: takes up a finished relocalization's
  // pose (the IBR drawn there, the next frame's tracking reference), else starts one with this
  // frame unless one runs. The frame passes through either way.
  void relocalizeInBackground(DiminishFrameResult& result);
  void waitTrackingReference();     // before anything writes what it reads
  // The photometric worker (background_photometric): start() hands it this frame's images,
  // finish() waits for it and gives the renderer the new ratios; in line without a worker.
  void startPhotometric();
  void finishPhotometric();
  // A zoom was tracked: view_, track_view_ and render_view_ at `focal_scale` of the calibration's
  // focal length. Only between tracking and startTrackingReference (the reference worker reads them).
  void setFocalScale(double focal_scale);
  class PhotometricWorker;  // its thread and buffers, in the .cpp

  std::shared_ptr<const TexturedModel> model_;
  DiminishOptions options_;
  CameraIntrinsics camera_, calibrated_view_, view_;  // view_: calibrated_view_ zoomed by focal_scale_
  double focal_scale_ = 1;
  ImageUndistorter undistorter_;
  IbrRenderer renderer_;
  SynthesisTracker tracker_;
  // track_matches_when_sparse: its reference is the frame the last relocalization saw and its
  // matches, prepared on the frame thread when the pose is taken up (matches_ready_).
  SynthesisTracker match_tracker_;
  bool matches_ready_ = false;
  std::vector<cv::Point2f> match_pixels_;  // at the tracking scale (reserved)
  std::vector<cv::Point3f> match_points_;
  // After a relocalization's pose is taken up: its matches in `frame` (seen through `view`)
  // become match_tracker_'s reference.
  void prepareMatchReference(const cv::Mat& frame, const CameraIntrinsics& view);
  Relocalizer relocalizer_;
  RoiCompositor compositor_;
  PhotometricRegistration photometric_;
  std::optional<Eigen::Vector3d> up_;
  std::vector<Roi> rois_;

  DiminishState state_ = DiminishState::Relocalizing;
  bool have_pose_ = false;
  WorldToCamera pose_;
  IbrFrame ibr_;
  cv::Mat previous_exclude_;  // the ROI mask at the pose the IBR was drawn at
  cv::Mat undistorted_, live_bgr_, live_grey_;
  cv::Mat track_colour_, track_depth_, track_exclude_;  // the IBR and ROI mask at the tracking scale, when resized
  CameraIntrinsics track_view_, render_view_;
  IbrFrame ibr_small_;  // render_downscale > 1: what the renderer drew

  int stale_run_ = 0, fresh_run_ = 0;
  std::vector<double> stale_samples_;  // the first stale_frames residuals since a (re)start (reserved)
  double stale_bound_ = 0;             // learned from them (stale_ceiling until they are in)
  void restartStaleCheck();
  bool enabled_ = true;
  // Last: stopped before what they use goes.
  std::unique_ptr<BackgroundJob> reference_job_;
  // background_relocalization: the frame it works on, what it found, whether a result waits.
  cv::Mat relocalization_grey_;
  CameraIntrinsics relocalization_view_;  // view_ when it started (view_ may change meanwhile)
  TrackingResult relocalization_found_;
  double relocalization_ms_ = 0;
  bool relocalization_started_ = false;
  std::unique_ptr<BackgroundJob> relocalization_job_;
  std::unique_ptr<PhotometricWorker> worker_;
};

}  // namespace diminish
