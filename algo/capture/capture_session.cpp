#include "algo/capture/capture_session.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>
#include <sstream>
#include <stdexcept>

#include <opencv2/imgproc.hpp>

#include "algo/capture/two_view_geometry.h"
#include "algo/core/numbers.h"
#include "algo/core/stage_clock.h"

namespace diminish {

namespace {

constexpr double kDegree = M_PI / 180.0;
constexpr size_t kCachedKeyframePyramids = 4;
constexpr double kReacquireRadiusPx = 6.0;  // how far LK may settle from the predicted position
constexpr size_t kSharpnessWindow = 10;     // frames the sharpness of a keyframe is judged against

double axisAngleDeg(const WorldToCamera& a, const WorldToCamera& b) {
  return std::acos(std::clamp(a.opticalAxis().dot(b.opticalAxis()), -1.0, 1.0)) / kDegree;
}

// ", zoomed 1.00-1.30x" when the keyframes' focal lengths differ, else nothing.
std::string zoomWords(const RotationSweepTracker& sweep) {
  if (sweep.zoomRange() < 1.01) return "";
  const auto [lowest, highest] = sweep.focalScaleRange();
  return ", zoomed " + fixed(lowest, 2) + "-" + fixed(highest, 2) + "x";
}

// Tracking the model points (and map growth's candidates): a 17 px window instead of the
// bootstrap's 21 and a backward check without coarse levels (it starts where the track began):
// LK 4.5-6.6 -> 2.3-2.6 ms a frame on the synthetic 640x480 capture (docs/capture.md).
CaptureOptions trackingLkOptions(CaptureOptions options) {
  options.lk_window_px = options.tracking_lk_window_px;
  options.lk_backward_levels = 1;
  return options;
}

BundleOptions localBundleOptions(const CaptureOptions& options) {
  BundleOptions local;
  local.window_keyframes = options.local_ba_keyframes;
  local.max_iterations = 10;
  local.huber_px = options.ba_huber_px;
  local.threads = 1;
  return local;
}

}  // namespace

const char* toString(CaptureState state) {
  switch (state) {
    case CaptureState::Bootstrapping: return "bootstrapping";
    case CaptureState::Tracking: return "tracking";
    case CaptureState::Lost: return "lost";
  }
  return "?";
}

CaptureSession::CaptureSession(const CameraIntrinsics& intrinsics, const CaptureOptions& options, KeyframeSink sink)
    : intrinsics_(intrinsics),
      ideal_(intrinsics.withoutDistortion()),
      k_(intrinsics.cameraMatrix()),
      options_(options),
      sink_(std::move(sink)),
      culling_(MeshCulling::from(options, intrinsics)),
      bootstrapper_(intrinsics, options),
      still_(options),
      rotation_(intrinsics, options),
      tracker_(trackingLkOptions(options)),
      growth_(intrinsics, options),
      local_ba_(localBundleOptions(options)) {
  model_.metadata.scale_convention = "median-depth";
  model_.metadata.calibration = intrinsics;
}

double CaptureSession::medianErrorAllFrames() const {
  const uint64_t total = std::accumulate(error_histogram_.begin(), error_histogram_.end(), uint64_t(0));
  if (total == 0) return 0;
  uint64_t seen = 0;
  for (size_t i = 0; i < error_histogram_.size(); ++i) {
    seen += error_histogram_[i];
    if (2 * seen >= total) return (double(i) + 0.5) * 0.01;
  }
  return 20.0;
}

void CaptureSession::fillCounts(CaptureProgress& p) {
  p.state = state_;
  p.keyframes = model_.keyframes.size();
  p.vertices = model_.vertices.size();
  p.triangles = model_.triangles.size();
  if (state_ != CaptureState::Bootstrapping) p.tracked_points = track_vertex_.size();
  p.candidates = growth_.candidates();
  p.view_range_deg = view_range_deg_;
  if (have_pose_ && state_ == CaptureState::Tracking) {
    auto clock = std::chrono::steady_clock::now();
    p.pose = pose_;
    p.coverage = meshCoverage(model_.triangles, model_.vertices, pose_, ideal_, coverage_mask_, 4);
    coverage_sum_ += p.coverage;
    ++coverage_frames_;
    p.stage_ms.coverage = msSince(clock);
  }
}

CaptureProgress CaptureSession::feed(const ImageFrame& frame) {
  const auto start = std::chrono::steady_clock::now();
  auto clock = start;
  CaptureProgress progress;
  progress.frame_index = frame.source_index >= 0 ? frame.source_index : int64_t(frame.sequence);
  if (frame.image.empty() || frame.image.cols != intrinsics_.width || frame.image.rows != intrinsics_.height) {
    progress.message = "frame " + std::to_string(progress.frame_index) + " is " + std::to_string(frame.image.cols) +
                       "x" + std::to_string(frame.image.rows) + " but the intrinsics are for " +
                       std::to_string(intrinsics_.width) + "x" + std::to_string(intrinsics_.height) + "; skipped";
    fillCounts(progress);
    return progress;
  }
  const CaptureState before = state_;
  const cv::Mat& grey = greyOf(frame.image, grey_buffer_);
  const int previous = current_;
  current_ = 1 - current_;
  pyramids_[current_].build(grey, options_);
  progress.stage_ms.pyramid = msSince(clock);

  if (state_ == CaptureState::Bootstrapping) {
    still_.feed(frame.image, grey, pyramids_[current_], pyramids_[previous], frame.timestamp_ns);
    rotation_.feed(frame.image, grey, pyramids_[current_], pyramids_[previous], frame.timestamp_ns);
    const BootstrapUpdate update = bootstrapper_.feed(frame.image, grey, pyramids_[current_], pyramids_[previous],
                                                      progress.frame_index, frame.timestamp_ns);
    progress.message = update.message;
    progress.tracked_points = update.tracks;
    if (update.status == BootstrapStatus::Succeeded) {
      initialiseModel(bootstrapper_.result());
      state_ = CaptureState::Tracking;
      bootstrap_frame_ = progress.frame_index;
    } else if (rotation_.isSweep()) {
      progress.camera_motion = "rotation";
      progress.message = "rotation only: turned " + fixed(rotation_.sweepDeg(), 1) + " deg" + zoomWords(rotation_) +
                         ", " + std::to_string(rotation_.keyframes().size()) +
                         " keyframes (turn over what is to be diminished, then stop the capture)";
    } else if (still_.isStill()) {
      progress.camera_motion = "still";
      progress.message = "still camera: " + std::to_string(still_.runFrames()) +
                         " frames without motion (stop the capture to build a still-camera model)";
    }
    progress.still_frames = still_.runFrames();
    progress.rotation_sweep_deg = rotation_.sweepDeg();
  } else {
    trackFrame(frame, grey, progress);
  }
  ++frame_count_;
  if (state_ != CaptureState::Bootstrapping) progress.camera_motion = "parallax";
  fillCounts(progress);
  progress.state_changed = before != state_;
  progress.stage_ms.total = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return progress;
}

size_t CaptureSession::addKeyframe(const cv::Mat& image, const cv::Mat& grey, const WorldToCamera& pose,
                                   int64_t timestamp_ns) {
  Keyframe kf;
  kf.id = int64_t(model_.keyframes.size());
  kf.intrinsics = intrinsics_;
  kf.pose = pose;
  kf.timestamp_ns = timestamp_ns;
  kf.image = keyframe_images_.copyOf(image);
  for (const Keyframe& other : model_.keyframes) view_range_deg_ = std::max(view_range_deg_, axisAngleDeg(pose, other.pose));
  model_.keyframes.push_back(std::move(kf));
  const size_t index = model_.keyframes.size() - 1;
  // A pyramid of its own (LK pyramids carry borders outside their ROI that clone() would drop),
  // built in the buffers of the oldest one it replaces: fresh buffers cost ~3 ms of page faults.
  if (keyframe_pyramids_.size() >= kCachedKeyframePyramids) {
    auto oldest = keyframe_pyramids_.extract(keyframe_pyramids_.begin());
    oldest.key() = index;
    keyframe_pyramids_.insert(std::move(oldest));
  }
  keyframe_pyramids_[index].build(grey, options_);
  last_keyframe_frame_ = frame_count_;
  if (sink_) sink_(model_.keyframes[index], index);
  return index;
}

void CaptureSession::initialiseModel(const BootstrapResult& r) {
  cv::Mat grey_initial, grey_final;
  addKeyframe(r.initial_image, greyOf(r.initial_image, grey_initial), r.initial_pose, r.initial_timestamp_ns);
  const cv::Mat& final_grey = greyOf(r.final_image, grey_final);
  const size_t second = addKeyframe(r.final_image, final_grey, r.final_pose, r.final_timestamp_ns);

  const size_t n = r.points.size();
  model_.vertices.clear();
  track_vertex_.clear();
  track_pixels_.clear();
  for (size_t i = 0; i < n; ++i) {
    const uint32_t id = uint32_t(i);
    model_.vertices.push_back(r.points[i].cast<float>());
    observations_.push_back({0, id, Eigen::Vector2d(r.initial_ideal[i].x, r.initial_ideal[i].y)});
    observations_.push_back({uint32_t(second), id, Eigen::Vector2d(r.final_ideal[i].x, r.final_ideal[i].y)});
    track_vertex_.push_back(id);
    track_pixels_.push_back(r.final_pixels[i]);
  }
  vertex_keyframe_.assign(n, int32_t(second));
  vertex_keyframe_pixel_ = r.final_pixels;
  model_.triangles = meshFromView(model_.vertices, r.initial_pose, ideal_, culling_);

  pose_ = r.final_pose;
  have_pose_ = true;
  trajectory_.push_back({r.initial_index, r.initial_timestamp_ns, r.initial_pose});
  trajectory_.push_back({r.final_index, r.final_timestamp_ns, r.final_pose});

  if (options_.map_growth) {
    std::vector<uint32_t> new_vertices;
    std::vector<cv::Point2f> new_pixels;
    growth_.onKeyframe(model_, observations_, uint32_t(second), final_grey, track_pixels_,
                       new_vertices, new_pixels);
  }
}

bool CaptureSession::estimatePose(CaptureProgress& progress) {
  const size_t n = track_vertex_.size();
  progress.tracked_points = n;
  if (int(n) < options_.min_inliers) {
    progress.message = "tracking lost: " + std::to_string(n) + " model points tracked (need " +
                       std::to_string(options_.min_inliers) + ")";
    return false;
  }
  undistortToIdeal(intrinsics_, track_pixels_, ideal_pixels_);
  object_points_.resize(n);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3f& v = model_.vertices[track_vertex_[i]];
    object_points_[i] = cv::Point3f(v.x(), v.y(), v.z());
  }
  // EPnP + RANSAC with the predicted pose as one more hypothesis (a prediction that holds ends
  // RANSAC after a few samples), then EPnP and Levenberg-Marquardt on the inliers.
  PnpRansacOptions ransac;
  ransac.max_iterations = 100;
  ransac.reprojection_px = options_.pnp_threshold_px;
  WorldToCamera pose;
  const bool found = pnp_.solve(object_points_, ideal_pixels_, k_, ransac, &pose_, pose, inliers_);
  if (!found || int(inliers_.size()) < options_.min_inliers) {
    progress.message = "tracking lost: EPnP found " + std::to_string(inliers_.size()) + " inliers of " +
                       std::to_string(n) + " (need " + std::to_string(options_.min_inliers) + ")";
    return false;
  }
  if (!pose.isFinite()) {
    progress.message = "tracking lost: pose refinement diverged";
    return false;
  }
  errors_.resize(n);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d c = pose.apply(object_points_[i].x * Eigen::Vector3d::UnitX() +
                                         object_points_[i].y * Eigen::Vector3d::UnitY() +
                                         object_points_[i].z * Eigen::Vector3d::UnitZ());
    if (c.z() <= 0) {
      errors_[i] = 1e6f;
      continue;
    }
    const double u = k_(0, 0) * c.x() / c.z() + k_(0, 2), v = k_(1, 1) * c.y() / c.z() + k_(1, 2);
    errors_[i] = float(std::hypot(u - ideal_pixels_[i].x, v - ideal_pixels_[i].y));
  }
  std::vector<float> sorted(errors_);
  std::nth_element(sorted.begin(), sorted.begin() + n / 2, sorted.end());
  progress.median_error_px = sorted[n / 2];
  double sum = 0, sum2 = 0;
  size_t count = 0;
  for (size_t i = 0; i < n; ++i)
    if (errors_[i] <= options_.pnp_threshold_px) {
      sum += errors_[i];
      sum2 += double(errors_[i]) * errors_[i];
      ++count;
    }
  progress.inliers = count;
  if (int(count) < options_.min_inliers) {
    progress.message = "tracking lost: " + std::to_string(count) + " points agree with the refined pose";
    return false;
  }
  for (float e : errors_) ++error_histogram_[std::min<size_t>(size_t(e / 0.01f), error_histogram_.size() - 1)];
  progress.mean_inlier_error_px = sum / count;
  progress.std_inlier_error_px = std::sqrt(std::max(0.0, sum2 / count - progress.mean_inlier_error_px * progress.mean_inlier_error_px));
  pose_ = pose;
  // Outliers stop being tracked (they may come back through re-acquisition).
  size_t kept = 0;
  for (size_t i = 0; i < n; ++i)
    if (errors_[i] <= options_.pnp_threshold_px) {
      track_vertex_[kept] = track_vertex_[i];
      track_pixels_[kept] = track_pixels_[i];
      ideal_pixels_[kept] = ideal_pixels_[i];
      errors_[kept] = errors_[i];
      ++kept;
    }
  track_vertex_.resize(kept);
  track_pixels_.resize(kept);
  ideal_pixels_.resize(kept);
  errors_.resize(kept);
  return true;
}

