#include "algo/capture/spare_image.h"

namespace diminish {

SpareImage::SpareImage()
    : job_([this] {
        next_.create(size_, type_);
        next_.setTo(cv::Scalar::all(0));  // touches every page
      }) {}

cv::Mat SpareImage::copyOf(const cv::Mat& image) {
  job_.wait();
  cv::Mat copy;
  if (!next_.empty() && next_.size() == image.size() && next_.type() == image.type()) {
    image.copyTo(next_);
    copy = next_;
    ++spare_copies_;
  } else {
    copy = image.clone();
  }
  next_ = cv::Mat();  // the copy owns that buffer now: the worker makes a new one
  size_ = image.size();
  type_ = image.type();
  job_.start();
  return copy;
}

}  // namespace diminish
