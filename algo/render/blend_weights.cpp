#include "algo/render/blend_weights.h"

#include <algorithm>

namespace diminish {

// (1)
float angularWeight(const Eigen::Vector3f& p, const Eigen::Vector3f& t_i, const Eigen::Vector3f& t_cur) {
  return (t_i - p).normalized().dot((t_cur - p).normalized());
}

// (2)
float resolutionWeight(const Eigen::Vector3f& p, const Eigen::Vector3f& t_i, const Eigen::Vector3f& t_cur) {
  const float to_camera = (p - t_i).norm();
  const float to_current = (p - t_cur).norm();
  return std::max(0.0f, 1.0f - (to_camera - to_current) / to_camera);
}

// (3)
float fieldOfViewWeight(const Eigen::Vector3f& r_i, const Eigen::Vector3f& r_cur, float v_min) {
  return std::max(v_min, std::min(1.0f, r_i.dot(r_cur)));
}

// (4)
float combinedWeight(float w_ang, float w_res, float w_fov, const BlendWeightParams& params) {
  return (params.alpha * w_ang + params.beta * w_res) * params.gamma * w_fov;
}

std::string weightingName(Weighting weighting) { return weighting == Weighting::Paper ? "paper" : "relative"; }

float blendWeight(const Eigen::Vector3f& p, const WeightCamera& camera, const WeightCamera& current,
                  const BlendWeightParams& params) {
  return combinedWeight(angularWeight(p, camera.centre, current.centre), resolutionWeight(p, camera.centre, current.centre),
                        fieldOfViewWeight(camera.axis, current.axis, params.v_min), params);
}

namespace {

void renormalised(const float* weights, int count, float* out) {
  float sum = 0;
  for (int j = 0; j < count; ++j) sum += weights[j];
  for (int j = 0; j < count; ++j) out[j] = sum > 0 ? weights[j] / sum : 0.0f;
}

}  // namespace

void relativeBlendWeights(const float* weights, int count, float excluded, const BlendWeightParams& params, float* out) {
  const float w_self = (params.alpha + params.beta) * params.gamma;
  if (!(w_self > 0)) return renormalised(weights, count, out);
  const auto shortfall = [&](float w) { return std::max(kCoincidentShortfall, 1.0f - w / w_self); };
  const float cut_off = excluded > 0 ? shortfall(excluded) : 0.0f;  // 0: no camera left out
  float sum = 0;
  for (int j = 0; j < count; ++j) {
    const float pi = shortfall(weights[j]);
    out[j] = cut_off > 0 ? std::max(0.0f, 1.0f - pi / cut_off) / pi : 1.0f / pi;
    sum += out[j];
  }
  if (!(sum > 0)) return renormalised(weights, count, out);  // every camera ties with the one left out
  for (int j = 0; j < count; ++j) out[j] /= sum;
}

void fanBlendWeights(const float* weights, int count, float excluded, const BlendWeightParams& params, float* out) {
  if (params.weighting == Weighting::Relative) relativeBlendWeights(weights, count, excluded, params, out);
  else renormalised(weights, count, out);
}

}  // namespace diminish
