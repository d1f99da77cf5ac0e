#include "algo/diminish/compositor.h"

#include <cmath>
#include <stdexcept>
#include <string>

#include <opencv2/imgproc.hpp>

#include "algo/diminish/roi.h"

namespace diminish {

namespace {

// x / 255 rounded, exact for 0 <= x <= 255 * 255.
inline int div255(int x) { return (x + 128 + ((x + 128) >> 8)) >> 8; }

cv::Rect grown(const cv::Rect& r, int by, const cv::Size& size) {
  return cv::Rect(r.x - by, r.y - by, r.width + 2 * by, r.height + 2 * by) & cv::Rect(cv::Point(), size);
}

cv::Rect unite(const cv::Rect& a, const cv::Rect& b) {
  if (a.empty()) return b;
  if (b.empty()) return a;
  return a | b;
}

// (Re)allocates `m` as zeros when its size changed; else clears only `stale`, the part written last time.
void clearBuffer(cv::Mat& m, const cv::Size& size, const cv::Rect& stale) {
  if (m.size() != size || m.type() != CV_8U) {
    m.create(size, CV_8U);
    m.setTo(0);
  } else if (!stale.empty()) {
    m(stale).setTo(0);
  }
}

}  // namespace

void RoiCompositor::setBlurRadius(int pixels) {
  if (pixels < 0) throw std::invalid_argument("the ROI blur radius must be >= 0 pixels, not " + std::to_string(pixels));
  blur_radius_ = pixels;
}

void RoiCompositor::buildMask(const std::vector<Roi>& rois, const WorldToCamera& pose, const CameraIntrinsics& view) {
  if (const std::string error = view.validationError(); !error.empty())
    throw std::invalid_argument("ROI mask: bad view intrinsics: " + error);
  const cv::Size size(view.width, view.height);
  const bool same_size = mask_.size() == size;
  // Everything written last frame lies inside its blend bounds.
  const cv::Rect stale = same_size ? blend_bounds_ : cv::Rect();
  clearBuffer(mask_, size, stale);
  clearBuffer(dilated_, size, stale);
  clearBuffer(alpha_, size, stale);
  roi_bounds_ = blend_bounds_ = cv::Rect();
  empty_ = true;

  for (const Roi& roi : rois) {
    cv::Rect filled;
    if (rasterizeRoi(roi, pose, view, mask_, filled)) roi_bounds_ = unite(roi_bounds_, filled);
  }
  if (roi_bounds_.empty()) return;
  empty_ = false;

  const int r = blur_radius_;
  blend_bounds_ = grown(roi_bounds_, 2 * r, size);
  if (r == 0) {
    mask_(roi_bounds_).copyTo(alpha_(roi_bounds_));
    mask_(roi_bounds_).copyTo(dilated_(roi_bounds_));
    return;
  }
  // Dilating by r first makes every box of side 2r + 1 centred on a mask pixel lie wholly in the
  // dilated mask: alpha is exactly 255 over the ROI and the fade lies outside it.
  const cv::Rect dilate_bounds = grown(roi_bounds_, r, size);
  cv::Mat dilated = dilated_(dilate_bounds);  // mask_ is 0 around the bounds: the same as dilating it whole
  morphology_.dilate(mask_(dilate_bounds), dilated, r);
  // Replicating the border keeps alpha at 255 where the ROI touches the image's edge. What
  // cv::blur computes, on kept buffers (cv::blur builds a filter engine, and allocates, each call).
  cv::Mat alpha = alpha_(blend_bounds_);
  box_filter_.meanReplicate(dilated_(blend_bounds_), alpha, r);
}

void RoiCompositor::checkImages(const cv::Mat& live_bgr, const cv::Mat& ibr_bgra, const char* who) const {
  if (mask_.empty()) throw std::logic_error(std::string(who) + " before buildMask");
  if (live_bgr.type() != CV_8UC3) throw std::invalid_argument(std::string(who) + ": the live image must be CV_8UC3 (BGR)");
  if (ibr_bgra.type() != CV_8UC4) throw std::invalid_argument(std::string(who) + ": the IBR image must be CV_8UC4 (BGRA)");
  if (live_bgr.size() != mask_.size() || ibr_bgra.size() != mask_.size())
    throw std::invalid_argument(std::string(who) + ": the live image is " + std::to_string(live_bgr.cols) + "x" +
                                std::to_string(live_bgr.rows) + ", the IBR image " + std::to_string(ibr_bgra.cols) + "x" +
                                std::to_string(ibr_bgra.rows) + ", the mask's view " + std::to_string(mask_.cols) + "x" +
                                std::to_string(mask_.rows));
}

void RoiCompositor::composite(const cv::Mat& live_bgr, const cv::Mat& ibr_bgra, cv::Mat& out_bgr) {
  checkImages(live_bgr, ibr_bgra, "composite");
  if (out_bgr.data != live_bgr.data) live_bgr.copyTo(out_bgr);
  if (empty_) return;
  const cv::Rect& b = blend_bounds_;
  for (int y = b.y; y < b.y + b.height; ++y) {
    const uint8_t* alpha = alpha_.ptr<uint8_t>(y);
    const cv::Vec4b* ibr = ibr_bgra.ptr<cv::Vec4b>(y);
    const cv::Vec3b* live = live_bgr.ptr<cv::Vec3b>(y);
    cv::Vec3b* out = out_bgr.ptr<cv::Vec3b>(y);
    for (int x = b.x; x < b.x + b.width; ++x) {
      const int a = alpha[x], coverage = ibr[x][3];
      if (a == 0 || coverage == 0) continue;
      const int w = coverage == 255 ? a : div255(a * coverage);
      const cv::Vec3b l = live[x];
      for (int c = 0; c < 3; ++c) out[x][c] = static_cast<uint8_t>(div255(ibr[x][c] * w + l[c] * (255 - w)));
    }
  }
}

RoiCompositor::Residual RoiCompositor::surroundResidual(const cv::Mat& live_bgr, const cv::Mat& ibr_bgra, int ring_px,
                                                        int threshold) {
  checkImages(live_bgr, ibr_bgra, "surroundResidual");
  if (ring_px < 1) throw std::invalid_argument("the residual ring must be at least 1 pixel wide, not " + std::to_string(ring_px));
  if (threshold < 0) throw std::invalid_argument("the residual threshold must be >= 0 grey levels");
  const cv::Size size = mask_.size();
  const bool same_size = ring_.size() == size;
  clearBuffer(outer_, size, same_size ? ring_bounds_ : cv::Rect());
  clearBuffer(ring_, size, same_size ? ring_bounds_ : cv::Rect());
  ring_bounds_ = cv::Rect();
  Residual result;
  if (empty_) return result;

  // Alpha reaches 2r from the mask; the ring is the next ring_px pixels.
  const int outer_radius = 2 * blur_radius_ + ring_px;
  ring_bounds_ = grown(roi_bounds_, outer_radius, size);
  cv::Mat outer = outer_(ring_bounds_);
  morphology_.dilate(mask_(ring_bounds_), outer, outer_radius);

  double sum = 0;
  size_t outliers = 0;
  const cv::Rect& b = ring_bounds_;
  for (int y = b.y; y < b.y + b.height; ++y) {
    const uint8_t* outer = outer_.ptr<uint8_t>(y);
    const uint8_t* alpha = alpha_.ptr<uint8_t>(y);
    const cv::Vec4b* ibr = ibr_bgra.ptr<cv::Vec4b>(y);
    const cv::Vec3b* live = live_bgr.ptr<cv::Vec3b>(y);
    uint8_t* ring = ring_.ptr<uint8_t>(y);
    for (int x = b.x; x < b.x + b.width; ++x) {
      if (!outer[x] || alpha[x] || !ibr[x][3]) continue;
      ring[x] = 255;
      const double live_grey = 0.114 * live[x][0] + 0.587 * live[x][1] + 0.299 * live[x][2];
      const double ibr_grey = 0.114 * ibr[x][0] + 0.587 * ibr[x][1] + 0.299 * ibr[x][2];
      const double difference = std::abs(live_grey - ibr_grey);
      sum += difference;
      if (difference > threshold) ++outliers;
      ++result.pixels;
    }
  }
  if (result.pixels) {
    result.mean_abs = sum / static_cast<double>(result.pixels);
    result.outlier_fraction = static_cast<double>(outliers) / static_cast<double>(result.pixels);
  }

  // Local zero-mean normalised cross-correlation over the ring's bounding box (9x9 windows), in
  // views of frame-sized buffers: the box changes size every frame, the buffers do not.
  const cv::Rect& box = ring_bounds_;
  const cv::Rect corner(0, 0, box.width, box.height);
  const auto view = [&](cv::Mat& buffer) {
    buffer.create(size, CV_32F);
    return buffer(corner);
  };
  cv::Mat live_grey = view(live_grey_), ibr_grey = view(ibr_grey_), product = view(product_), mean_live = view(mean_live_),
          mean_ibr = view(mean_ibr_), mean_ll = view(mean_ll_), mean_ii = view(mean_ii_), mean_li = view(mean_li_);
  for (int y = 0; y < box.height; ++y) {
    const cv::Vec4b* ibr = ibr_bgra.ptr<cv::Vec4b>(box.y + y) + box.x;
    const cv::Vec3b* live = live_bgr.ptr<cv::Vec3b>(box.y + y) + box.x;
    float* lg = live_grey.ptr<float>(y);
    float* ig = ibr_grey.ptr<float>(y);
    for (int x = 0; x < box.width; ++x) {
      lg[x] = 0.114f * live[x][0] + 0.587f * live[x][1] + 0.299f * live[x][2];
      ig[x] = 0.114f * ibr[x][0] + 0.587f * ibr[x][1] + 0.299f * ibr[x][2];
    }
  }
  constexpr int kWindowRadius = 4;  // 9x9
  box_filter_.apply(live_grey, mean_live, kWindowRadius, true);
  box_filter_.apply(ibr_grey, mean_ibr, kWindowRadius, true);
  cv::multiply(live_grey, live_grey, product);
  box_filter_.apply(product, mean_ll, kWindowRadius, true);
  cv::multiply(ibr_grey, ibr_grey, product);
  box_filter_.apply(product, mean_ii, kWindowRadius, true);
  cv::multiply(live_grey, ibr_grey, product);
  box_filter_.apply(product, mean_li, kWindowRadius, true);
  size_t changed = 0;
  constexpr float kMinVariance = 16.0f;  // (4 grey levels)^2
  for (int y = 0; y < box.height; ++y) {
    const uint8_t* ring = ring_.ptr<uint8_t>(box.y + y) + box.x;
    const float *ml = mean_live.ptr<float>(y), *mi = mean_ibr.ptr<float>(y), *ll = mean_ll.ptr<float>(y),
                *ii = mean_ii.ptr<float>(y), *li = mean_li.ptr<float>(y);
    for (int x = 0; x < box.width; ++x) {
      if (!ring[x]) continue;
      const float var_l = ll[x] - ml[x] * ml[x], var_i = ii[x] - mi[x] * mi[x];
      if (var_l < kMinVariance && var_i < kMinVariance) continue;
      ++result.textured;
      const float cov = li[x] - ml[x] * mi[x];
      const float ncc = cov / std::sqrt(std::max(var_l, 1.0f) * std::max(var_i, 1.0f));
      if (ncc < 0.5f) ++changed;
    }
  }
  if (result.textured) result.structure_change = static_cast<double>(changed) / static_cast<double>(result.textured);
  return result;
}

}  // namespace diminish
