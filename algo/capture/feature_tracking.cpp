#include "algo/capture/feature_tracking.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include <opencv2/calib3d.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

namespace diminish {

void LkPyramid::build(const cv::Mat& grey, const CaptureOptions& options) {
  const cv::Size window(options.lk_window_px, options.lk_window_px);
  cv::buildOpticalFlowPyramid(grey, levels, window, options.lk_levels, true);
  size = grey.size();
}

void LkTracker::track(const LkPyramid& previous, const LkPyramid& next, const std::vector<cv::Point2f>& from,
                      std::vector<cv::Point2f>& to, std::vector<uchar>& ok, bool use_initial_guess) {
  ok.assign(from.size(), 0);
  if (from.empty()) {
    to.clear();
    return;
  }
  if (!use_initial_guess || to.size() != from.size()) {
    to = from;
    use_initial_guess = true;  // starting from the previous position is the usual LK guess
  }
  const cv::Size window(options_.lk_window_px, options_.lk_window_px);
  const cv::TermCriteria criteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 30, 0.01);
  const int flags = use_initial_guess ? cv::OPTFLOW_USE_INITIAL_FLOW : 0;
  const size_t count = from.size();
  const size_t share_count = std::clamp<size_t>(size_t(std::max(1, cv::getNumThreads())), 1, count);
  if (shares_.size() != share_count) shares_.resize(share_count);
  const auto bounds = [&](size_t s) { return std::pair<size_t, size_t>(s * count / share_count, (s + 1) * count / share_count); };
  for (size_t s = 0; s < share_count; ++s) {
    const auto [begin, end] = bounds(s);
    Share& share = shares_[s];
    share.from.assign(from.begin() + long(begin), from.begin() + long(end));
    share.to.assign(to.begin() + long(begin), to.begin() + long(end));
  }
  // One pointer captured: std::function keeps a lambda that small in place instead of on the heap.
  struct Job {
    LkTracker* self;
    const LkPyramid *previous, *next;
    cv::Size window;
    cv::TermCriteria criteria;
    int flags;
  } job{this, &previous, &next, window, criteria, flags};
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
          cv::calcOpticalFlowPyrLK(j->previous->levels, j->next->levels, share.from, share.to, share.status, share.error,
                                   j->window, levels, j->criteria, j->flags);
          share.back = share.from;
          cv::calcOpticalFlowPyrLK(j->next->levels, j->previous->levels, share.to, share.back, share.back_status,
                                   share.back_error, j->window, back_levels, j->criteria, cv::OPTFLOW_USE_INITIAL_FLOW);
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
