#include "algo/eval/dr_metrics.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include <opencv2/imgproc.hpp>
#include <opencv2/photo.hpp>

namespace diminish::eval {

namespace {

constexpr double kPeak = 255.0;
constexpr double kC1 = (0.01 * kPeak) * (0.01 * kPeak), kC2 = (0.03 * kPeak) * (0.03 * kPeak);
constexpr int kSsimRadius = 5;  // the 11x11 window

bool isGreyOrBgr(const cv::Mat& m) { return m.type() == CV_8UC1 || m.type() == CV_8UC3; }

std::string sizeText(const cv::Mat& m) { return std::to_string(m.cols) + "x" + std::to_string(m.rows); }

double psnrOf(double squared_error, size_t samples) {
  if (samples == 0) return 0;
  const double mse = squared_error / double(samples);
  if (mse <= 0) return kPsnrCapDb;
  return std::min(kPsnrCapDb, 10.0 * std::log10(kPeak * kPeak / mse));
}

}  // namespace

void RestorationScorer::add(const cv::Mat& output, const cv::Mat& truth, const cv::Mat& mask) {
  if (!isGreyOrBgr(output) || !isGreyOrBgr(truth))
    throw std::invalid_argument("RestorationScorer: output and truth must be CV_8UC1 or CV_8UC3 images");
  if (mask.type() != CV_8UC1) throw std::invalid_argument("RestorationScorer: the mask must be CV_8UC1");
  if (output.size() != truth.size() || mask.size() != truth.size())
    throw std::invalid_argument("RestorationScorer: sizes differ (output " + sizeText(output) + ", truth " +
                                sizeText(truth) + ", mask " + sizeText(mask) + ")");
  ++frames_;
  const cv::Rect box = cv::boundingRect(mask);
  if (box.empty()) return;

  // Grey versions for SSIM, and for the MSE when either image is grey. Converted into members,
  // never into a header that might share a caller's pixels.
  auto greyOf = [](const cv::Mat& image, cv::Mat& buffer) -> const cv::Mat& {
    if (image.channels() == 1) return image;
    cv::cvtColor(image, buffer, cv::COLOR_BGR2GRAY);
    return buffer;
  };
  const cv::Mat& out_grey = greyOf(output, output_grey_);
  const cv::Mat& truth_grey = greyOf(truth, truth_grey_);
  const bool colour = output.channels() == 3 && truth.channels() == 3;

  for (int v = box.y; v < box.y + box.height; ++v) {
    const auto* m_row = mask.ptr<uint8_t>(v);
    const auto* o_row = colour ? output.ptr<uint8_t>(v) : out_grey.ptr<uint8_t>(v);
    const auto* t_row = colour ? truth.ptr<uint8_t>(v) : truth_grey.ptr<uint8_t>(v);
    const int channels = colour ? 3 : 1;
    for (int u = box.x; u < box.x + box.width; ++u) {
      double sq = 0;
      for (int c = 0; c < channels; ++c) {
        const double e = double(o_row[channels * u + c]) - double(t_row[channels * u + c]);
        sq += e * e;
      }
      squared_error_box_ += sq;
      samples_box_ += channels;
      if (m_row[u]) {
        squared_error_mask_ += sq;
        samples_mask_ += channels;
      }
    }
  }

  // SSIM on the box grown by the window radius, so that every box pixel sees the same neighbourhood
  // it would in the whole image (the window reflects only at the image's border). In double:
  // E[x^2] - mu^2 in float is off by ~1e-3, a visible error next to C2.
  const cv::Rect padded =
      cv::Rect(box.x - kSsimRadius, box.y - kSsimRadius, box.width + 2 * kSsimRadius, box.height + 2 * kSsimRadius) &
      cv::Rect(0, 0, mask.cols, mask.rows);
  out_grey(padded).convertTo(x_, CV_64F);
  truth_grey(padded).convertTo(y_, CV_64F);
  cv::multiply(x_, x_, xx_);
  cv::multiply(y_, y_, yy_);
  cv::multiply(x_, y_, xy_);
  const cv::Size window(2 * kSsimRadius + 1, 2 * kSsimRadius + 1);
  cv::GaussianBlur(x_, mu_x_, window, 1.5, 1.5, cv::BORDER_REFLECT);
  cv::GaussianBlur(y_, mu_y_, window, 1.5, 1.5, cv::BORDER_REFLECT);
  cv::GaussianBlur(xx_, e_xx_, window, 1.5, 1.5, cv::BORDER_REFLECT);
  cv::GaussianBlur(yy_, e_yy_, window, 1.5, 1.5, cv::BORDER_REFLECT);
  cv::GaussianBlur(xy_, e_xy_, window, 1.5, 1.5, cv::BORDER_REFLECT);
  for (int v = box.y; v < box.y + box.height; ++v) {
    const int pv = v - padded.y;
    const auto* m_row = mask.ptr<uint8_t>(v);
    const auto* mx = mu_x_.ptr<double>(pv);
    const auto* my = mu_y_.ptr<double>(pv);
    const auto* sxx = e_xx_.ptr<double>(pv);
    const auto* syy = e_yy_.ptr<double>(pv);
    const auto* sxy = e_xy_.ptr<double>(pv);
    for (int u = box.x; u < box.x + box.width; ++u) {
      const int pu = u - padded.x;
      const double mu1 = mx[pu], mu2 = my[pu];
      const double var1 = sxx[pu] - mu1 * mu1, var2 = syy[pu] - mu2 * mu2, cov = sxy[pu] - mu1 * mu2;
      const double ssim = ((2 * mu1 * mu2 + kC1) * (2 * cov + kC2)) /
                          ((mu1 * mu1 + mu2 * mu2 + kC1) * (var1 + var2 + kC2));
      ssim_sum_box_ += ssim;
      ++box_pixels_;
      if (m_row[u]) {
        ssim_sum_mask_ += ssim;
        ++mask_pixels_;
      }
    }
  }
}

RestorationScore RestorationScorer::result() const {
  RestorationScore score;
  score.frames = frames_;
  score.mask_pixels = mask_pixels_;
  if (mask_pixels_ == 0) return score;
  score.psnr_mask = psnrOf(squared_error_mask_, samples_mask_);
  score.psnr_box = psnrOf(squared_error_box_, samples_box_);
  score.ssim_mask = ssim_sum_mask_ / double(mask_pixels_);
  score.ssim_box = ssim_sum_box_ / double(box_pixels_);
  return score;
}

void inpaintBaseline(const cv::Mat& frame, const cv::Mat& mask, InpaintMethod method, cv::Mat& out, double radius) {
  if (frame.empty() || !isGreyOrBgr(frame))
    throw std::invalid_argument("inpaintBaseline: the frame must be a non-empty CV_8UC1 or CV_8UC3 image");
  if (mask.type() != CV_8UC1 || mask.size() != frame.size())
    throw std::invalid_argument("inpaintBaseline: the mask must be CV_8UC1 of the frame's size (" + sizeText(frame) +
                                "), got " + sizeText(mask));
  if (!std::isfinite(radius) || radius <= 0)
    throw std::invalid_argument("inpaintBaseline: radius " + std::to_string(radius) + " is not finite and positive");
  const int flag = method == InpaintMethod::Telea ? cv::INPAINT_TELEA : cv::INPAINT_NS;
  if (out.data == frame.data) {
    // cv::inpaint does not promise to work in place.
    const cv::Mat source = frame.clone();
    cv::inpaint(source, mask, out, radius, flag);
  } else {
    cv::inpaint(frame, mask, out, radius, flag);
  }
}

double objectPsnr(const cv::Mat& render, const cv::Mat& coverage, const cv::Mat& photo, double object_grey) {
  cv::Mat grey, object, diff;
  cv::cvtColor(photo, grey, cv::COLOR_BGR2GRAY);
  cv::threshold(grey, object, object_grey, 255, cv::THRESH_BINARY);
  cv::morphologyEx(object, object, cv::MORPH_OPEN, cv::getStructuringElement(cv::MORPH_ELLIPSE, {5, 5}));
  object &= coverage;
  const int n = cv::countNonZero(object);
  if (n == 0) return 0;
  cv::absdiff(render, photo, diff);
  diff.convertTo(diff, CV_32F);
  diff = diff.mul(diff);
  diff.setTo(cv::Scalar::all(0), object == 0);
  const cv::Scalar sum = cv::sum(diff);
  return 10 * std::log10(255.0 * 255.0 / std::max((sum[0] + sum[1] + sum[2]) / (3.0 * n), 1e-10));
}

}  // namespace diminish::eval
