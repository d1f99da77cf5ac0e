#include "algo/core/subpixel_corners.h"

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <stdexcept>

namespace diminish {

void SubPixelCorners::refine(const cv::Mat& grey, std::vector<cv::Point2f>& corners, int half_window,
                             int max_iterations, double epsilon) {
  if (corners.empty()) return;
  const int w = half_window, side = 2 * w + 1, patch_side = side + 2;
  if (grey.type() != CV_8UC1 || w < 1 || grey.cols < 2 * w + 5 || grey.rows < 2 * w + 5 || max_iterations < 1)
    throw std::invalid_argument("SubPixelCorners: 8-bit grey larger than the window, a window of 1 or more");
  if (mask_for_ != w) {
    mask_.resize(size_t(side) * side);
    for (int i = 0; i < side; ++i)
      for (int j = 0; j < side; ++j) {
        const float y = float(i - w) / float(w), x = float(j - w) / float(w);
        mask_[size_t(i) * side + j] = std::exp(-y * y) * std::exp(-x * x);
      }
    mask_for_ = w;
  }
  patch_.resize(size_t(patch_side) * patch_side);
  const double epsilon2 = epsilon * epsilon;
  const int last_x = grey.cols - 1, last_y = grey.rows - 1;
  for (cv::Point2f& corner : corners) {
    const cv::Point2f start = corner;
    cv::Point2f at = corner;
    for (int iteration = 0; iteration < max_iterations; ++iteration) {
      // The patch around `at`, bilinear (every sample has the same fraction), edges replicated.
      const float fx = std::floor(at.x), fy = std::floor(at.y);
      const float ax = at.x - fx, ay = at.y - fy;
      const int x0 = int(fx) - (w + 1), y0 = int(fy) - (w + 1);
      const bool inside = x0 >= 0 && y0 >= 0 && x0 + patch_side < grey.cols && y0 + patch_side < grey.rows;
      for (int i = 0; i < patch_side; ++i) {
        const uchar* r0 = grey.ptr<uchar>(std::clamp(y0 + i, 0, last_y));
        const uchar* r1 = grey.ptr<uchar>(std::clamp(y0 + i + 1, 0, last_y));
        float* out = &patch_[size_t(i) * patch_side];
        if (inside) {  // most corners: no clamping
          const uchar *t = r0 + x0, *u = r1 + x0;
          for (int j = 0; j < patch_side; ++j) {
            const float top = t[j] + ax * float(t[j + 1] - t[j]);
            out[j] = top + ay * (u[j] + ax * float(u[j + 1] - u[j]) - top);
          }
          continue;
        }
        for (int j = 0; j < patch_side; ++j) {
          const int c0 = std::clamp(x0 + j, 0, last_x), c1 = std::clamp(x0 + j + 1, 0, last_x);
          const float top = r0[c0] + ax * float(r0[c1] - r0[c0]);
          const float bottom = r1[c0] + ax * float(r1[c1] - r1[c0]);
          out[j] = top + ay * (bottom - top);
        }
      }
      // Normal equations of sum over the window of mask * (g . (q - p))^2, p relative to `at`.
      double a = 0, b = 0, c = 0, bx = 0, by = 0;
      for (int i = 0; i < side; ++i) {
        const float* row = &patch_[size_t(i + 1) * patch_side + 1];
        const double py = i - w;
        for (int j = 0; j < side; ++j) {
          const double m = mask_[size_t(i) * side + j];
          const double gx = row[j + 1] - row[j - 1], gy = row[j + patch_side] - row[j - patch_side];
          const double gxx = gx * gx * m, gxy = gx * gy * m, gyy = gy * gy * m, px = j - w;
          a += gxx, b += gxy, c += gyy;
          bx += gxx * px + gxy * py;
          by += gxy * px + gyy * py;
        }
      }
      const double det = a * c - b * b;
      if (std::fabs(det) <= DBL_EPSILON * DBL_EPSILON) break;
      const cv::Point2f next(float(at.x + (c * bx - b * by) / det), float(at.y + (a * by - b * bx) / det));
      const double step2 = double(next.x - at.x) * (next.x - at.x) + double(next.y - at.y) * (next.y - at.y);
      at = next;
      if (at.x < 0 || at.y < 0 || at.x >= float(grey.cols) || at.y >= float(grey.rows) || step2 <= epsilon2) break;
    }
    // Moved further than the window: it did not converge on this corner.
    corner = (std::fabs(at.x - start.x) > float(w) || std::fabs(at.y - start.y) > float(w)) ? start : at;
  }
}

}  // namespace diminish
