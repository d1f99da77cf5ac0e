// Region blending across the border (section 4.2): the ROI cylinders' projection I_Mask is
// box-blurred into an alpha map and the IBR image is laid over the live frame with it, so that
// registration residuals along the border fade instead of showing as an edge. Also the check
// that the model still matches the scene around the ROI.
#pragma once

#include <cstddef>
#include <vector>

#include <opencv2/core.hpp>

#include "algo/core/box_filter.h"
#include "algo/core/square_morphology.h"
#include "algo/core/camera_intrinsics.h"
#include "algo/core/pose.h"
#include "algo/model/textured_model.h"

namespace diminish {

class RoiCompositor {
 public:
  void setBlurRadius(int pixels);   // box blur of the union mask (default 8); >= 0, else std::invalid_argument
  int blurRadius() const { return blur_radius_; }
  // The union of the ROIs' projections, dilated by the blur radius so alpha is 1 over the whole ROI, then box-blurred.
  // Alpha is therefore 255 on every mask pixel and 0 beyond twice the blur radius (Chebyshev distance) from the
  // mask. Work is limited to the ROIs' bounding box plus that margin. Throws what rasterizeRoi throws.
  void buildMask(const std::vector<Roi>& rois, const WorldToCamera& pose, const CameraIntrinsics& view);
  // out = alpha * ibr + (1 - alpha) * live; where the IBR has no coverage (alpha channel 0) the live pixel stays.
  // live_bgr CV_8UC3, ibr_bgra CV_8UC4 of the same size. No allocation once sizes settle.
  // The IBR's own alpha scales the blend (alpha * ibr_alpha / 255), so partial coverage blends partially. `out_bgr`
  // may be `live_bgr` itself. Images of another size or type than the mask's view throw std::invalid_argument.
  void composite(const cv::Mat& live_bgr, const cv::Mat& ibr_bgra, cv::Mat& out_bgr);
  const cv::Mat& mask() const { return mask_; }    // CV_8U 255 inside the union (undilated)
  const cv::Mat& alpha() const { return alpha_; }  // CV_8U, 0..255 (255 = all IBR)
  bool empty() const { return empty_; }            // no ROI pixel in view this frame
  // Where mask, alpha and blending differ from zero: the ROIs' bounding box grown by twice the blur radius,
  // clipped to the image (empty when empty()).
  cv::Rect blendBounds() const { return blend_bounds_; }

  // Stale-model check: over a ring just outside the blended region where the IBR has coverage, the mean absolute
  // grey difference between live and (colour-corrected) IBR, and the fraction of ring pixels differing by more than
  // `threshold` grey levels; ring pixels counted.
  // The ring is the pixels with alpha 0 within `ring_px` (Chebyshev distance) of the blended region. Grey is
  // 0.299 R + 0.587 G + 0.114 B. All zero when the mask is empty.
  // structure_change: of the ring pixels where either image has texture (local standard deviation
  // above 4 grey levels in a 9x9 window), the fraction whose zero-mean normalised cross-correlation
  // between live and IBR in that window is below 0.5. It ignores gain and offset, so a lighting
  // change (which the colour ratios also absorb) leaves it low, while moved furniture raises it
  // even after the colour ratios have adapted to the new intensities.
  struct Residual {
    double mean_abs = 0, outlier_fraction = 0;
    size_t pixels = 0;
    double structure_change = 0;
    size_t textured = 0;
  };
  Residual surroundResidual(const cv::Mat& live_bgr, const cv::Mat& ibr_bgra, int ring_px = 16, int threshold = 40);
  const cv::Mat& ring() const { return ring_; }  // CV_8U 255 on the last surroundResidual's ring pixels (covered)

 private:
  void checkImages(const cv::Mat& live_bgr, const cv::Mat& ibr_bgra, const char* who) const;

  int blur_radius_ = 8;
  bool empty_ = true;
  cv::Mat mask_, dilated_, alpha_, outer_, ring_;
  cv::Mat live_grey_, ibr_grey_, product_, mean_live_, mean_ibr_, mean_ll_, mean_ii_, mean_li_;  // structure_change (frame-sized)
  BoxFilter box_filter_;
  cv::Rect roi_bounds_, blend_bounds_, ring_bounds_;
  SquareMorphology morphology_;  // square dilations on kept buffers (OpenCV's allocate every call)
};

}  // namespace diminish
