#include "algo/diminish/diminish_pipeline.h"

#include <atomic>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <utility>

#include <opencv2/imgproc.hpp>

#include "algo/core/allocator_tuning.h"
#include "algo/core/background_job.h"
#include "algo/core/stage_clock.h"
#include "algo/diminish/roi.h"
#include "algo/diminish/scene_up.h"

namespace diminish {

const char* toString(DiminishState state) {
  switch (state) {
    case DiminishState::Off: return "off";
    case DiminishState::Relocalizing: return "relocalizing";
    case DiminishState::Tracking: return "tracking";
    case DiminishState::StaleModel: return "stale-model";
  }
  return "?";
}

namespace {

using Clock = std::chrono::steady_clock;

CameraIntrinsics checkedCamera(const CameraIntrinsics& camera) {
  const std::string why = camera.validationError();
  if (!why.empty()) throw std::invalid_argument("diminish: camera intrinsics are invalid: " + why);
  return camera;
}

RenderSettings checkedRender(RenderSettings render) {
  // The IBR image is composited over the live frame pixel for pixel.
  if (render.readback_downscale != 1)
    throw std::invalid_argument("diminish: the renderer must read back at full size (readback_downscale 1)");
  // The pose of frame t is needed before frame t is drawn: a read-back that lags a frame cannot be used.
  if (render.readback_pbo) throw std::invalid_argument("diminish: the renderer must not lag a frame (readback_pbo off)");
  return render;
}

const TexturedModel& checkedModel(const std::shared_ptr<const TexturedModel>& model) {
  if (!model) throw std::invalid_argument("diminish: no model");
  return *model;
}

}  // namespace

// Estimates the colour ratios of one frame on its own thread while the loop goes on. start()
// copies the images in (the loop keeps its own buffers); finish() waits until it is idle. The
// registration is the worker's between the two: never both threads on the same buffers.
class DiminishPipeline::PhotometricWorker {
 public:
  explicit PhotometricWorker(PhotometricRegistration& registration)
      : registration_(registration), job_([this] { update(); }) {}

  // Only while idle (after finish()).
  void start(const cv::Mat& live, const IbrFrame& ibr, const cv::Mat& mask, const WorldToCamera& pose,
             const CameraIntrinsics& view) {
    view_ = view;
    live.copyTo(live_);
    ibr.colour.copyTo(ibr_);
    ibr.depth.copyTo(depth_);
    mask.copyTo(mask_);
    pose_ = pose;
    job_.start();
  }
  // Waits until idle; true when an update finished since the last call.
  bool finish() {
    job_.wait();
    return std::exchange(ratios_new_, false);
  }
  // The last finished update's time (does not wait).
  double lastUpdateMs() const { return update_ms_.load(std::memory_order_relaxed); }

 private:
  void update() {
    const Clock::time_point begin = Clock::now();
    registration_.update(live_, ibr_, depth_, mask_, pose_, view_);
    update_ms_.store(std::chrono::duration<double, std::milli>(Clock::now() - begin).count(), std::memory_order_relaxed);
    ratios_new_ = true;
  }