void CaptureSession::reacquire(const WorldToCamera& pose) {
  is_tracked_.assign(model_.vertices.size(), 0);
  for (uint32_t v : track_vertex_) is_tracked_[v] = 1;
  const float margin = float(options_.lk_window_px);
  const LkPyramid& current = pyramids_[current_];
  for (auto& [keyframe, pyramid] : keyframe_pyramids_) {
    std::vector<uint32_t> ids;
    std::vector<cv::Point2f> from, to, predicted;
    for (uint32_t v = 0; v < model_.vertices.size(); ++v) {
      if (is_tracked_[v] || vertex_keyframe_[v] != int32_t(keyframe)) continue;
      const Eigen::Vector3d c = pose.apply(model_.vertices[v].cast<double>());
      if (c.z() <= 0) continue;
      const Eigen::Vector2d p = intrinsics_.project(c);
      if (p.x() < margin || p.y() < margin || p.x() > intrinsics_.width - margin || p.y() > intrinsics_.height - margin)
        continue;
      ids.push_back(v);
      from.push_back(vertex_keyframe_pixel_[v]);
      predicted.emplace_back(float(p.x()), float(p.y()));
    }
    if (ids.empty()) continue;
    to = predicted;
    tracker_.track(pyramid, current, from, to, ok_, true);
    for (size_t i = 0; i < ids.size(); ++i) {
      if (!ok_[i] || cv::norm(to[i] - predicted[i]) > kReacquireRadiusPx) continue;
      track_vertex_.push_back(ids[i]);
      track_pixels_.push_back(to[i]);
      is_tracked_[ids[i]] = 1;
    }
  }
}

