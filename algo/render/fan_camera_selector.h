// Per triangle fan, the top-k keyframe cameras by the blending weight of equations (1)-(4) at the
// fan's shared vertex, with their blending weights (renormalised, or relative to the best camera
// left out: fanBlendWeights): the k x N lookup table the renderer uploads each frame (section 3.4). A camera that does not see the vertex (behind it, outside its image, or occluded
// when the visibility test has told us so) gets weight zero there and the others renormalise.
//
// With many keyframes the exhaustive search (N x M weights) is too slow. Two things make it cheap
// without changing its result:
// - a bounding-sphere tree over the camera centres: a best-first search per fan bounds the weight
//   of a whole subtree (the angle and distance from the fan vertex to the sphere, the largest
//   field-of-view term inside it) and skips subtrees that cannot beat the best found so far;
// - per fan, the best kCacheSize cameras of its last search, re-weighed each frame. A camera
//   outside that list weighed at most the list's last entry then, and a weight can move only so
//   much as the current camera moves and turns, so when the k-th listed camera still beats that
//   bound the list's top k is the exhaustive top k and no search is needed.
// Fans that cannot be proven so re-search worst first, up to a budget per frame (the renderer
// gives N/8), so the cost of a frame stays bounded; the rest keep their list's answer for the
// frame, and fans never searched borrow a searched neighbour's list. That is the
// one approximation: tests and `diminish bench render` measure how often the top-k set differs
// from the exhaustive one (docs/rendering.md), with the cost against M. Cameras that are not resident are skipped: a fan takes the resident
// ones of its list, best first, and asks for the others.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "algo/core/camera_intrinsics.h"
#include "algo/core/pose.h"
#include "algo/model/textured_model.h"
#include "algo/render/blend_weights.h"

namespace diminish {

constexpr int kMaxBlendCameras = 3;  // the largest k the renderer's shaders are built for

// A keyframe camera as the selector sees it: pose and pinhole intrinsics (the renderer removes
// lens distortion from keyframe images before they are used).
struct SelectorCamera {
  WorldToCamera pose;
  CameraIntrinsics intrinsics;
};

// The k x N table: entry (fan, j) at [fan * k + j], best first.
struct FanCameraTable {
  int k = 0;
  int fans = 0;
  std::vector<int32_t> camera;  // keyframe index, -1 = empty slot
  std::vector<float> weight;    // blending weights: a fan's entries sum to 1 (all 0 when it has none)

  void reset(int fan_count, int k_value);
  int32_t cameraAt(int fan, int j) const { return camera[static_cast<size_t>(fan) * k + j]; }
  float weightAt(int fan, int j) const { return weight[static_cast<size_t>(fan) * k + j]; }
};

// The top-k exactness measure: of the fans that have cameras in `reference`, how many have the
// same set of cameras in `candidate` (order and weights aside).
struct CameraSetAgreement {
  int fans = 0;
  int same = 0;
};
CameraSetAgreement compareCameraSets(const FanCameraTable& candidate, const FanCameraTable& reference);

struct SelectionConfig {
  int k = 3;  // 1..kMaxBlendCameras
  BlendWeightParams weights;  // alpha, beta, gamma >= 0
  bool exhaustive = false;    // weigh every camera for every fan (slow; for measurements)
  int search_budget = 0;      // fans that may search the camera tree per call; 0 = every fan that
                              // needs to (offline); the renderer's live loop uses N/8
};

struct SelectionStats {
  int fans_in_view = 0;
  double weights_per_fan = 0;  // cameras weighed per fan in view (M when exhaustive)
  double bounds_per_fan = 0;   // tree nodes bounded per fan in view
  int searches = 0;            // fans that searched the camera tree this frame
  int unproven = 0;            // fans whose list could not be proven exact (searched up to a budget)
  int needed = 0;              // distinct cameras in the unrestricted top-k of some fan
  int needed_missing = 0;      // of those, how many were not usable (not resident)
};

class FanCameraSelector {
 public:
  static constexpr int kCacheSize = 16;  // cameras remembered per fan between searches
  // `fans` must be one per vertex (fans[v].centre == v), as buildTriangleFans makes them.
  FanCameraSelector(const std::vector<Eigen::Vector3f>& vertices, const std::vector<TriangleFan>& fans,
                    const std::vector<SelectorCamera>& cameras);

