#include "algo/capture/still_camera.h"

#include <algorithm>
#include <cmath>
#include <iterator>
#include <limits>
#include <sstream>
#include <stdexcept>

#include <opencv2/core/utility.hpp>

namespace diminish {

namespace {

constexpr int kMonitorCorners = 200;
constexpr size_t kMinCorners = 20;      // fewer corners tracked: nothing to judge the camera by
constexpr double kGridMargin = 0.15;    // the plane reaches this fraction of the image past each side
constexpr int kGridColumns = 16;        // grid cells across (rows follow the aspect ratio)

std::string percent(double fraction) {
  std::ostringstream s;
  s << std::lround(100 * fraction) << "%";
  return s.str();
}

}  // namespace

StillCameraMonitor::StillCameraMonitor(const CaptureOptions& options) : options_(options), tracker_(options) {}

void StillCameraMonitor::startRun(const cv::Mat& image, const cv::Mat& grey) {
  reference_.clear();
  detectHarrisCorners(grey, cv::Mat(), kMonitorCorners, options_, reference_);
  current_ = reference_;
  for (cv::Mat& m : kept_) spare_.push_back(std::move(m));
  kept_.clear();
  keep_stride_ = 1;
  run_frames_ = 1;
  unmoved_fraction_ = reference_.size() >= kMinCorners ? 1.0 : 0.0;
  if (reference_.size() < kMinCorners) {
    last_reset_ = "only " + std::to_string(reference_.size()) + " corners in view";
    run_frames_ = 0;
    return;
  }
  keep(image);
}

void StillCameraMonitor::keep(const cv::Mat& image) {
  // Every keep_stride_-th frame of the run; when the buffer is full, every other one is dropped
  // and the stride doubles, so that the kept frames always span the whole run.
  if ((run_frames_ - 1) % keep_stride_ != 0) return;
  if (int(kept_.size()) >= options_.max_still_frames_kept) {
    std::vector<cv::Mat> thinned;
    for (size_t i = 0; i < kept_.size(); ++i)
      (i % 2 == 0 ? thinned : spare_).push_back(std::move(kept_[i]));
    kept_ = std::move(thinned);
    keep_stride_ *= 2;
    if ((run_frames_ - 1) % keep_stride_ != 0) return;
  }
  cv::Mat copy;
  if (!spare_.empty()) {
    copy = std::move(spare_.back());
    spare_.pop_back();
  }
  image.copyTo(copy);
  kept_.push_back(std::move(copy));
}

void StillCameraMonitor::feed(const cv::Mat& image, const cv::Mat& grey, const LkPyramid& pyramid,
                              const LkPyramid& previous, int64_t timestamp_ns) {
  ++frames_fed_;
  last_timestamp_ns_ = timestamp_ns;
  if (previous.empty() || run_frames_ == 0) return startRun(image, grey);

  tracker_.track(previous, pyramid, current_, next_, ok_);
  const size_t kept = keepTracked(ok_, next_, reference_, current_);
  size_t unmoved = 0;
  for (size_t i = 0; i < kept; ++i) unmoved += cv::norm(current_[i] - reference_[i]) <= options_.still_max_shift_px;
  unmoved_fraction_ = kept ? double(unmoved) / double(kept) : 0.0;
  // The same test as the bootstrap's still-camera check: enough corners that have not moved at
  // all means the camera has not, whatever moves in front of it.
  const bool still = kept >= kMinCorners && unmoved >= kMinCorners && unmoved_fraction_ >= options_.max_still_fraction;
  if (!still) {
    last_reset_ = kept < kMinCorners ? "the view changed (" + std::to_string(kept) + " corners still tracked)"
                                     : "the camera moved (" + percent(unmoved_fraction_) + " of the corners stayed within " +
                                           std::to_string(options_.still_max_shift_px).substr(0, 4) + " px)";
    return startRun(image, grey);
  }
  ++run_frames_;
  keep(image);
}

std::string StillCameraMonitor::notStillReason() const {
  if (isStill()) return "";
  std::string why = "still for " + std::to_string(run_frames_) + " frames (a still camera needs " +
                    std::to_string(options_.min_still_frames) + ")";
  if (!last_reset_.empty()) why += "; the last still run ended because " + last_reset_;
  return why;
}

double stillViewShiftPx(const WorldToCamera& pose, const CameraIntrinsics& view) {
  const double w = view.width, h = view.height;
  const Eigen::Vector2d pixels[] = {{w / 4, h / 4}, {3 * w / 4, h / 4}, {w / 4, 3 * h / 4}, {3 * w / 4, 3 * h / 4}, {w / 2, h / 2}};
  double sum = 0;
  for (const Eigen::Vector2d& p : pixels) {
    const Eigen::Vector3d on_plane((p.x() - view.cx) / view.fx, (p.y() - view.cy) / view.fy, 1);
    const Eigen::Vector3d seen = pose.apply(on_plane);
    if (seen.z() <= 0) return std::numeric_limits<double>::infinity();
    sum += (Eigen::Vector2d(view.fx * seen.x() / seen.z() + view.cx, view.fy * seen.y() / seen.z() + view.cy) - p).norm();
  }
  return sum / double(std::size(pixels));
}

cv::Mat perPixelMedian(const std::vector<cv::Mat>& frames) {
  if (frames.empty()) throw std::invalid_argument("perPixelMedian: no frames");
  const cv::Mat& first = frames.front();
  if (first.depth() != CV_8U) throw std::invalid_argument("perPixelMedian: 8-bit images expected");
  for (const cv::Mat& f : frames)
    if (f.size() != first.size() || f.type() != first.type())
      throw std::invalid_argument("perPixelMedian: the frames differ in size or type");
  cv::Mat out(first.size(), first.type());
  const int values_per_row = first.cols * first.channels();
  const size_t n = frames.size();
  cv::parallel_for_(cv::Range(0, first.rows), [&](const cv::Range& rows) {
    std::vector<uint8_t> column(n);
    for (int y = rows.start; y < rows.end; ++y) {
      uint8_t* dst = out.ptr<uint8_t>(y);
      for (int x = 0; x < values_per_row; ++x) {
        for (size_t i = 0; i < n; ++i) column[i] = frames[i].ptr<uint8_t>(y)[x];
        const auto mid = column.begin() + (n - 1) / 2;
        std::nth_element(column.begin(), mid, column.end());
        dst[x] = *mid;
      }
    }
  });
  return out;
}

TexturedModel buildStillModel(const std::vector<cv::Mat>& frames, const CameraIntrinsics& intrinsics,
                              int64_t timestamp_ns) {
  TexturedModel model;
  Keyframe kf;
  kf.id = 0;
  kf.intrinsics = intrinsics;
  kf.timestamp_ns = timestamp_ns;
  kf.image = perPixelMedian(frames);
  if (kf.image.cols != intrinsics.width || kf.image.rows != intrinsics.height)
    throw std::invalid_argument("buildStillModel: the frames are not the intrinsics' size");
  model.keyframes.push_back(std::move(kf));

  // The grid lies in the undistorted view (ideal pixels), back-projected onto z = 1.
  const double w = intrinsics.width, h = intrinsics.height;
  const int columns = kGridColumns;
  const int rows = std::max(2, int(std::lround(kGridColumns * h / w)));
  for (int r = 0; r <= rows; ++r)
    for (int c = 0; c <= columns; ++c) {
      const double u = -kGridMargin * w + (1 + 2 * kGridMargin) * w * c / columns;
      const double v = -kGridMargin * h + (1 + 2 * kGridMargin) * h * r / rows;
      model.vertices.emplace_back(float((u - intrinsics.cx) / intrinsics.fx), float((v - intrinsics.cy) / intrinsics.fy),
                                  1.0f);
    }
  const auto at = [&](int r, int c) { return uint32_t(r * (columns + 1) + c); };
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < columns; ++c) {
      // Counter-clockwise as seen by the camera (image y down, like the capture's Delaunay mesh).
      model.triangles.push_back({at(r, c), at(r + 1, c), at(r, c + 1)});
      model.triangles.push_back({at(r, c + 1), at(r + 1, c), at(r + 1, c + 1)});
    }
  finishModelWithoutParallax(model, intrinsics, "still");
  return model;
}

void finishModelWithoutParallax(TexturedModel& model, const CameraIntrinsics& intrinsics, const std::string& camera_motion) {
  model.fans = buildTriangleFans(model.triangles, model.vertices.size());
  model.colour_ratios.assign(model.vertices.size(), ColourRatio(1, 1, 1));
  model.scene_up = Eigen::Vector3d(0, -1, 0);
  model.metadata.scale_convention = "median-depth";
  model.metadata.calibration = intrinsics;
  model.metadata.camera_motion = camera_motion;
}

}  // namespace diminish