std::string CaptureSession::keyframeRefusal(const CaptureProgress& p) const {
  // When the model is running out of tracked points (the camera turns away from what it has
  // mapped), a keyframe is the only way to triangulate new ones: the inlier, distance and
  // interval conditions give way, the error conditions do not.
  const bool starving = p.inliers < size_t(3 * options_.min_inliers);
  if (!starving && p.inliers < size_t(2 * options_.min_inliers)) return "too few inliers";
  if (p.mean_inlier_error_px > options_.keyframe_max_mean_error_px) return "mean error too high";
  if (p.std_inlier_error_px > options_.keyframe_max_std_error_px) return "error spread too high";
  if (p.median_flow_px > options_.keyframe_max_flow * intrinsics_.width) return "moving too fast";
  if (sharpness_history_.size() >= 3) {
    const double sharpest = *std::max_element(sharpness_history_.begin(), sharpness_history_.end());
    if (sharpness_history_.back() < options_.keyframe_min_sharpness * sharpest) return "blurred";
  }
  if (starving) return growth_.candidates() > 0 ? "" : "too few inliers";
  if (frame_count_ - last_keyframe_frame_ < options_.keyframe_min_interval) return "just inserted one";
  const Eigen::Vector3d centre = pose_.cameraCentre();
  for (const Keyframe& kf : model_.keyframes) {
    const bool near = (kf.pose.cameraCentre() - centre).norm() < options_.keyframe_min_distance;
    const bool aligned = axisAngleDeg(kf.pose, pose_) < options_.keyframe_min_angle_deg;
    if (near && aligned) return "too close to keyframe " + std::to_string(kf.id);
  }
  return {};
}