  int cameraCount() const { return static_cast<int>(camera_count_); }
  int fanCount() const { return static_cast<int>(fan_centre_.size()); }

  // occluded[v] != 0: vertex v is hidden in camera `camera`'s view (the visibility test).
  void setOccludedVertices(int camera, std::vector<uint8_t> occluded);
  void clearOcclusion();
  bool knowsOcclusion(int camera) const { return !occluded_[camera].empty(); }

  // Fills `out` for the current view. `usable` (one byte per camera, may be null = all) limits
  // the table to cameras the renderer can sample now; the cameras the table would have used but
  // could not are reported first in wanted().
  void select(const WorldToCamera& current, const CameraIntrinsics& view, const SelectionConfig& config,
              const std::vector<uint8_t>* usable, FanCameraTable& out);

  // After select(): cameras to make resident, best first. The first stats().needed are the ones
  // the unrestricted top-k of some fan uses; then each fan's next best, to prefetch.
  const std::vector<int>& wanted() const { return wanted_; }
  const SelectionStats& stats() const { return stats_; }

 private:
  struct Node {  // a bounding sphere of camera centres; cameras order_[begin, end)
    Eigen::Vector3f centre;
    float radius;
    int begin, end;
    int left = -1, right = -1;  // children; -1 for a leaf
  };
  int buildTree(int begin, int end);
  float upperBound(const Node& node, float node_fov, const Eigen::Vector3f& p, const Eigen::Vector3f& dir_cur, float len_cur,
                   const BlendWeightParams& w) const;

  // What the inner loop reads of a camera, stored in tree order so that a leaf is contiguous.
  struct Slot {
    float cx, cy, cz;  // centre
    float fov;         // equation (3) for the current frame
    float projection[12];  // K [R | t], pixels
    float width, height;
    int camera;        // index in the model
  };

  size_t camera_count_ = 0;
  std::vector<Slot> slots_;
  std::vector<Eigen::Vector3f> axis_;  // per camera
  std::vector<std::vector<uint8_t>> occluded_;  // per camera
  std::vector<Node> nodes_;  // nodes_[0] is the root; children come after their parent

  // Per fan.
  std::vector<Eigen::Vector3f> fan_centre_;
  std::vector<float> fan_radius_;
  std::vector<std::vector<uint32_t>> fan_neighbours_;
  // Per fan: its best kCacheSize cameras at the pose of its last tree search, the weight an
  // unlisted camera had at most there, and that pose.
  std::vector<std::array<int, kCacheSize>> cache_;
  std::vector<float> cache_floor_;
  std::vector<uint8_t> cache_complete_;  // the list holds every camera that sees the vertex
  std::vector<uint8_t> cache_known_;
  std::vector<Eigen::Vector3f> cache_centre_, cache_axis_;
  std::vector<float> nearest_camera_;
  BlendWeightParams cached_params_;
  std::vector<std::pair<float, int>> overdue_;
  std::vector<int> unknown_;

  // Per-frame scratch, reused.
  std::vector<int> fans_in_view_;
  std::vector<float> node_fov_;     // per node: the largest (3) inside it
  std::vector<int> slot_of_;        // per camera: its slot
  std::vector<uint32_t> seen_;      // per slot: the search that last weighed it
  uint32_t search_ = 0;
  std::vector<std::pair<float, int>> heap_;
  std::vector<float> need_priority_;
  std::vector<float> prefetch_priority_;
  std::vector<int> wanted_;
  std::vector<int> prefetch_;
  SelectionStats stats_;
};

}  // namespace diminish