  PhotometricRegistration& registration_;
  CameraIntrinsics view_;
  // Its inputs (copies: the loop goes on with its own buffers).
  cv::Mat live_, ibr_, depth_, mask_;
  WorldToCamera pose_;
  std::atomic<double> update_ms_{0};
  bool ratios_new_ = false;  // read after finish() only
  BackgroundJob job_;  // last: stopped before what it uses goes
};

DiminishPipeline::DiminishPipeline(std::shared_ptr<const TexturedModel> model, const CameraIntrinsics& camera,
                                   const DiminishOptions& options, const RenderSettings& render)
    : model_(std::move(model)),
      options_(options),
      camera_(checkedCamera(camera)),
      calibrated_view_(camera_.withoutDistortion()),
      view_(calibrated_view_),
      undistorter_(camera_),
      tracker_(options.tracking),
      match_tracker_(options.tracking),
      relocalizer_(options.tracking),
      photometric_(options.photometric) {
  const TexturedModel& m = checkedModel(model_);
  if (m.keyframes.empty() || m.triangles.empty())
    throw std::invalid_argument("diminish: the model has no keyframes or no mesh");
  renderer_.setModel(m);
  renderer_.setSettings(checkedRender(render));
  relocalizer_.build(m);
  photometric_.setModel(m);
  compositor_.setBlurRadius(options.blur_radius);
  up_ = m.scene_up ? m.scene_up : estimateSceneUp(m);
  // A still or pan-tilt camera's model: every keyframe shares one centre, and so does the live
  // camera; it is tracked as a rotation about it.
  // A pan-tilt camera may zoom as well (a pan-tilt-zoom head): the zoom is tracked with the
  // rotation. A still camera's is not: the zoom fitted to the noise of the still ViSP cube cost its
  // ellipse 0.66 dB, and a still camera whose lens was turned needs a new capture anyway.
  for (SynthesisTracker* t : {&tracker_, &match_tracker_}) {
    if (m.metadata.camera_motion != "parallax") t->setFixedCentre(m.keyframes.front().pose.cameraCentre());
    t->setFitZoom(m.metadata.camera_motion == "rotation");
  }
  match_pixels_.reserve(size_t(std::max(options.tracking.sift_features, options.tracking.max_corners)) * 2);
  match_points_.reserve(match_pixels_.capacity());
  int f = options.tracking_downscale;
  if (f == 0) {
    f = 1;
    while (f < 4 && view_.width / (2 * f) >= DiminishOptions::kMinTrackingWidth && view_.width % (2 * f) == 0 &&
           view_.height % (2 * f) == 0)
      f *= 2;
  }
  if (f != 1 && f != 2 && f != 4) throw std::invalid_argument("diminish: tracking_downscale must be 0 (auto), 1, 2 or 4");
  options_.tracking_downscale = f;
  if (view_.width % f || view_.height % f)
    throw std::invalid_argument("diminish: the image size must be divisible by tracking_downscale");
  int r = options.render_downscale;
  if (r == 0) r = view_.width >= DiminishOptions::kHalfRenderWidth && view_.width % 2 == 0 && view_.height % 2 == 0 ? 2 : 1;
  if (r != 1 && r != 2) throw std::invalid_argument("diminish: render_downscale must be 0 (auto), 1 or 2");
  options_.render_downscale = r;
  if (view_.width % r || view_.height % r) throw std::invalid_argument("diminish: the image size must be divisible by render_downscale");
  setFocalScale(1);  // the tracking and render views
  if (options.background_photometric) worker_ = std::make_unique<PhotometricWorker>(photometric_);
  if (options.background_tracking_reference)
    reference_job_ = std::make_unique<BackgroundJob>([this] { prepareTrackingReference(); });
  if (options.background_relocalization) {
    relocalization_grey_.create(view_.height, view_.width, CV_8UC1);
    relocalization_job_ = std::make_unique<BackgroundJob>([this] {
      const Clock::time_point begin = Clock::now();
      relocalization_found_ = relocalizer_.relocalize(relocalization_grey_, relocalization_view_, cv::Mat());
      relocalization_ms_ = std::chrono::duration<double, std::milli>(Clock::now() - begin).count();
      // SIFT's pyramid was freed into the heap, which keeps freed blocks (allocator_tuning.h):
      // its pages go back here, off the frame path, so that a long-running daemon's RSS is its
      // live memory whenever it tracks (the next relocalization faults the pyramid in again).
      returnFreedHeapToSystem();
    });
  }
  stale_samples_.reserve(size_t(std::max(1, options_.stale_frames)));
  restartStaleCheck();
}

void DiminishPipeline::restartStaleCheck() {
  stale_run_ = fresh_run_ = 0;
  stale_samples_.clear();
  stale_bound_ = options_.stale_ceiling;
}

DiminishPipeline::~DiminishPipeline() = default;  // the workers, declared last, stop first

void DiminishPipeline::startPhotometric() {
  if (!worker_) {
    photometric_.update(live_bgr_, ibr_.colour, ibr_.depth, compositor_.mask(), pose_, view_);
    renderer_.setColourRatios(photometric_.ratios());
    return;
  }
  // The worker is idle here (finishPhotometric ran before this frame's render).
  worker_->start(live_bgr_, ibr_, compositor_.mask(), pose_, view_);
}

void DiminishPipeline::setFocalScale(double focal_scale) {
  focal_scale_ = focal_scale;
  view_ = calibrated_view_.zoomed(focal_scale);
  const int f = options_.tracking_downscale, r = options_.render_downscale;
  track_view_ = f == 1 ? view_ : view_.resized(view_.width / f, view_.height / f);
  render_view_ = r == 1 ? view_ : view_.resized(view_.width / r, view_.height / r);
}

void DiminishPipeline::finishPhotometric() {
  if (worker_ && worker_->finish()) renderer_.setColourRatios(photometric_.ratios());
}

void DiminishPipeline::setRois(std::vector<Roi> rois) {
  for (const Roi& roi : rois) {
    const std::string why = roiValidationError(roi);
    if (!why.empty()) throw std::invalid_argument("diminish: bad ROI: " + why);
  }
  rois_ = std::move(rois);
  restartStaleCheck();  // another ring around another object
}

std::optional<Roi> DiminishPipeline::placeRoi(cv::Point2f pixel, double radius_px, double height_px) const {
  if (!ibr_.valid() || !up_ || state_ == DiminishState::Relocalizing) return std::nullopt;
  return placeRoiAtPixelSized(pixel, radius_px, height_px, ibr_.depth, ibr_.intrinsics, ibr_.pose, *up_);
}

std::optional<Roi> DiminishPipeline::placeRegion(const std::vector<cv::Point2f>& outline) const {
  if (!ibr_.valid() || state_ == DiminishState::Relocalizing) return std::nullopt;
  return placeRegionRoi(outline, ibr_.depth, ibr_.intrinsics, ibr_.pose);
}

void DiminishPipeline::waitRelocalization() {
  if (relocalization_job_) relocalization_job_->wait();
}

void DiminishPipeline::reset() {
  finishPhotometric();
  waitTrackingReference();
  waitRelocalization();
  relocalization_started_ = false;  // what it finds is for a pose forgotten now
  have_pose_ = false;
  matches_ready_ = false;
  state_ = enabled_ ? DiminishState::Relocalizing : DiminishState::Off;
  ibr_.frame = -1;
  restartStaleCheck();
  relocalizer_.forgetRegisteredFrame();
  photometric_.reset();
  renderer_.setColourRatios(photometric_.ratios());
}

void DiminishPipeline::setEnabled(bool enabled) {
  if (enabled == enabled_) return;
  waitTrackingReference();
  waitRelocalization();
  relocalization_started_ = false;
  enabled_ = enabled;
  have_pose_ = false;
  matches_ready_ = false;
  ibr_.frame = -1;
  restartStaleCheck();
  relocalizer_.forgetRegisteredFrame();
  state_ = enabled ? DiminishState::Relocalizing : DiminishState::Off;
}

void DiminishPipeline::renderAt(const WorldToCamera& pose) {
  finishPhotometric();  // the last frame's ratios are drawn with this one; ibr_ is ours again
  waitTrackingReference();
  if (options_.render_downscale == 1) {
    renderer_.render(pose, view_, ibr_);
    return;
  }
  renderer_.render(pose, render_view_, ibr_small_);
  const cv::Size size(view_.width, view_.height);
  cv::resize(ibr_small_.colour, ibr_.colour, size, 0, 0, cv::INTER_LINEAR);
  cv::resize(ibr_small_.depth, ibr_.depth, size, 0, 0, cv::INTER_NEAREST);  // never a depth between two surfaces
  ibr_.frame = ibr_small_.frame;
  ibr_.pose = ibr_small_.pose;
  ibr_.intrinsics = view_;
}

void DiminishPipeline::prepareTrackingReference() {
  // From what the renderer drew when that is already at the tracking scale or closer to it than
  // the upscaled image (render_downscale 2 and tracking at half size: the same image, no resize).
  const bool from_small = options_.render_downscale > 1 && options_.tracking_downscale >= options_.render_downscale;
  const IbrFrame& drawn = from_small ? ibr_small_ : ibr_;
  const cv::Size size(track_view_.width, track_view_.height);
  const cv::Mat* colour = &drawn.colour;
  const cv::Mat* depth = &drawn.depth;
  if (drawn.colour.size() != size) {
    cv::resize(drawn.colour, track_colour_, size, 0, 0, cv::INTER_AREA);
    cv::resize(drawn.depth, track_depth_, size, 0, 0, cv::INTER_NEAREST);  // never a depth between two surfaces
    colour = &track_colour_;
    depth = &track_depth_;
  }
  const cv::Mat* exclude = &previous_exclude_;
  if (!previous_exclude_.empty() && previous_exclude_.size() != size) {
    cv::resize(previous_exclude_, track_exclude_, size, 0, 0, cv::INTER_AREA);  // any ROI pixel excludes
    exclude = &track_exclude_;
  }
  tracker_.prepareReference(*colour, *depth, track_view_, drawn.pose, *exclude);
}

void DiminishPipeline::startTrackingReference() {
  if (reference_job_)
    reference_job_->start();
  else
    prepareTrackingReference();
}

void DiminishPipeline::waitTrackingReference() {
  if (reference_job_) reference_job_->wait();
}

void DiminishPipeline::prepareMatchReference(const cv::Mat& frame, const CameraIntrinsics& view) {
  matches_ready_ = false;
  if (!options_.track_matches_when_sparse) return;
  // The relocalizer's matches that agree with its pose as closely as its close solve asks
  // (relocalization_final_px: within tracking's 3 px gate, the loose ones made LK's poses drift,
  // 0.55 degrees in 11 KITTI frames against 0.3), moved to the tracking scale (OpenCV's pixel
  // centres).
  relocalizer_.matchesAt(pose_, view, options_.tracking.relocalization_final_px, match_pixels_, match_points_);
  // At most as many as tracking by synthesis takes corners (LK's cost is per point), every n-th
  // so that they stay spread over the frame.
  const size_t wanted = size_t(std::max(options_.tracking.max_corners, options_.tracking.min_inliers));
  const size_t stride = (match_points_.size() + wanted - 1) / std::max<size_t>(1, wanted);
  size_t kept = 0;
  const float f = float(options_.tracking_downscale);
  for (size_t i = 0; stride > 0 && i < match_points_.size(); i += stride, ++kept) {
    const cv::Point2f& p = match_pixels_[i];
    match_pixels_[kept] = cv::Point2f((p.x + 0.5f) / f - 0.5f, (p.y + 0.5f) / f - 0.5f);
    match_points_[kept] = match_points_[i];
  }
  match_pixels_.resize(kept);
  match_points_.resize(kept);
  if (int(match_points_.size()) < options_.tracking.min_inliers) return;
  match_tracker_.prepareFromPoints(frame, cv::Size(track_view_.width, track_view_.height), pose_, match_pixels_, match_points_);
  matches_ready_ = true;
}

bool DiminishPipeline::track(TrackingResult& result) {
  waitTrackingReference();
  result = tracker_.trackPrepared(live_grey_, view_);
  return result.ok;
}

void DiminishPipeline::losePose() {
  have_pose_ = false;
  matches_ready_ = false;
  state_ = DiminishState::Relocalizing;
  stale_run_ = fresh_run_ = 0;  // the stale-model check starts over with the next pose
}

void DiminishPipeline::relocalizeInBackground(DiminishFrameResult& result) {
  if (relocalization_job_->running()) {
    result.relocalization_pending = true;
    return;
  }
  if (std::exchange(relocalization_started_, false)) {
    result.times.relocalization_background = relocalization_ms_;
    result.tracking = relocalization_found_;
    if (relocalization_found_.ok) {
      // The pose found is that of the frame the worker saw, not this one: the IBR is drawn there
      // (its keyframes made resident first, as in line) and the next frame tracks from it.
      pose_ = relocalization_found_.pose;
      renderer_.prefetch(pose_, view_);
      renderAt(pose_);
      compositor_.buildMask(rois_, pose_, view_);
      compositor_.mask().copyTo(previous_exclude_);
      startTrackingReference();
      // The worker is idle: the relocalizer is ours.
      prepareMatchReference(relocalization_grey_, relocalization_view_);
      if (options_.remember_relocalized_frames)
        relocalizer_.rememberRegisteredFrame(ibr_.pose, ibr_.depth, ibr_.intrinsics, compositor_.mask());
      have_pose_ = true;
      result.relocalized = true;
      return;
    }
  }
  live_grey_.copyTo(relocalization_grey_);  // allocated at construction: the same size
  relocalization_view_ = view_;
  relocalization_job_->start();
  relocalization_started_ = true;
  result.relocalization_pending = true;
}

DiminishFrameResult DiminishPipeline::process(const ImageFrame& frame, cv::Mat& output_bgr) {
  DiminishFrameResult result;
  const DiminishState before = state_;
  const Clock::time_point start = Clock::now();
  Clock::time_point mark = start;

  if (frame.image.cols != camera_.width || frame.image.rows != camera_.height)
    throw std::invalid_argument("diminish: a " + std::to_string(frame.image.cols) + "x" + std::to_string(frame.image.rows) +
                                " frame from a camera calibrated at " + std::to_string(camera_.width) + "x" +
                                std::to_string(camera_.height));
  if (frame.image.type() != CV_8UC1 && frame.image.type() != CV_8UC3)
    throw std::invalid_argument("diminish: frames must be 8-bit grey or BGR");
  // Undistort into the pinhole view, then the BGR and grey images the stages use.
  const cv::Mat* undistorted = &frame.image;
  if (camera_.hasDistortion()) {
    undistorter_.undistort(frame.image, undistorted_);
    undistorted = &undistorted_;
  }
  if (undistorted->channels() == 1) {
    cv::cvtColor(*undistorted, live_bgr_, cv::COLOR_GRAY2BGR);
    undistorted->copyTo(live_grey_);
  } else {
    undistorted->copyTo(live_bgr_);
    cv::cvtColor(*undistorted, live_grey_, cv::COLOR_BGR2GRAY);
  }
  result.times.undistort = msSince(mark);
  // The frame goes out as it came (undistorted): diminishing is off, or the frame has no pose.
  const auto pass_through = [&]() -> DiminishFrameResult& {
    live_bgr_.copyTo(output_bgr);
    result.state = state_;
    result.state_changed = state_ != before;
    result.times.total = std::chrono::duration<double, std::milli>(Clock::now() - start).count();
    return result;
  };
  if (!enabled_) return pass_through();

  // Geometric registration (4.1): track by synthesis from the last IBR image, else relocalize.
  bool tracked = have_pose_ && ibr_.valid() && track(result.tracking);
  // Live, too few corners in the IBR (it covers little of the frame): the points the last
  // relocalization matched, tracked from the frame it saw (track_matches_when_sparse).
  if (!tracked && have_pose_ && matches_ready_ && result.tracking.corners < options_.tracking.min_inliers) {
    const TrackingResult by_matches = match_tracker_.trackPrepared(live_grey_, view_);
    if (by_matches.ok) {
      result.tracking = by_matches;
      result.tracked_matches = tracked = true;
    }
  }
  matches_ready_ = false;  // one frame per reference
  result.times.tracking = msSince(mark);
  if (have_pose_ && ibr_.valid()) result.times.tracking_reference = tracker_.lastTimes().reference_ms;
  if (!tracked && relocalization_job_) {
    losePose();
    relocalizeInBackground(result);
    result.times.relocalization = msSince(mark);
    return pass_through();
  }
  // A track that only just passes the gate after a large jump (a still far from the last one)
  // may have latched onto the wrong place: on dino one was 4.3 deg off with 32 of 39 corners. Such
  // a frame is relocalized as well, and a relocalized pose wins. Video moves too little between
  // frames for this to cost anything there.
  const bool doubtful = tracked && !relocalization_job_ && result.tracking.inliers < options_.tracking.confident_inliers &&
                        rotationAngleBetween(result.tracking.pose.rotation, pose_.rotation) * 180 / M_PI >
                            options_.tracking.confident_motion_deg;
  if (!tracked || doubtful) {
    const TrackingResult found = relocalizer_.relocalize(live_grey_, view_, cv::Mat());
    if (found.ok || !tracked) result.tracking = found;
    if (found.ok) {
      // The relocalizer's pose is final: it was refined on its own inliers after a guided search
      // over the model's points. Refining it again by synthesis against the IBR drawn there made
      // it worse (bench reloc: templeRing 18 of 18 right before, 12 with 5 wrong after; KITTI-07
      // 12 of 12 before, none after; docs/diminish.md). The keyframes this pose needs are made
      // resident first: a relocalization may wait, a tracked frame never does.
      renderer_.prefetch(result.tracking.pose, view_);
      tracked = true;
      result.relocalized = true;
      result.tracked_matches = false;
    }
    result.times.relocalization = msSince(mark);
  }
  if (!tracked) {
    losePose();
    return pass_through();
  }
  have_pose_ = true;
  pose_ = result.tracking.pose;
  result.pose = pose_;
  // The tracker measured the zoom against the focal length it was given (the last frame's).
  // (A relocalized pose fits no zoom: its focal_scale is 1.)
  if (result.tracking.focal_scale != 1) setFocalScale(focal_scale_ * result.tracking.focal_scale);
  result.focal_scale = focal_scale_;

  renderAt(pose_);
  result.times.render = msSince(mark);

  compositor_.buildMask(rois_, pose_, view_);
  compositor_.mask().copyTo(previous_exclude_);
  startTrackingReference();  // for the next frame; it reads ibr_ and previous_exclude_, as the rest of this frame does
  if (result.tracked_matches) matches_ready_ = match_tracker_.rearm(pose_);  // the same points for the next frame
  // A relocalized frame joins the next relocalizations as one more keyframe (stills: the next
  // view is one step from it and may be several from the model's keyframes), at the model's depth
  // drawn at its pose, without the features on the object.
  if (result.relocalized && options_.remember_relocalized_frames && ibr_.pose.rotation == pose_.rotation &&
      ibr_.pose.translation == pose_.translation)  // the depth was drawn for this frame's pose
    relocalizer_.rememberRegisteredFrame(ibr_.pose, ibr_.depth, ibr_.intrinsics, compositor_.mask());
  result.roi_pixels = size_t(cv::countNonZero(compositor_.mask()));
  result.times.mask = msSince(mark);

  // Stale model: the background around the ROI no longer looks like the model.
  if (!compositor_.empty()) {
    result.residual = compositor_.surroundResidual(live_bgr_, ibr_.colour, options_.stale_ring_px);
    const bool measured = result.residual.textured > 0;
    const size_t wanted = size_t(std::max(1, options_.stale_frames));  // reserved at construction
    if (measured && state_ != DiminishState::StaleModel && stale_samples_.size() < wanted) {
      stale_samples_.push_back(result.residual.structure_change);
      if (stale_samples_.size() == wanted) {
        auto middle = stale_samples_.begin() + std::ptrdiff_t(stale_samples_.size() / 2);
        std::nth_element(stale_samples_.begin(), middle, stale_samples_.end());
        stale_bound_ = std::clamp(*middle + options_.stale_margin, options_.stale_fraction,
                                  std::max(options_.stale_fraction, options_.stale_ceiling));
      }
    }
    const bool mismatch = measured && result.residual.structure_change > stale_bound_;
    stale_run_ = mismatch ? stale_run_ + 1 : 0;
    fresh_run_ = mismatch ? 0 : fresh_run_ + 1;
  }
  if (state_ != DiminishState::StaleModel && stale_run_ >= options_.stale_frames) state_ = DiminishState::StaleModel;
  else if (state_ == DiminishState::StaleModel && fresh_run_ >= options_.stale_frames) state_ = DiminishState::Tracking;
  else if (state_ == DiminishState::Relocalizing) state_ = DiminishState::Tracking;

  // Photometric registration (5): the ratios measured now are drawn with the next frame. A
  // stale model is not measured: its differences are not lighting.
  result.diminished = state_ == DiminishState::Tracking && !compositor_.empty();
  if (result.diminished)
    compositor_.composite(live_bgr_, ibr_.colour, output_bgr);
  else
    live_bgr_.copyTo(output_bgr);
  result.times.composite = msSince(mark);

  if (options_.photometric_registration && state_ == DiminishState::Tracking) startPhotometric();
  result.times.photometric = msSince(mark);  // in the background: handing the images over
  if (worker_) result.times.photometric_background = worker_->lastUpdateMs();
  result.times.total = std::chrono::duration<double, std::milli>(Clock::now() - start).count();
  result.state = state_;
  result.state_changed = state_ != before;
  return result;
}

}  // namespace diminish
