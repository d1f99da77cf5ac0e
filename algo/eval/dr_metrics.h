// Scores of a diminished-reality restoration: the restored pixels inside the occluder's mask
// against the untouched frame, pooled over the held-out frames; and the OpenCV inpainting
// baselines the system is compared with on the same frames and masks.
#pragma once

#include <cstddef>

#include <opencv2/core.hpp>

namespace diminish::eval {

// PSNR of a perfect restoration is infinite; scores report this cap instead (and never more),
// so that tables and averages stay finite. 99 dB is an MSE below 8e-6 grey levels squared.
inline constexpr double kPsnrCapDb = 99.0;

// All zero when nothing was scored (mask_pixels == 0).
struct RestorationScore { double psnr_mask = 0, ssim_mask = 0, psnr_box = 0, ssim_box = 0; size_t mask_pixels = 0, frames = 0; };

// Accumulates over frames: PSNR from the pooled MSE over all frames' mask pixels (and over the masks' bounding boxes);
// SSIM (Gaussian 11x11, sigma 1.5, on grey; standard constants) averaged over the mask pixels / box pixels.
//
// PSNR = 10 log10(255^2 / MSE), capped at kPsnrCapDb; in colour the MSE is over the three channels.
// SSIM uses C1 = (0.01 * 255)^2, C2 = (0.03 * 255)^2 and the whole image around each pixel (the
// window reflects at the image border). `frames` counts the frames added, also those whose mask
// was empty (they add no pixels). add() throws std::invalid_argument on mismatched sizes or types.
// Buffers are members: scoring frames of one size allocates nothing after the first.
class RestorationScorer {
 public:
  void add(const cv::Mat& output, const cv::Mat& truth, const cv::Mat& mask);  // same size; grey or BGR (compared as grey if either is grey)
  RestorationScore result() const;

 private:
  double squared_error_mask_ = 0, squared_error_box_ = 0;  // sums over samples (pixels x channels)
  size_t samples_mask_ = 0, samples_box_ = 0;
  double ssim_sum_mask_ = 0, ssim_sum_box_ = 0;
  size_t mask_pixels_ = 0, box_pixels_ = 0, frames_ = 0;
  cv::Mat output_grey_, truth_grey_, x_, y_, xx_, yy_, xy_, mu_x_, mu_y_, e_xx_, e_yy_, e_xy_;
};

enum class InpaintMethod { Telea, NavierStokes };
// The OpenCV baselines (cv::inpaint, photo module) on the same frames and masks.
// `frame` CV_8UC1 or CV_8UC3, `mask` CV_8UC1 of its size (non-zero = to restore); `out` may be `frame`.
// Throws std::invalid_argument on bad input.
void inpaintBaseline(const cv::Mat& frame, const cv::Mat& mask, InpaintMethod method, cv::Mat& out, double radius = 5);

// PSNR of `photo` against a render (`render` BGR, `coverage` CV_8U, 255 where it has colour; both
// the photo's size) over the object pixels the render covers: grey above `object_grey` in the
// photo (Middlebury's black cloth is 20-35), opened with a 5x5 ellipse so that bright specks do
// not count. 10 log10(255^2 / max(MSE, 1e-10)), MSE over the three channels; 0 when no pixel counts.
double objectPsnr(const cv::Mat& render, const cv::Mat& coverage, const cv::Mat& photo, double object_grey = 40);

}  // namespace diminish::eval
