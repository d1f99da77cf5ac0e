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
#include <optional>
#include <vector>

#include <opencv2/core.hpp>

#include "core/camera_intrinsics.h"
#include "core/image_frame.h"
#include "diminish/compositor.h"
#include "diminish/photometric_registration.h"
#include "diminish/relocalizer.h"
#include "diminish/synthesis_tracker.h"
#include "diminish/tracking_options.h"
#include "model/textured_model.h"
#include "render/ibr_renderer.h"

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
  // Stale model: in the ring around the ROI, the fraction of textured pixels whose local
  // correlation with the IBR is lost (RoiCompositor::Residual::structure_change; blind to
  // lighting); above stale_fraction for stale_frames frames in a row the model is declared stale,
  // and below it for as many frames it is trusted again.
  double stale_fraction = 0.5;
  int stale_frames = 10;
  int stale_ring_px = 16;
};

struct DiminishStageTimes {  // milliseconds, this frame
  double undistort = 0, tracking = 0, relocalization = 0, render = 0, mask = 0, photometric = 0, composite = 0,
         total = 0;
};

struct DiminishFrameResult {
  DiminishState state = DiminishState::Relocalizing;
  bool state_changed = false;
  bool diminished = false;  // the output holds the IBR inside the ROI (else it is the live frame)
  bool relocalized = false; // the pose came from the keyframes this frame
  std::optional<WorldToCamera> pose;
  TrackingResult tracking;
  RoiCompositor::Residual residual;
  size_t roi_pixels = 0;
  DiminishStageTimes times;
};

class DiminishPipeline {
 public:
  // Needs the current GL context of the calling thread (the renderer draws in it). `model` must
  // outlive the pipeline. `camera` is the live camera (with its distortion) and must be valid.
  DiminishPipeline(const TexturedModel& model, const CameraIntrinsics& camera, const DiminishOptions& options,
                   const RenderSettings& render);

  void setRois(std::vector<CylinderRoi> rois);
  const std::vector<CylinderRoi>& rois() const { return rois_; }
  // Places an ROI where the user clicked (see placeRoiAtPixelSized), through the depth of the
  // last IBR frame; nullopt when there is no pose or no surface under the pixel.
  std::optional<CylinderRoi> placeRoi(cv::Point2f pixel, double radius_px, double height_px) const;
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
  const CameraIntrinsics& view() const { return view_; }  // pinhole geometry of the output
  const cv::Mat& undistorted() const { return live_bgr_; }  // the last live frame, undistorted
  const cv::Mat& mask() const { return compositor_.mask(); }
  const IbrFrame& ibr() const { return ibr_; }
  const std::vector<ColourRatio>& colourRatios() const { return photometric_.ratios(); }
  IbrRenderer& renderer() { return renderer_; }
  const Relocalizer& relocalizer() const { return relocalizer_; }

 private:
  bool trackFrom(const IbrFrame& reference, TrackingResult& result);
  void renderAt(const WorldToCamera& pose);

  const TexturedModel& model_;
  DiminishOptions options_;
  CameraIntrinsics camera_, view_;
  ImageUndistorter undistorter_;
  IbrRenderer renderer_;
  SynthesisTracker tracker_;
  Relocalizer relocalizer_;
  RoiCompositor compositor_;
  PhotometricRegistration photometric_;
  std::optional<Eigen::Vector3d> up_;
  std::vector<CylinderRoi> rois_;

  DiminishState state_ = DiminishState::Relocalizing;
  bool have_pose_ = false;
  WorldToCamera pose_;
  IbrFrame ibr_;
  cv::Mat previous_exclude_;  // the ROI mask at the pose the IBR was drawn at
  cv::Mat undistorted_, live_bgr_, live_grey_;
  int stale_run_ = 0, fresh_run_ = 0;
  bool enabled_ = true;
};

}  // namespace diminish
