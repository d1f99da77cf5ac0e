#include "algo/capture/feature_tracking.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include <opencv2/calib3d.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>  // buildOpticalFlowPyramid, for images too small for ours

#include "algo/core/pyramid_filters.h"

namespace diminish {

void LkPyramid::build(const cv::Mat& grey, const CaptureOptions& options) {
  // The border is LK's window, as buildOpticalFlowPyramid makes it: LK reads windows that reach
  // past the image. Images too small for it go to OpenCV, which reflects more than once.
  const int border = options.lk_window_px;
  size = grey.size();
  if (grey.type() != CV_8UC1 || grey.cols <= border || grey.rows <= border || options.lk_levels < 0) {
    cv::buildOpticalFlowPyramid(grey, levels, cv::Size(border, border), options.lk_levels, true);
    return;
  }
  const size_t most = 2 * size_t(options.lk_levels + 1);
  bordered_.resize(most);
  levels.resize(most);
  cv::Size level_size = size;
  int level = 0;
  for (;; ++level) {
    const cv::Rect inside(border, border, level_size.width, level_size.height);
    cv::Mat& image_whole = bordered_[2 * size_t(level)];
    image_whole.create(level_size.height + 2 * border, level_size.width + 2 * border, CV_8UC1);
    cv::Mat image = image_whole(inside);
    if (level == 0) {
      grey.copyTo(image);
    } else {
      pyramidDown(levels[2 * size_t(level - 1)], image, columns_);
    }
    fillBorderReflect101(image, border);
    cv::Mat& derivatives_whole = bordered_[2 * size_t(level) + 1];
    const uchar* kept = derivatives_whole.data;
    derivatives_whole.create(image_whole.size(), CV_16SC2);
    cv::Mat derivatives = derivatives_whole(inside);
    scharrDerivatives(image, derivatives, rows_);
    if (derivatives_whole.data != kept) fillBorderZero(derivatives, border);  // stays 0: only the inside is rewritten
    levels[2 * size_t(level)] = image;
    levels[2 * size_t(level) + 1] = derivatives;
    // The next level only while it is larger than the window (buildOpticalFlowPyramid's rule).
    const cv::Size next((level_size.width + 1) / 2, (level_size.height + 1) / 2);
    if (level == options.lk_levels || next.width <= border || next.height <= border) break;
    level_size = next;
  }
  levels.resize(2 * size_t(level + 1));
}

void LkTracker::track(const LkPyramid& previous, const LkPyramid& next, const std::vector<cv::Point2f>& from,
                      std::vector<cv::Point2f>& to, std::vector<uchar>& ok, bool use_initial_guess) {
  ok.assign(from.size(), 0);
  if (from.empty()) {
    to.clear();
    return;
  }
  if (!use_initial_guess || to.size() != from.size()) to = from;  // the usual LK guess: where it was
  const size_t count = from.size();
  const size_t share_count = std::clamp<size_t>(size_t(std::max(1, cv::getNumThreads())), 1, count);
  if (shares_.size() != share_count) {
    LucasKanadeOptions lk;
    lk.window = options_.lk_window_px;  // 30 iterations, 0.01 px, as calcOpticalFlowPyrLK was called
    shares_.assign(share_count, Share{LucasKanade(lk), {}, {}, {}, {}, {}, {}, {}});
  }
  const auto bounds = [&](size_t s) { return std::pair<size_t, size_t>(s * count / share_count, (s + 1) * count / share_count); };
  for (size_t s = 0; s < share_count; ++s) {
    const auto [begin, end] = bounds(s);
    Share& share = shares_[s];
    share.from.assign(from.begin() + long(begin), from.begin() + long(end));
    share.to.assign(to.begin() + long(begin), to.begin() + long(end));
    share.back = share.from;  // the backward pass starts where the points began
    share.status.resize(end - begin), share.back_status.resize(end - begin);
    share.error.resize(end - begin), share.back_error.resize(end - begin);
  }
  // One pointer captured: std::function keeps a lambda that small in place instead of on the heap.
  struct Job {
    LkTracker* self;
    const LkPyramid *previous, *next;
  } job{this, &previous, &next};
  const Job* j = &job;
  cv::parallel_for_(
      cv::Range(0, int(share_count)),
      [j](const cv::Range& range) {
        for (int s = range.start; s < range.end; ++s) {
          Share& share = j->self->shares_[size_t(s)];
          const int levels = j->self->options_.lk_levels;
          const int back_levels = j->self->options_.lk_backward_levels < 0
                                      ? levels
                                      : std::min(levels, j->self->options_.lk_backward_levels);
          const size_t n = share.from.size();
          share.lk.track(j->previous->levels, j->next->levels, levels, share.from.data(), share.to.data(),
                         share.status.data(), share.error.data(), n);
          share.lk.track(j->next->levels, j->previous->levels, back_levels, share.to.data(), share.back.data(),
                         share.back_status.data(), share.back_error.data(), n);
        }
      },
      double(share_count));
  const float border = 2.0f;
  const float max_x = float(next.size.width) - 1 - border, max_y = float(next.size.height) - 1 - border;
  const double max_fb2 = options_.max_forward_backward_px * options_.max_forward_backward_px;
  for (size_t s = 0; s < share_count; ++s) {
    const auto [begin, end] = bounds(s);
    const Share& share = shares_[s];
    for (size_t j = 0; j < end - begin; ++j) {
      const size_t i = begin + j;
      to[i] = share.to[j];
      if (!share.status[j] || !share.back_status[j]) continue;
      if (share.error[j] > options_.max_photometric_error) continue;
      const cv::Point2f d = share.back[j] - from[i];
      if (double(d.x) * d.x + double(d.y) * d.y > max_fb2) continue;
      const cv::Point2f& p = to[i];
      if (!(p.x >= border && p.y >= border && p.x <= max_x && p.y <= max_y)) continue;
      ok[i] = 1;
    }
  }
}

void detectHarrisCorners(const cv::Mat& grey, const cv::Mat& mask, int max_corners, const CaptureOptions& options,
                         std::vector<cv::Point2f>& corners) {
  if (max_corners <= 0) return;
  std::vector<cv::Point2f> found;
  cv::goodFeaturesToTrack(grey, found, max_corners, options.corner_quality, options.corner_min_distance_px, mask,
                          3, true, 0.04);
  if (found.empty()) return;
  cv::cornerSubPix(grey, found, cv::Size(4, 4), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 20, 0.01));
  corners.insert(corners.end(), found.begin(), found.end());
}

void undistortToIdeal(const CameraIntrinsics& intrinsics, const std::vector<cv::Point2f>& in,
                      std::vector<cv::Point2f>& out) {
  if (!intrinsics.hasDistortion() || in.empty()) {
    out = in;
    return;
  }
  const cv::Matx33d k = intrinsics.cameraMatrix();
  cv::undistortPoints(in, out, k, intrinsics.distortionCoefficients(), cv::noArray(), k);
}

const cv::Mat& greyOf(const cv::Mat& image, cv::Mat& buffer) {
  if (image.channels() == 1) return image;
  cv::cvtColor(image, buffer, image.channels() == 4 ? cv::COLOR_BGRA2GRAY : cv::COLOR_BGR2GRAY);
  return buffer;
}

size_t keepTracked(const std::vector<uchar>& ok, const std::vector<cv::Point2f>& next, std::vector<cv::Point2f>& origin,
                   std::vector<cv::Point2f>& current) {
  size_t kept = 0;
  for (size_t i = 0; i < ok.size(); ++i)
    if (ok[i]) {
      origin[kept] = origin[i];
      current[kept] = next[i];
      ++kept;
    }
  origin.resize(kept);
  current.resize(kept);
  return kept;
}

}  // namespace diminish
