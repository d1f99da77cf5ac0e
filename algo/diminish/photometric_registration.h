// Photometric registration (section 5): per-vertex RGB colour ratios between the live frame and
// the IBR image, measured on w x w patches around the projected vertices in the surroundings of
// the ROI (eq. 5, read as the ratio of the two patch sums per channel) and carried into the ROI,
// where the object hides the scene, as the 1/d-weighted average of the fan neighbours (eq. 6).
// The ratios feed the next frame's IBR (IbrRenderer::setColourRatios).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "algo/core/camera_intrinsics.h"
#include "algo/core/pose.h"
#include "algo/model/textured_model.h"

namespace diminish {

struct PhotometricOptions {
  int patch = 15;              // w: odd, >= 1
  double smoothing = 0.8;      // weight of the new measurement, (0, 1]; 0.8 tracked a lighting change best in `diminish eval`
  double min_patch_mean = 8;   // a channel whose IBR patch is darker than this (mean grey level) is not measured
  double min_ratio = 0.25, max_ratio = 4.0;  // the ratios are clamped to this range
  double depth_tolerance = 0.03;  // a vertex is visible when the IBR depth at it is within this fraction of its z
  // Eq. 6 sweeps per frame (>= 1). One carries the border's values one ring inward and then the rings relax
  // towards the smooth (harmonic) fill slowly; a few more cost microseconds and let a ROI a few rings deep follow
  // the measurements within a few frames.
  int propagation_sweeps = 4;
};

class PhotometricRegistration {
 public:
  // Throws std::invalid_argument naming the bad option.
  explicit PhotometricRegistration(const PhotometricOptions& options = {});
  // vertices + fans; ratios start from model.colour_ratios or (1,1,1). Fans are built from the triangles when the
  // model has none. Throws std::invalid_argument on a model whose fans or ratios do not match its vertices.
  void setModel(const TexturedModel& model);
  // One frame: ibr_bgra/ibr_depth were drawn at `pose` through the pinhole `view` WITH the current ratios applied, so
  // a measured live/IBR patch-sum ratio is a residual: ratio <- ratio * residual (smoothed). Vertices visible (depth
  // test against ibr_depth), patch inside the image, covered by the IBR, and wholly outside roi_mask (CV_8U non-zero
  // = inside) are measured; vertices inside the ROI (or unmeasurable) get eq. 6 from their fan neighbours (so values
  // propagate inward frame by frame). Patch sums through integral images; no allocation once sizes settle.
  //
  // Smoothed: ratio <- ratio * (1 - smoothing + smoothing * residual), then clamped. Channels are measured on their
  // own (a channel too dark in the IBR patch is propagated instead). Eq. 6 runs after the measurements as in-place
  // (Gauss-Seidel) sweeps over the unmeasured channels, in breadth-first order from the fully measured vertices (then
  // vertices no measurement reaches, in index order). "Covered" means the IBR alpha is 255 over
  // the whole patch. An empty roi_mask means no ROI. live CV_8UC3, ibr CV_8UC4, depth CV_32F, mask CV_8U, all of the
  // view's size; otherwise std::invalid_argument (std::logic_error before setModel).
  void update(const cv::Mat& live_bgr, const cv::Mat& ibr_bgra, const cv::Mat& ibr_depth, const cv::Mat& roi_mask,
              const WorldToCamera& pose, const CameraIntrinsics& view);
  const std::vector<ColourRatio>& ratios() const { return ratios_; }  // one per vertex (R, G, B); pass to IbrRenderer::setColourRatios
  void reset();  // back to the model's ratios (or ones)
  // measured: vertices whose three channels were measured in the last update; propagated: the others (eq. 6 for at
  // least one channel). measured + propagated = vertex count.
  struct Stats {
    size_t measured = 0, propagated = 0;
  };
  const Stats& stats() const { return stats_; }
  // Per vertex, the channels the last update measured: bit 0 R, bit 1 G, bit 2 B (7 = all).
  const std::vector<uint8_t>& measuredChannels() const { return measured_; }
  const PhotometricOptions& options() const { return options_; }

 private:
  PhotometricOptions options_;
  bool model_set_ = false;
  std::vector<Eigen::Vector3f> vertices_;
  std::vector<ColourRatio> initial_, ratios_;
  // Fan neighbours in one array: vertex v's are [neighbour_begin_[v], neighbour_begin_[v + 1]), weight 1 / d.
  std::vector<uint32_t> neighbour_begin_, neighbours_;
  std::vector<float> neighbour_weights_;
  std::vector<uint8_t> measured_, visited_;
  std::vector<uint32_t> order_;  // this frame's eq. 6 order: measured vertices first, then breadth-first
  cv::Mat live_sum_, ibr_sum_, roi_sum_;  // integral images, CV_32S
  Stats stats_;
};

}  // namespace diminish