void CaptureSession::insertKeyframe(const ImageFrame& frame, const cv::Mat& grey, CaptureProgress& progress) {
  const size_t index = addKeyframe(frame.image, grey, pose_, frame.timestamp_ns);
  for (size_t i = 0; i < track_vertex_.size(); ++i) {
    const uint32_t v = track_vertex_[i];
    observations_.push_back({uint32_t(index), v, Eigen::Vector2d(ideal_pixels_[i].x, ideal_pixels_[i].y)});
    vertex_keyframe_[v] = int32_t(index);
    vertex_keyframe_pixel_[v] = track_pixels_[i];
  }
  progress.keyframe_inserted = true;
  progress.message = "keyframe " + std::to_string(index) + " at frame " + std::to_string(progress.frame_index);
  adjustLocally();
  if (!options_.map_growth) return;
  // Everything already in the model that this keyframe sees is occupied: no duplicate vertices.
  std::vector<cv::Point2f> occupied = track_pixels_;
  for (const auto& v : model_.vertices) {
    const Eigen::Vector3d c = pose_.apply(v.cast<double>());
    if (c.z() <= 0) continue;
    const Eigen::Vector2d p = intrinsics_.project(c);
    if (p.x() >= 0 && p.y() >= 0 && p.x() < intrinsics_.width && p.y() < intrinsics_.height)
      occupied.emplace_back(float(p.x()), float(p.y()));
  }
  std::vector<uint32_t> new_vertices;
  std::vector<cv::Point2f> new_pixels;
  const GrowthStep step = growth_.onKeyframe(model_, observations_, uint32_t(index), grey, occupied, new_vertices,
                                             new_pixels);
  vertex_keyframe_.resize(model_.vertices.size(), -1);
  vertex_keyframe_pixel_.resize(model_.vertices.size());
  for (size_t i = 0; i < new_vertices.size(); ++i) {
    track_vertex_.push_back(new_vertices[i]);
    track_pixels_.push_back(new_pixels[i]);
    vertex_keyframe_[new_vertices[i]] = int32_t(index);
    vertex_keyframe_pixel_[new_vertices[i]] = new_pixels[i];
  }
  if (step.triangulated > 0)
    progress.message += ": +" + std::to_string(step.triangulated) + " vertices, +" + std::to_string(step.mesh.kept) +
                        " triangles";
}

