// The blending weights of the paper's section 3.4, equations (1)-(4), read as the paper means them:
// t_i and t_cur are camera CENTRES in world coordinates (not the t of a world-to-camera transform)
// and r_i, r_cur are the cameras' unit optical axes in world coordinates (a dot product of rotation
// vectors would mean nothing).
#pragma once

#include <string>

#include <Eigen/Core>

#include "algo/core/pose.h"

namespace diminish {

// How a fan's top-k weights (4) become its blending weights.
enum class Weighting {
  Paper,     // (4) renormalised over the k cameras
  Relative,  // beyond the paper: relativeBlendWeights (the default; docs/rendering.md)
};
std::string weightingName(Weighting weighting);  // "paper", "relative"

struct BlendWeightParams {
  float alpha = 1.0f;  // weight of the angular term
  float beta = 1.0f;   // weight of the resolution term
  float gamma = 1.0f;  // overall scale of the field-of-view factor
  float v_min = 0.1f;  // floor of the field-of-view term
  Weighting weighting = Weighting::Relative;  // which cameras are chosen does not depend on it
};

// What equations (1)-(4) need of a camera.
struct WeightCamera {
  Eigen::Vector3f centre = Eigen::Vector3f::Zero();  // t: camera centre in world coordinates
  Eigen::Vector3f axis = Eigen::Vector3f::UnitZ();   // r: unit optical axis in world coordinates

  static WeightCamera fromPose(const WorldToCamera& pose) {
    return {pose.cameraCentre().cast<float>(), pose.opticalAxis().cast<float>()};
  }
};

// (1) w_ang = norm(t_i - p) . norm(t_cur - p): cosine of the angle at p between the two cameras.
float angularWeight(const Eigen::Vector3f& p, const Eigen::Vector3f& t_i, const Eigen::Vector3f& t_cur);
// (2) w_res = max(0, 1 - (|p - t_i| - |p - t_cur|) / |p - t_i|): penalises cameras farther than us.
float resolutionWeight(const Eigen::Vector3f& p, const Eigen::Vector3f& t_i, const Eigen::Vector3f& t_cur);
// (3) w_fov = max(v_min, min(1, r_i . r_cur)).
float fieldOfViewWeight(const Eigen::Vector3f& r_i, const Eigen::Vector3f& r_cur, float v_min);
// (4) w = (alpha w_ang + beta w_res) gamma w_fov.
float combinedWeight(float w_ang, float w_res, float w_fov, const BlendWeightParams& params);

// Equations (1)-(4) for camera i at fan vertex p seen from the current camera. A result <= 0 (a
// camera on the far side of p) means the camera is not used: blending needs positive weights.
float blendWeight(const Eigen::Vector3f& p, const WeightCamera& camera, const WeightCamera& current,
                  const BlendWeightParams& params);

// Beyond the paper. On real captures the paper's weights are nearly flat: cameras one and two
// steps along a ring score 1.99 and 1.97 out of 2, so k = 3 is close to a plain average, and even a
// keyframe taken exactly at the current pose gets only about a third of the weight. This turns the
// weights (4) of a fan's chosen cameras into blending weights that
// - give a keyframe at the current camera's place (almost) all the weight (it is the true image),
// - still share equally between equally good cameras, and
// - fall to zero as a camera's weight falls to that of the best camera left out, so the image does
//   not jump when the top-k set changes (the threshold of the unstructured lumigraph, Buehler et
//   al. 2001).
// With w_self = (alpha + beta) gamma, the weight (4) of a camera at the current camera's place,
// each camera's shortfall pi = max(kCoincidentShortfall, 1 - w / w_self) gives
//   b = (1 - pi / pi_out) / pi,   pi_out = the shortfall of `excluded`, the best camera left out
// (no cut-off when there is none: excluded <= 0), renormalised. Ties with the excluded camera
// give all zeros; then, and for a zero w_self, the paper's renormalised weights.
// `weights` (count of them, best first) in, `out` (count) out.
constexpr float kCoincidentShortfall = 1e-4f;  // about 0.7 degrees off the current camera: "the same place"
void relativeBlendWeights(const float* weights, int count, float excluded, const BlendWeightParams& params, float* out);
// The blending weights of a fan's chosen cameras as params.weighting says (Paper: renormalised).
void fanBlendWeights(const float* weights, int count, float excluded, const BlendWeightParams& params, float* out);

}  // namespace diminish
