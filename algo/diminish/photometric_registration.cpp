#include "algo/diminish/photometric_registration.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include <opencv2/imgproc.hpp>

namespace diminish {

namespace {

std::string sizeText(const cv::Mat& m) { return std::to_string(m.cols) + "x" + std::to_string(m.rows); }

// Sum over the rectangle [x0, x1) x [y0, y1) of an integral image.
template <typename Vec>
inline Vec boxSum(const cv::Mat& integral, int x0, int y0, int x1, int y1) {
  const Vec* top = integral.ptr<Vec>(y0);
  const Vec* bottom = integral.ptr<Vec>(y1);
  return bottom[x1] - bottom[x0] - top[x1] + top[x0];
}

}  // namespace

PhotometricRegistration::PhotometricRegistration(const PhotometricOptions& options) : options_(options) {
  const auto bad = [](const std::string& what) { throw std::invalid_argument("photometric registration: " + what); };
  if (options.patch < 1 || options.patch % 2 == 0) bad("the patch size must be odd and >= 1, not " + std::to_string(options.patch));
  if (!(options.smoothing > 0 && options.smoothing <= 1)) bad("the smoothing (weight of a new measurement) must be in (0, 1]");
  if (!(options.min_patch_mean >= 0) || !std::isfinite(options.min_patch_mean)) bad("the minimum patch mean must be >= 0");
  if (!(options.min_ratio > 0) || !(options.max_ratio >= options.min_ratio) || !std::isfinite(options.max_ratio))
    bad("the ratio range must satisfy 0 < min_ratio <= max_ratio < infinity");
  if (!(options.depth_tolerance > 0) || !std::isfinite(options.depth_tolerance)) bad("the depth tolerance must be positive");
  if (options.propagation_sweeps < 1) bad("at least one propagation sweep per frame is needed");
}

void PhotometricRegistration::setModel(const TexturedModel& model) {
  const size_t n = model.vertices.size();
  if (!model.colour_ratios.empty() && model.colour_ratios.size() != n)
    throw std::invalid_argument("photometric registration: " + std::to_string(model.colour_ratios.size()) +
                                " colour ratios for " + std::to_string(n) + " vertices");
  std::vector<TriangleFan> built;
  const std::vector<TriangleFan>* fans = &model.fans;
  if (model.fans.empty()) {
    for (const Triangle& t : model.triangles)
      for (uint32_t v : t)
        if (v >= n) throw std::invalid_argument("photometric registration: a triangle indexes vertex " + std::to_string(v) +
                                                " of " + std::to_string(n));
    built = buildTriangleFans(model.triangles, n);
    fans = &built;
  }
  if (fans->size() != n)
    throw std::invalid_argument("photometric registration: " + std::to_string(fans->size()) + " triangle fans for " +
                                std::to_string(n) + " vertices");

  vertices_ = model.vertices;
  neighbour_begin_.assign(1, 0);
  neighbours_.clear();
  neighbour_weights_.clear();
  // Fans may come in any order: index them by their centre.
  std::vector<const TriangleFan*> fan_of(n, nullptr);
  for (const TriangleFan& fan : *fans) {
    if (fan.centre >= n) throw std::invalid_argument("photometric registration: a fan is centred on a missing vertex");
    fan_of[fan.centre] = &fan;
  }
  for (size_t v = 0; v < n; ++v) {
    if (fan_of[v]) {
      for (uint32_t k : fan_of[v]->neighbours) {
        if (k >= n) throw std::invalid_argument("photometric registration: a fan names missing vertex " + std::to_string(k));
        const float d = (model.vertices[k] - model.vertices[v]).norm();
        // Coincident or broken vertices carry no distance to weigh by.
        if (k == v || !(d > 0) || !std::isfinite(d)) continue;
        neighbours_.push_back(k);
        neighbour_weights_.push_back(1.0f / d);
      }
    }
    neighbour_begin_.push_back(static_cast<uint32_t>(neighbours_.size()));
  }
  initial_ = model.colour_ratios.empty() ? std::vector<ColourRatio>(n, ColourRatio::Ones()) : model.colour_ratios;
  model_set_ = true;
  reset();
}

void PhotometricRegistration::reset() {
  ratios_ = initial_;
  measured_.assign(initial_.size(), 0);
  visited_.assign(initial_.size(), 0);
  order_.clear();
  order_.reserve(initial_.size());
  stats_ = {};
}

void PhotometricRegistration::update(const cv::Mat& live_bgr, const cv::Mat& ibr_bgra, const cv::Mat& ibr_depth,
                                     const cv::Mat& roi_mask, const WorldToCamera& pose, const CameraIntrinsics& view) {
  if (!model_set_) throw std::logic_error("photometric registration: update before setModel");
  const auto bad = [](const std::string& what) { throw std::invalid_argument("photometric registration: " + what); };
  if (const std::string error = view.validationError(); !error.empty()) bad("bad view intrinsics: " + error);
  if (live_bgr.type() != CV_8UC3) bad("the live image must be CV_8UC3 (BGR)");
  if (ibr_bgra.type() != CV_8UC4) bad("the IBR image must be CV_8UC4 (BGRA)");
  if (ibr_depth.type() != CV_32F) bad("the IBR depth must be CV_32F");
  if (!roi_mask.empty() && roi_mask.type() != CV_8U) bad("the ROI mask must be CV_8U");
  const cv::Size size(view.width, view.height);
  if (live_bgr.size() != size || ibr_bgra.size() != size || ibr_depth.size() != size || (!roi_mask.empty() && roi_mask.size() != size))
    bad("the images must all be the view's size (" + std::to_string(view.width) + "x" + std::to_string(view.height) +
        "): live " + sizeText(live_bgr) + ", IBR " + sizeText(ibr_bgra) + ", depth " + sizeText(ibr_depth) + ", ROI mask " +
        sizeText(roi_mask));

  cv::integral(live_bgr, live_sum_, CV_32S);
  cv::integral(ibr_bgra, ibr_sum_, CV_32S);
  const bool has_roi = !roi_mask.empty();
  if (has_roi) cv::integral(roi_mask, roi_sum_, CV_32S);

  const int half = options_.patch / 2;
  const int area = options_.patch * options_.patch;
  const int full_coverage = 255 * area;
  const double min_sum = options_.min_patch_mean * area;
  const double s = options_.smoothing;
  const Eigen::Matrix3f rotation = pose.rotation.cast<float>();
  const Eigen::Vector3f translation = pose.translation.cast<float>();
  const size_t n = vertices_.size();
  stats_ = {};

  for (size_t v = 0; v < n; ++v) {
    measured_[v] = 0;
    const Eigen::Vector3f p = rotation * vertices_[v] + translation;
    if (!(p.z() > 0)) continue;
    const double u = view.fx * p.x() / p.z() + view.cx, w = view.fy * p.y() / p.z() + view.cy;
    // In floating point first: a vertex near the camera plane projects anywhere, NaN included.
    if (!(u > half - 0.5 && w > half - 0.5 && u < size.width - half - 0.5 && w < size.height - half - 0.5)) continue;
    const int x = static_cast<int>(std::lround(u)), y = static_cast<int>(std::lround(w));
    if (x - half < 0 || y - half < 0 || x + half >= size.width || y + half >= size.height) continue;
    // Visible: the IBR's nearest surface at the vertex is the vertex itself.
    const float depth = ibr_depth.at<float>(y, x);
    if (!(depth > 0) || std::abs(depth - p.z()) > options_.depth_tolerance * p.z()) continue;
    const int x0 = x - half, y0 = y - half, x1 = x + half + 1, y1 = y + half + 1;
    if (has_roi && boxSum<int>(roi_sum_, x0, y0, x1, y1) != 0) continue;
    const cv::Vec4i ibr = boxSum<cv::Vec4i>(ibr_sum_, x0, y0, x1, y1);
    if (ibr[3] != full_coverage) continue;
    const cv::Vec3i live = boxSum<cv::Vec3i>(live_sum_, x0, y0, x1, y1);
    for (int c = 0; c < 3; ++c) {  // image channels B, G, R; ratios R, G, B
      if (ibr[c] < min_sum || ibr[c] <= 0) continue;
      const int k = 2 - c;
      const double residual = static_cast<double>(live[c]) / ibr[c];
      const double ratio = ratios_[v][k] * (1.0 - s + s * residual);
      ratios_[v][k] = static_cast<float>(std::clamp(ratio, options_.min_ratio, options_.max_ratio));
      measured_[v] |= static_cast<uint8_t>(1u << k);
    }
  }

  // Eq. 6 in place, in breadth-first order from the measured vertices: a sweep carries values
  // from the border of the ROI inward ring by ring (each ring averages the rings outside it,
  // already updated, with the ones inside it, not yet), and in-place sweeps never oscillate as
  // simultaneous updates can.
  order_.clear();
  for (size_t v = 0; v < n; ++v) {
    visited_[v] = measured_[v] == 7;
    if (visited_[v]) order_.push_back(static_cast<uint32_t>(v));
  }
  stats_.measured = order_.size();
  for (size_t head = 0; head < order_.size(); ++head) {
    const uint32_t v = order_[head];
    for (uint32_t i = neighbour_begin_[v]; i < neighbour_begin_[v + 1]; ++i)
      if (!visited_[neighbours_[i]]) {
        visited_[neighbours_[i]] = 1;
        order_.push_back(neighbours_[i]);
      }
  }
  for (size_t v = 0; v < n; ++v)  // parts of the mesh no measurement reaches
    if (!visited_[v]) order_.push_back(static_cast<uint32_t>(v));
  stats_.propagated = n - stats_.measured;

  for (int sweep = 0; sweep < options_.propagation_sweeps; ++sweep) {
    for (size_t index = stats_.measured; index < n; ++index) {
      const uint32_t v = order_[index];
      const uint32_t begin = neighbour_begin_[v], end = neighbour_begin_[v + 1];
      if (begin == end) continue;  // an isolated vertex keeps its value
      Eigen::Vector3f sum = Eigen::Vector3f::Zero();
      float weights = 0;
      for (uint32_t i = begin; i < end; ++i) {
        sum += neighbour_weights_[i] * ratios_[neighbours_[i]];
        weights += neighbour_weights_[i];
      }
      for (int k = 0; k < 3; ++k)
        if (!(measured_[v] & (1u << k))) ratios_[v][k] = sum[k] / weights;
    }
  }
}

}  // namespace diminish