void CaptureSession::adjustLocally() {
  // Keeps the structure consistent as it is extended, so errors do not pile up frame by frame.
  if (options_.local_ba_keyframes <= 0) return;
  const size_t newest = model_.keyframes.size() - 1;
  if (options_.local_ba_lag_frames <= 0) {
    bundleAdjust(model_, observations_, localBundleOptions(options_));
    pose_ = model_.keyframes[newest].pose;  // this frame is that keyframe
    return;
  }
  if (local_ba_.started()) {
    local_ba_wanted_ = true;  // one at a time: this keyframe joins the next, started at take-up
    return;
  }
  local_ba_keyframe_ = newest;
  local_ba_keyframe_pose_ = model_.keyframes[newest].pose;
  local_ba_due_frame_ = frame_count_ + options_.local_ba_lag_frames;
  local_ba_.start(model_, observations_);
  ++local_adjustments_;
}

void CaptureSession::takeUpLocalAdjustment(bool now) {
  if (!local_ba_.started() || (!now && frame_count_ < local_ba_due_frame_)) return;
  if (local_ba_.running()) ++local_adjustment_waits_;
  if (local_ba_.takeUp(model_)) {
    // The camera keeps its pose relative to the keyframe the adjustment moved: the points it
    // tracks moved with it.
    pose_ = applyMotion(model_.keyframes[local_ba_keyframe_].pose, relativePose(local_ba_keyframe_pose_, pose_));
  }
  if (local_ba_wanted_) {
    local_ba_wanted_ = false;
    adjustLocally();
  }
}

void CaptureSession::updateSharpness(const LkPyramid& pyramid) {
  // Mean gradient magnitude of the base level (LK's pyramid already holds its derivatives):
  // motion blur lowers it against the frames just before.
  if (pyramid.levels.size() < 2) return;
  const cv::Mat& derivatives = pyramid.levels[1];
  const double energy = cv::norm(derivatives, cv::NORM_L1) / double(derivatives.total());
  if (sharpness_history_.size() >= kSharpnessWindow) sharpness_history_.erase(sharpness_history_.begin());
  sharpness_history_.push_back(energy);
}

