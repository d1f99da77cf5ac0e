#include "daemon/preview_feed.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "algo/diminish/roi.h"

namespace diminish::daemon {

const char* toString(PreviewView view) {
  switch (view) {
    case PreviewView::Output: return "output";
    case PreviewView::Input: return "input";
    case PreviewView::Ibr: return "ibr";
    case PreviewView::Mask: return "mask";
  }
  return "?";
}

std::optional<PreviewView> previewViewNamed(const std::string& name) {
  for (PreviewView v : {PreviewView::Output, PreviewView::Input, PreviewView::Ibr, PreviewView::Mask})
    if (name == toString(v)) return v;
  return std::nullopt;
}

PreviewFeed::PreviewFeed(double max_fps, int jpeg_quality)
    : min_interval_ns_(max_fps > 0 ? int64_t(1e9 / max_fps) : 0),
      jpeg_quality_(jpeg_quality),
      encoder_([this] { encodeLoop(); }) {}

PreviewFeed::~PreviewFeed() { stop(); }

void PreviewFeed::stop() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  work_.notify_all();
  published_.notify_all();
  if (encoder_.joinable()) encoder_.join();
}

bool PreviewFeed::wants(PreviewView view, int64_t now_ns) const {
  const ViewState& v = views_[size_t(view)];
  if (v.watchers.load(std::memory_order_relaxed) <= 0 || stopping_) return false;
  return now_ns >= v.next_due_ns.load(std::memory_order_relaxed);
}

void PreviewFeed::offer(PreviewView view, int64_t now_ns, const cv::Mat& image, const cv::Mat& mask,
                        const std::optional<Pose>& at) {
  ViewState& v = views_[size_t(view)];
  // On schedule; after a pause (nobody watched, a stall) the schedule starts again from now.
  const int64_t due = v.next_due_ns.load(std::memory_order_relaxed);
  v.next_due_ns = (due == 0 || now_ns - due >= min_interval_ns_) ? now_ns + min_interval_ns_ : due + min_interval_ns_;
  {
    // A try-lock: the encoder holds the lock only to swap buffers, but the frame path never
    // waits for it; a frame missed here is a preview frame skipped.
    std::unique_lock lock(mutex_, std::try_to_lock);
    if (!lock.owns_lock()) return;
    image.copyTo(v.staging_image);  // same size as last time: no allocation
    if (mask.empty()) v.staging_mask.release();
    else mask.copyTo(v.staging_mask);
    v.staging_pose = at;
    v.pending = true;
  }
  ++v.offered;
  work_.notify_one();
}

void PreviewFeed::setRois(std::vector<Roi> rois) {
  std::lock_guard lock(mutex_);
  rois_ = std::move(rois);
}

PreviewFeed::Watch::Watch(PreviewFeed& feed, PreviewView view) : feed_(feed), view_(view) {
  ++feed_.views_[size_t(view_)].watchers;
}

PreviewFeed::Watch::~Watch() { --feed_.views_[size_t(view_)].watchers; }

uint64_t PreviewFeed::sequence(PreviewView view) {
  std::lock_guard lock(mutex_);
  return views_[size_t(view)].sequence;
}

Jpeg PreviewFeed::waitNewer(PreviewView view, uint64_t& seen, std::chrono::milliseconds timeout) {
  ViewState& v = views_[size_t(view)];
  std::unique_lock lock(mutex_);
  if (!published_.wait_for(lock, timeout, [&] { return stopping_ || (v.latest && v.sequence != seen); })) return nullptr;
  if (stopping_) return nullptr;
  seen = v.sequence;
  return v.latest;
}

void PreviewFeed::encodeLoop() {
  // The encoder's own buffers: swapped with the staging ones under the lock, so that the copy in
  // offer() and the encoding here never touch the same memory.
  std::array<cv::Mat, kPreviewViews> images, masks;
  std::array<std::optional<Pose>, kPreviewViews> poses;
  std::vector<Roi> rois;
  std::unique_lock lock(mutex_);
  while (true) {
    work_.wait(lock, [&] {
      if (stopping_) return true;
      for (const ViewState& v : views_)
        if (v.pending) return true;
      return false;
    });
    if (stopping_) return;
    for (size_t i = 0; i < kPreviewViews; ++i) {
      ViewState& v = views_[i];
      if (!v.pending) continue;
      v.pending = false;
      cv::swap(images[i], v.staging_image);
      cv::swap(masks[i], v.staging_mask);
      poses[i] = v.staging_pose;
      rois = rois_;
      lock.unlock();
      encode(PreviewView(i), images[i], masks[i], poses[i], rois);
      lock.lock();
    }
  }
}

void PreviewFeed::encode(PreviewView view, cv::Mat& image, const cv::Mat& mask, const std::optional<Pose>& at,
                         const std::vector<Roi>& rois) {
  if (image.empty()) return;
  cv::Mat bgr;
  if (image.channels() == 4) cv::cvtColor(image, bgr, cv::COLOR_BGRA2BGR);
  else if (image.channels() == 1) cv::cvtColor(image, bgr, cv::COLOR_GRAY2BGR);
  else bgr = image;
  if (view == PreviewView::Mask && !mask.empty() && mask.size() == bgr.size()) {
    // The blended mask as a red veil: full red where the output is all IBR, none where it is live.
    cv::Mat red(bgr.size(), CV_8UC3, cv::Scalar(0, 0, 255)), alpha, veiled;
    cv::Mat mask8;
    if (mask.type() == CV_8U) mask8 = mask;
    else mask.convertTo(mask8, CV_8U, mask.depth() == CV_32F ? 255.0 : 1.0);
    cv::cvtColor(mask8, alpha, cv::COLOR_GRAY2BGR);
    alpha.convertTo(alpha, CV_32FC3, 0.6 / 255.0);
    cv::Mat base, top;
    bgr.convertTo(base, CV_32FC3);
    red.convertTo(top, CV_32FC3);
    cv::Mat blended = base.mul(cv::Scalar::all(1.0) - alpha) + top.mul(alpha);
    blended.convertTo(veiled, CV_8UC3);
    bgr = veiled;
  }
  if (at && !rois.empty() && at->view.width == bgr.cols && at->view.height == bgr.rows) {
    // Each ROI's silhouette at the frame's pose, drawn as its outline.
    // `bgr` may be the encoder's own buffer (swapped out of staging): drawing on it is safe.
    for (const Roi& roi : rois) {
      cv::Mat silhouette;
      try {
        if (!rasterizeRoi(roi, at->pose, at->view, silhouette)) continue;
      } catch (const std::exception&) {
        continue;  // an ROI the rasterizer refuses has no outline
      }
      std::vector<std::vector<cv::Point>> contours;
      cv::findContours(silhouette, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
      cv::drawContours(bgr, contours, -1, cv::Scalar(0, 0, 0), 3, cv::LINE_AA);
      cv::drawContours(bgr, contours, -1, cv::Scalar(0, 255, 255), 1, cv::LINE_AA);
    }
  }
  auto jpeg = std::make_shared<std::vector<unsigned char>>();
  if (!cv::imencode(".jpg", bgr, *jpeg, {cv::IMWRITE_JPEG_QUALITY, jpeg_quality_})) return;
  ViewState& v = views_[size_t(view)];
  {
    std::lock_guard lock(mutex_);
    v.latest = std::move(jpeg);
    ++v.sequence;
  }
  ++v.encoded;
  published_.notify_all();
}

}  // namespace diminish::daemon
