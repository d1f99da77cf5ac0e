// The bounded queue between the capture thread and the render thread: one frame, the freshest.
// put() swaps the new frame in and hands back the buffer it displaced for reuse (no allocation
// per frame); an unconsumed frame it replaces counts as dropped. Lossless (step-mode replays):
// put() waits until the previous frame was taken instead, so every frame is processed in order.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <utility>

#include "algo/core/image_frame.h"

namespace diminish::daemon {

class FrameSlot {
 public:
  // False when closed.
  bool put(ImageFrame& frame, bool lossless) {
    std::unique_lock lock(mutex_);
    if (lossless) taken_.wait(lock, [this] { return closed_ || !full_; });
    if (closed_) return false;
    if (full_) ++dropped_;
    std::swap(slot_, frame);
    full_ = true;
    ready_.notify_one();
    return true;
  }
  // Waits up to `timeout` for a frame (or a wake()); true with the frame swapped into `frame`.
  bool take(ImageFrame& frame, std::chrono::milliseconds timeout) {
    std::unique_lock lock(mutex_);
    ready_.wait_for(lock, timeout, [this] { return closed_ || full_ || woken_; });
    woken_ = false;
    if (!full_) return false;
    std::swap(slot_, frame);
    full_ = false;
    taken_.notify_all();
    return true;
  }
  // Waits until the frame in the slot was taken (or the slot closed).
  void waitEmpty() {
    std::unique_lock lock(mutex_);
    taken_.wait(lock, [this] { return closed_ || !full_; });
  }
  // Makes a waiting take() return early (work was posted to the render thread).
  void wake() {
    std::lock_guard lock(mutex_);
    woken_ = true;
    ready_.notify_one();
  }
  void close() {
    std::lock_guard lock(mutex_);
    closed_ = true;
    ready_.notify_all();
    taken_.notify_all();
  }
  uint64_t dropped() const {
    std::lock_guard lock(mutex_);
    return dropped_;
  }

 private:
  mutable std::mutex mutex_;
  std::condition_variable ready_, taken_;
  ImageFrame slot_;
  bool full_ = false, closed_ = false, woken_ = false;
  uint64_t dropped_ = 0;
};

}  // namespace diminish::daemon