void CaptureSession::trackFrame(const ImageFrame& frame, const cv::Mat& grey, CaptureProgress& progress) {
  auto clock = std::chrono::steady_clock::now();
  takeUpLocalAdjustment(false);
  progress.stage_ms.local_ba = msSince(clock);
  const LkPyramid& previous = pyramids_[1 - current_];
  const LkPyramid& current = pyramids_[current_];
  // Constant-velocity prediction: LK starts where the model points should be, which is what
  // keeps fast turns (KITTI: 100 px per frame) trackable.
  const WorldToCamera predicted = have_velocity_ ? applyMotion(pose_, velocity_) : pose_;
  next_pixels_.resize(track_pixels_.size());
  for (size_t i = 0; i < track_pixels_.size(); ++i) {
    next_pixels_[i] = track_pixels_[i];
    const Eigen::Vector3d c = predicted.apply(model_.vertices[track_vertex_[i]].cast<double>());
    if (c.z() <= 0) continue;
    const Eigen::Vector2d p = intrinsics_.project(c);
    if (p.x() >= 0 && p.y() >= 0 && p.x() < intrinsics_.width && p.y() < intrinsics_.height)
      next_pixels_[i] = cv::Point2f(float(p.x()), float(p.y()));
  }
  tracker_.track(previous, current, track_pixels_, next_pixels_, ok_, true);
  std::vector<double> flow;
  flow.reserve(track_pixels_.size());
  size_t kept = 0;
  for (size_t i = 0; i < ok_.size(); ++i)
    if (ok_[i]) {
      flow.push_back(cv::norm(next_pixels_[i] - track_pixels_[i]));
      track_vertex_[kept] = track_vertex_[i];
      track_pixels_[kept] = next_pixels_[i];
      ++kept;
    }
  track_vertex_.resize(kept);
  track_pixels_.resize(kept);
  if (!flow.empty()) {
    std::nth_element(flow.begin(), flow.begin() + flow.size() / 2, flow.end());
    progress.median_flow_px = flow[flow.size() / 2];
  }
  progress.stage_ms.lk = msSince(clock);
  // Candidates have no depth yet: predict them with the rotation alone (points at infinity).
  const RelativePose motion = relativePose(pose_, predicted);
  const Eigen::Matrix3d h = ideal_.K() * motion.rotation * ideal_.K().inverse();
  growth_.track(tracker_, previous, current, cv::Matx33d(h(0, 0), h(0, 1), h(0, 2), h(1, 0), h(1, 1), h(1, 2), h(2, 0), h(2, 1), h(2, 2)));
  updateSharpness(current);
  progress.stage_ms.candidates = msSince(clock);

  // Points that left the tracker come back by matching against the keyframes they were seen in:
  // every few frames, at once when few remain or when tracking was lost.
  const bool few = int(track_vertex_.size()) < std::max(3 * options_.min_inliers, options_.max_corners / 4);
  if (state_ == CaptureState::Lost || few || frame_count_ % 5 == 0) reacquire(predicted);
  progress.stage_ms.reacquire = msSince(clock);

  const WorldToCamera before = pose_;
  if (have_velocity_) pose_ = predicted;  // the initial guess of the pose refinement
  const bool ok = estimatePose(progress);
  progress.stage_ms.pose = msSince(clock);
  if (!ok) {
    pose_ = before;
    have_velocity_ = false;
    if (state_ != CaptureState::Lost) lost_frames_ = 0;
    state_ = CaptureState::Lost;
    ++lost_frames_;
    return;
  }
  if (state_ == CaptureState::Lost) progress.message = "tracking recovered";
  velocity_ = relativePose(before, pose_);
  have_velocity_ = true;
  state_ = CaptureState::Tracking;
  trajectory_.push_back({progress.frame_index, frame.timestamp_ns, pose_});
  progress.keyframe_refusal = keyframeRefusal(progress);
  if (progress.keyframe_refusal.empty()) {
    insertKeyframe(frame, grey, progress);
    progress.stage_ms.keyframe = msSince(clock);
  }
}

