// Preview frames for the setup page (docs/web.md): the render thread offers a view (the output,
// the input, the IBR image, the ROI mask over the input) only while someone watches it and at
// most `max_fps` times a second; the offer copies it into a reused buffer and returns. A thread of
// the feed JPEG-encodes it, draws the ROIs' outlines at the frame's pose, and keeps only the
// latest JPEG of each view. Viewers wait for a newer one: a slow viewer skips frames and never
// holds up the frame path (nothing the render thread does waits on a viewer or on the encoder).
#pragma once

#include <array>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <opencv2/core.hpp>

#include "algo/core/camera_intrinsics.h"
#include "algo/core/pose.h"
#include "algo/model/textured_model.h"

namespace diminish::daemon {

enum class PreviewView { Output, Input, Ibr, Mask };
constexpr size_t kPreviewViews = 4;
const char* toString(PreviewView view);                    // "output", "input", "ibr", "mask"
std::optional<PreviewView> previewViewNamed(const std::string& name);

using Jpeg = std::shared_ptr<const std::vector<unsigned char>>;

class PreviewFeed {
 public:
  explicit PreviewFeed(double max_fps, int jpeg_quality = 80);
  ~PreviewFeed();  // stops the encoder; waiting viewers return
  PreviewFeed(const PreviewFeed&) = delete;
  PreviewFeed& operator=(const PreviewFeed&) = delete;

  // Where the frame was seen from, for the ROI outlines (absent: no pose, no outline).
  struct Pose {
    WorldToCamera pose;
    CameraIntrinsics view;  // pinhole geometry of the offered image
  };

  // ---- render thread ----
  // True when a frame of `view` is wanted now: someone watches it and the next offer is due.
  // Offers are due every 1/max_fps on a schedule (not 1/max_fps after the last one), so that a
  // camera whose period does not divide the interval still gets max_fps, never more. Lock-free.
  bool wants(PreviewView view, int64_t now_ns) const;
  // Copies `image` (BGR, BGRA or grey) and, for the mask view, `mask` (CV_8U, image size) into
  // the view's staging buffers and wakes the encoder. Allocates only when the size changes.
  void offer(PreviewView view, int64_t now_ns, const cv::Mat& image, const cv::Mat& mask = cv::Mat(),
             const std::optional<Pose>& at = std::nullopt);

  // ---- loop thread ----
  void setRois(std::vector<Roi> rois);

  // ---- viewers (any thread) ----
  // While a Watch lives, its view is offered and encoded.
  class Watch {
   public:
    Watch(PreviewFeed& feed, PreviewView view);
    ~Watch();
    Watch(const Watch&) = delete;
    Watch& operator=(const Watch&) = delete;

   private:
    PreviewFeed& feed_;
    PreviewView view_;
  };
  // The latest JPEG of `view` newer than `seen` (its sequence number goes into `seen`); null after
  // `timeout` without one, or once the feed stops.
  // Start from sequence(view) to wait for a frame encoded from now on rather than an old one.
  Jpeg waitNewer(PreviewView view, uint64_t& seen, std::chrono::milliseconds timeout);
  uint64_t sequence(PreviewView view);
  void stop();
  bool stopped() const { return stopping_; }

  // Counters, for tests and /metrics.
  uint64_t offered(PreviewView view) const { return views_[size_t(view)].offered; }
  uint64_t encoded(PreviewView view) const { return views_[size_t(view)].encoded; }
  int watchers(PreviewView view) const { return views_[size_t(view)].watchers; }

 private:
  struct ViewState {
    std::atomic<int> watchers{0};
    std::atomic<int64_t> next_due_ns{0};  // the next offer is due then (0: at once)
    std::atomic<uint64_t> offered{0}, encoded{0};
    // Guarded by mutex_:
    cv::Mat staging_image, staging_mask;
    std::optional<Pose> staging_pose;
    bool pending = false;
    Jpeg latest;
    uint64_t sequence = 0;
  };
  void encodeLoop();
  void encode(PreviewView view, cv::Mat& image, const cv::Mat& mask, const std::optional<Pose>& at,
              const std::vector<Roi>& rois);

  const int64_t min_interval_ns_;
  const int jpeg_quality_;
  std::array<ViewState, kPreviewViews> views_;
  std::mutex mutex_;
  std::condition_variable work_, published_;
  std::vector<Roi> rois_;  // guarded by mutex_
  std::atomic<bool> stopping_{false};
  std::thread encoder_;
};

}  // namespace diminish::daemon
