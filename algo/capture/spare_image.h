// Copies of frames that are kept (keyframe images), into a buffer allocated and touched ahead on a
// worker thread. Why: a new 640x480 BGR image is fresh memory the heap has never held (keyframe
// images are kept for good), and faulting its pages in cost 1.5-2.9 ms on the capture's frame path
// on this machine, against 0.05 ms for the copy into a buffer already touched.
#pragma once

#include <opencv2/core.hpp>

#include "algo/core/background_job.h"

namespace diminish {

class SpareImage {
 public:
  SpareImage();
  // A copy of `image` that owns its pixels: in the spare buffer when that has its size and type
  // (else a clone); then the worker starts making the next spare of this size and type.
  cv::Mat copyOf(const cv::Mat& image);
  // How many copies went into a spare made ahead (the rest were clones).
  size_t spareCopies() const { return spare_copies_; }

 private:
  cv::Size size_;
  int type_ = -1;
  cv::Mat next_;
  size_t spare_copies_ = 0;
  BackgroundJob job_;  // last: its thread starts once the rest exists
};

}  // namespace diminish