std::string CaptureSession::noModelReason() const {
  if (!model_.keyframes.empty() || rotation_.isSweep() || still_.isStill()) return "";
  const auto& failures = bootstrapper_.failures();
  const std::string last = failures.empty() ? "" : failures.back();
  // Which of the three the capture came nearest to, and what to do about it.
  std::string nearest;
  if (!rotation_.broken() && rotation_.sweepDeg() > 0)
    nearest = "it was turning without moving: turn the camera at least " + fixed(options_.min_rotation_sweep_deg, 1) +
              " deg" +
              (options_.zoom_lens ? " (or zoom over " + fixed(RotationSweepTracker::kMinZoomRange, 2) + "x)" : std::string()) +
              " for a rotation-only model";
  else if (still_.runFrames() * 2 >= options_.min_still_frames)
    nearest = "it was nearly a still camera: keep the camera fixed for " + std::to_string(options_.min_still_frames) +
              " frames";
  else
    nearest = "keep the camera fixed for " + std::to_string(options_.min_still_frames) +
              " frames (a still-camera model), only turn it (a rotation-only model), or move it sideways (a "
              "moving-camera model)";
  return "the capture never bootstrapped" +
         (last.empty() ? std::string(" (the camera did not move enough for parallax)") : ": " + last) +
         "; nor did the camera only turn (" + rotation_.notSweepReason() + "), nor was it still at its end (" +
         still_.notStillReason() + "); " + nearest;
}

CaptureSummary CaptureSession::finish() {
  local_ba_wanted_ = false;  // the final adjustment below covers every keyframe
  takeUpLocalAdjustment(true);
  CaptureSummary summary;
  if (model_.keyframes.empty() && rotation_.isSweep()) {
    model_ = buildRotationModel(rotation_.keyframes(), intrinsics_);
    summary.vertices = model_.vertices.size();
    summary.triangles = model_.triangles.size();
    summary.keyframes = model_.keyframes.size();
    summary.message = "rotation only: " + std::to_string(summary.keyframes) + " keyframes over " +
                      fixed(rotation_.sweepDeg(), 1) + " deg" + zoomWords(rotation_) + " on a sphere of " +
                      std::to_string(summary.vertices) + " vertices";
    return summary;
  }
  if (model_.keyframes.empty()) {
    if (!still_.isStill()) throw std::logic_error("CaptureSession::finish: " + noModelReason());
    const size_t kept = still_.keptFrames().size();
    model_ = buildStillModel(still_.keptFrames(), intrinsics_, still_.lastTimestampNs());
    summary.vertices = model_.vertices.size();
    summary.triangles = model_.triangles.size();
    summary.keyframes = model_.keyframes.size();
    summary.message = "still camera: 1 keyframe, the median of " + std::to_string(kept) + " of the last " +
                      std::to_string(still_.runFrames()) + " frames, on a plane of " + std::to_string(summary.vertices) +
                      " vertices";
    return summary;
  }
  if (options_.bundle_adjustment && model_.keyframes.size() >= 2) {
    BundleOptions ba;
    ba.max_iterations = options_.ba_max_iterations;
    ba.huber_px = options_.ba_huber_px;
    summary.bundle = bundleAdjust(model_, observations_, ba);
    // Keep the scale convention: median depth of the first keyframe's points = 1.
    std::vector<double> depths;
    for (const Observation& o : observations_)
      if (o.keyframe == 0) depths.push_back(model_.keyframes[0].pose.apply(model_.vertices[o.vertex].cast<double>()).z());
    if (!depths.empty()) {
      std::nth_element(depths.begin(), depths.begin() + depths.size() / 2, depths.end());
      const double median = depths[depths.size() / 2];
      if (median > 0 && std::isfinite(median)) {
        const float s = float(1.0 / median);
        for (auto& v : model_.vertices) v *= s;
        for (auto& kf : model_.keyframes) kf.pose.translation *= 1.0 / median;
      }
    }
  }
  model_.fans = buildTriangleFans(model_.triangles, model_.vertices.size());
  model_.colour_ratios.assign(model_.vertices.size(), ColourRatio(1, 1, 1));
  summary.vertices = model_.vertices.size();
  summary.triangles = model_.triangles.size();
  summary.keyframes = model_.keyframes.size();
  summary.message = std::to_string(summary.keyframes) + " keyframes, " + std::to_string(summary.vertices) +
                    " vertices, " + std::to_string(summary.triangles) + " triangles";
  if (summary.bundle.ran)
    summary.message += "; bundle adjustment RMS " + fixed(summary.bundle.rms_before_px, 2) + " -> " +
                       fixed(summary.bundle.rms_after_px, 2) + " px";
  return summary;
}

}  // namespace diminish
