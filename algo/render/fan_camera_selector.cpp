#include "algo/render/fan_camera_selector.h"

#include <algorithm>
#include <limits>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <string>

namespace diminish {

void FanCameraTable::reset(int fan_count, int k_value) {
  fans = fan_count;
  k = k_value;
  camera.assign(static_cast<size_t>(fan_count) * k_value, -1);
  weight.assign(static_cast<size_t>(fan_count) * k_value, 0.0f);
}

namespace {

struct SidePlanes {
  float n[4][3];
};

// The four side planes of a pinhole camera's image (pixels -0.5 .. size-0.5), camera coordinates,
// unit normals pointing inwards.
SidePlanes sidePlanes(const CameraIntrinsics& in) {
  const float fx = static_cast<float>(in.fx), fy = static_cast<float>(in.fy);
  const float cx = static_cast<float>(in.cx), cy = static_cast<float>(in.cy);
  const float w = static_cast<float>(in.width), h = static_cast<float>(in.height);
  float raw[4][3] = {{fx, 0, cx + 0.5f}, {-fx, 0, w - 0.5f - cx}, {0, fy, cy + 0.5f}, {0, -fy, h - 0.5f - cy}};
  SidePlanes p;
  for (int i = 0; i < 4; ++i) {
    const float len = std::sqrt(raw[i][0] * raw[i][0] + raw[i][1] * raw[i][1] + raw[i][2] * raw[i][2]);
    for (int j = 0; j < 3; ++j) p.n[i][j] = raw[i][j] / len;
  }
  return p;
}

std::array<float, 12> rigidRows(const WorldToCamera& pose) {
  std::array<float, 12> m{};
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) m[r * 4 + c] = static_cast<float>(pose.rotation(r, c));
    m[r * 4 + 3] = static_cast<float>(pose.translation(r));
  }
  return m;
}

inline float row(const std::array<float, 12>& m, int r, const Eigen::Vector3f& p) {
  return m[r * 4] * p.x() + m[r * 4 + 1] * p.y() + m[r * 4 + 2] * p.z() + m[r * 4 + 3];
}

// Keeps the best `capacity` (index, weight) pairs, best first; ties keep the earlier one.
struct TopK {
  int capacity;
  int count = 0;
  int index[FanCameraSelector::kCacheSize];
  float weight[FanCameraSelector::kCacheSize];
  explicit TopK(int c) : capacity(c) {}
  bool full() const { return count == capacity; }
  float threshold() const { return full() ? weight[capacity - 1] : 0.0f; }
  void offer(int i, float w) {
    if (full() && w <= weight[capacity - 1]) return;
    int pos = full() ? capacity - 1 : count++;
    while (pos > 0 && weight[pos - 1] < w) {
      index[pos] = index[pos - 1];
      weight[pos] = weight[pos - 1];
      --pos;
    }
    index[pos] = i;
    weight[pos] = w;
  }
};

constexpr int kLeafSize = 8;

}  // namespace

FanCameraSelector::FanCameraSelector(const std::vector<Eigen::Vector3f>& vertices, const std::vector<TriangleFan>& fans,
                                     const std::vector<SelectorCamera>& cameras)
    : camera_count_(cameras.size()) {
  if (fans.size() != vertices.size())
    throw std::invalid_argument("fan camera selection needs one triangle fan per vertex (" + std::to_string(fans.size()) +
                                " fans, " + std::to_string(vertices.size()) + " vertices)");
  fan_centre_.resize(fans.size());
  fan_radius_.resize(fans.size());
  fan_neighbours_.resize(fans.size());
  for (size_t f = 0; f < fans.size(); ++f) {
    if (fans[f].centre != f) throw std::invalid_argument("triangle fan " + std::to_string(f) + " is not centred on vertex " + std::to_string(f));
    fan_centre_[f] = vertices[f];
    float radius = 0;
    for (uint32_t n : fans[f].neighbours) radius = std::max(radius, (vertices.at(n) - vertices[f]).norm());
    fan_radius_[f] = radius;
    fan_neighbours_[f] = fans[f].neighbours;
  }
  slots_.resize(camera_count_);
  for (size_t i = 0; i < camera_count_; ++i) {
    const SelectorCamera& camera = cameras[i];
    const std::string why = camera.intrinsics.validationError();
    if (!why.empty()) throw std::invalid_argument("keyframe camera " + std::to_string(i) + " intrinsics: " + why);
    Slot& slot = slots_[i];
    const Eigen::Vector3f c = camera.pose.cameraCentre().cast<float>();
    slot.cx = c.x(), slot.cy = c.y(), slot.cz = c.z();
    slot.fov = 0;
    const Eigen::Matrix<double, 3, 4> p =
        camera.intrinsics.K() * (Eigen::Matrix<double, 3, 4>() << camera.pose.rotation, camera.pose.translation).finished();
    for (int r = 0; r < 3; ++r)
      for (int col = 0; col < 4; ++col) slot.projection[r * 4 + col] = static_cast<float>(p(r, col));
    slot.width = static_cast<float>(camera.intrinsics.width);
    slot.height = static_cast<float>(camera.intrinsics.height);
    slot.camera = static_cast<int>(i);
    axis_.push_back(camera.pose.opticalAxis().cast<float>());
  }
  occluded_.resize(camera_count_);
  if (camera_count_ > 0) buildTree(0, static_cast<int>(camera_count_));
  slot_of_.resize(camera_count_);
  for (size_t s = 0; s < camera_count_; ++s) slot_of_[slots_[s].camera] = static_cast<int>(s);
  seen_.assign(camera_count_, 0);
  std::array<int, kCacheSize> none;
  none.fill(-1);
  cache_.assign(fans.size(), none);
  cache_floor_.assign(fans.size(), 0.0f);
  cache_complete_.assign(fans.size(), 0);
  cache_known_.assign(fans.size(), 0);
  cache_centre_.assign(fans.size(), Eigen::Vector3f::Zero());
  cache_axis_.assign(fans.size(), Eigen::Vector3f::Zero());
  // Per fan, the distance to the nearest camera centre: bounds how fast equation (2) can move.
  nearest_camera_.assign(fans.size(), std::numeric_limits<float>::infinity());
  for (size_t f = 0; f < fans.size(); ++f)
    for (const Slot& c : slots_)
      nearest_camera_[f] = std::min(nearest_camera_[f], (Eigen::Vector3f(c.cx, c.cy, c.cz) - fan_centre_[f]).norm());
  for (float& d : nearest_camera_) d = std::max(d, 1e-6f);
}

// Splits slots_[begin, end) at the median of their centres' longest extent (reordering them).
int FanCameraSelector::buildTree(int begin, int end) {
  const int index = static_cast<int>(nodes_.size());
  nodes_.push_back({});
  const auto centre = [&](int i) { return Eigen::Vector3f(slots_[i].cx, slots_[i].cy, slots_[i].cz); };
  Eigen::Vector3f lo = centre(begin), hi = lo;
  for (int i = begin; i < end; ++i) lo = lo.cwiseMin(centre(i)), hi = hi.cwiseMax(centre(i));
  Node node;
  node.centre = (lo + hi) / 2;
  node.radius = 0;
  for (int i = begin; i < end; ++i) node.radius = std::max(node.radius, (centre(i) - node.centre).norm());
  node.begin = begin;
  node.end = end;
  if (end - begin > kLeafSize) {
    int axis = 0;
    (hi - lo).maxCoeff(&axis);
    const int mid = (begin + end) / 2;
    std::nth_element(slots_.begin() + begin, slots_.begin() + mid, slots_.begin() + end, [axis](const Slot& a, const Slot& b) {
      return (axis == 0 ? a.cx : axis == 1 ? a.cy : a.cz) < (axis == 0 ? b.cx : axis == 1 ? b.cy : b.cz);
    });
    node.left = buildTree(begin, mid);
    node.right = buildTree(mid, end);
  }
  nodes_[index] = node;
  return index;
}

// An upper bound of equation (4) at p for every camera whose centre is inside `node`: the
// smallest angle at p between the node's sphere and the current camera bounds (1), the nearest
// point of the sphere bounds (2), and the node's largest (3). alpha, beta, gamma >= 0.
float FanCameraSelector::upperBound(const Node& node, float node_fov, const Eigen::Vector3f& p, const Eigen::Vector3f& dir_cur,
                                    float len_cur, const BlendWeightParams& w) const {
  const Eigen::Vector3f to_node = node.centre - p;
  const float distance = to_node.norm();
  if (distance <= node.radius * 1.001f + 1e-6f) return std::numeric_limits<float>::infinity();
  const float cos_centre = to_node.dot(dir_cur) / distance;
  const float sin_spread = node.radius / distance;
  const float cos_spread = std::sqrt(std::max(0.0f, 1.0f - sin_spread * sin_spread));
  const float w_ang = cos_centre >= cos_spread
                          ? 1.0f
                          : cos_centre * cos_spread + std::sqrt(std::max(0.0f, 1.0f - cos_centre * cos_centre)) * sin_spread;
  const float w_res = len_cur / (distance - node.radius);
  return ((w.alpha * w_ang + w.beta * w_res) * w.gamma * node_fov) * 1.0001f + 1e-6f;  // never below the truth
}

void FanCameraSelector::setOccludedVertices(int camera, std::vector<uint8_t> occluded) {
  if (occluded.size() != fan_centre_.size())
    throw std::invalid_argument("occlusion mask has " + std::to_string(occluded.size()) + " entries for " +
                                std::to_string(fan_centre_.size()) + " vertices");
  occluded_.at(camera) = std::move(occluded);
}

void FanCameraSelector::clearOcclusion() {
  for (auto& o : occluded_) o.clear();
  // Cached lists may lack cameras that were occluded before; search again.
  std::fill(cache_known_.begin(), cache_known_.end(), 0);
}

void FanCameraSelector::select(const WorldToCamera& current, const CameraIntrinsics& view, const SelectionConfig& config,
                               const std::vector<uint8_t>* usable, FanCameraTable& out) {
  if (config.k < 1 || config.k > kMaxBlendCameras)
    throw std::invalid_argument("k = " + std::to_string(config.k) + " cameras per fan; 1.." + std::to_string(kMaxBlendCameras) + " are supported");
  if (!(config.weights.alpha >= 0 && config.weights.beta >= 0 && config.weights.gamma >= 0))
    throw std::invalid_argument("blend weight parameters alpha, beta, gamma must be >= 0");
  if (usable && usable->size() != camera_count_) throw std::invalid_argument("usable-camera mask has the wrong size");
  const int n = fanCount();
  const int k = config.k;
  out.reset(n, k);
  stats_ = {};
  wanted_.clear();
  prefetch_.clear();
  need_priority_.assign(camera_count_, 0.0f);
  prefetch_priority_.assign(camera_count_, 0.0f);
  if (camera_count_ == 0) return;

  const Eigen::Vector3f current_centre = current.cameraCentre().cast<float>();
  const Eigen::Vector3f current_axis = current.opticalAxis().cast<float>();
  for (Slot& slot : slots_) slot.fov = fieldOfViewWeight(axis_[slot.camera], current_axis, config.weights.v_min);  // (3)
  node_fov_.resize(nodes_.size());
  for (int i = static_cast<int>(nodes_.size()) - 1; i >= 0; --i) {
    const Node& node = nodes_[i];
    if (node.left < 0) {
      float best = 0;
      for (int j = node.begin; j < node.end; ++j) best = std::max(best, slots_[j].fov);
      node_fov_[i] = best;
    } else {
      node_fov_[i] = std::max(node_fov_[node.left], node_fov_[node.right]);
    }
  }

  // Fans whose bounding sphere meets the current view.
  const std::array<float, 12> cur = rigidRows(current);
  const SidePlanes view_planes = sidePlanes(view);
  fans_in_view_.clear();
  for (int f = 0; f < n; ++f) {
    const Eigen::Vector3f& p = fan_centre_[f];
    const float r = fan_radius_[f];
    const float x = row(cur, 0, p), y = row(cur, 1, p), z = row(cur, 2, p);
    bool inside = z >= -r;
    for (const auto& pl : view_planes.n) inside = inside && pl[0] * x + pl[1] * y + pl[2] * z >= -r;
    if (inside) fans_in_view_.push_back(f);
  }
  stats_.fans_in_view = static_cast<int>(fans_in_view_.size());

  const BlendWeightParams& params = config.weights;
  if (params.alpha != cached_params_.alpha || params.beta != cached_params_.beta || params.gamma != cached_params_.gamma ||
      params.v_min != cached_params_.v_min) {
    std::fill(cache_known_.begin(), cache_known_.end(), 0);  // weights changed: every cached list is stale
    cached_params_ = params;
  }
  const int extra = std::min(k + 1, kCacheSize);  // one more than k: the next best, to prefetch
  int64_t weighed = 0, bounded = 0;

  // One fan's search state: the best cameras found so far (all, and resident only). Each keeps
  // one more than k: the relative weighting measures the chosen ones against the best left out.
  struct Search {
    TopK any, resident;
    float threshold = 0;  // what a camera must beat to enter either list
    Search(int any_size, int k_value) : any(any_size), resident(k_value + 1) {}
  };
  const auto weigh = [&](Search& s, int f, const Eigen::Vector3f& dir_cur, float len_cur, int slot_index) {
    if (seen_[slot_index] == search_) return;
    seen_[slot_index] = search_;
    ++weighed;
    const Eigen::Vector3f& p = fan_centre_[f];
    const Slot& c = slots_[slot_index];
    const float dx = c.cx - p.x(), dy = c.cy - p.y(), dz = c.cz - p.z();
    const float len_i = std::sqrt(dx * dx + dy * dy + dz * dz);
    const float w_ang = (dx * dir_cur.x() + dy * dir_cur.y() + dz * dir_cur.z()) / len_i;  // (1)
    const float w_res = std::max(0.0f, 1.0f - (len_i - len_cur) / len_i);                // (2)
    const float w = (params.alpha * w_ang + params.beta * w_res) * params.gamma * c.fov;  // (4), with (3) per frame
    if (!(w > s.threshold)) return;
    // Does the camera see p? In front of it, inside its image, not occluded.
    const float* pm = c.projection;
    const float z = pm[8] * p.x() + pm[9] * p.y() + pm[10] * p.z() + pm[11];
    if (z <= 0) return;
    const float u = (pm[0] * p.x() + pm[1] * p.y() + pm[2] * p.z() + pm[3]) / z;
    const float v = (pm[4] * p.x() + pm[5] * p.y() + pm[6] * p.z() + pm[7]) / z;
    if (u < -0.5f || v < -0.5f || u > c.width - 0.5f || v > c.height - 0.5f) return;
    if (!occluded_[c.camera].empty() && occluded_[c.camera][f]) return;
    s.any.offer(c.camera, w);
    if (usable && (*usable)[c.camera]) s.resident.offer(c.camera, w);
    s.threshold = usable ? std::min(s.resident.threshold(), s.any.threshold()) : s.any.threshold();
  };
  const auto new_stamp = [&] {
    if (++search_ == 0) {  // the stamp wrapped: forget every old one
      std::fill(seen_.begin(), seen_.end(), 0);
      search_ = 1;
    }
  };
  // Best-first search of the camera tree, seeded with the fan's old list; refreshes that list.
  const auto tree_search = [&](Search& s, int f, const Eigen::Vector3f& dir_cur, float len_cur) {
    new_stamp();
    s = Search(kCacheSize, k);
    for (int i : cache_[f])
      if (i >= 0) weigh(s, f, dir_cur, len_cur, slot_of_[i]);
    heap_.clear();
    heap_.emplace_back(std::numeric_limits<float>::infinity(), 0);
    while (!heap_.empty()) {
      std::pop_heap(heap_.begin(), heap_.end());
      const auto [bound, index] = heap_.back();
      heap_.pop_back();
      if (bound <= s.threshold) break;  // the heap is ordered: nothing left can enter
      const Node& node = nodes_[index];
      if (node.left < 0) {
        for (int j = node.begin; j < node.end; ++j) weigh(s, f, dir_cur, len_cur, j);
        continue;
      }
      for (int child : {node.left, node.right}) {
        const float b = upperBound(nodes_[child], node_fov_[child], fan_centre_[f], dir_cur, len_cur, params);
        ++bounded;
        if (b > s.threshold) {
          heap_.emplace_back(b, child);
          std::push_heap(heap_.begin(), heap_.end());
        }
      }
    }
    cache_[f].fill(-1);
    for (int j = 0; j < s.any.count; ++j) cache_[f][j] = s.any.index[j];
    cache_complete_[f] = !s.any.full();
    cache_floor_[f] = s.any.full() ? s.any.weight[kCacheSize - 1] : 0.0f;
    cache_centre_[f] = current_centre;
    cache_axis_[f] = current_axis;
    cache_known_[f] = 1;
  };
  const auto write = [&](const Search& s, int f) {
    const TopK& chosen = usable ? s.resident : s.any;
    const int count = std::min(chosen.count, k);
    const float excluded = chosen.count > k ? chosen.weight[k] : 0.0f;  // the best camera left out
    float blend[kMaxBlendCameras];
    fanBlendWeights(chosen.weight, count, excluded, params, blend);
    for (int j = 0; j < k; ++j) {
      out.camera[static_cast<size_t>(f) * k + j] = j < count ? chosen.index[j] : -1;
      out.weight[static_cast<size_t>(f) * k + j] = j < count ? blend[j] : 0.0f;
    }
  };
  const auto note_wanted = [&](const Search& s) {
    for (int j = 0; j < std::min(s.any.count, extra); ++j) {
      float& priority = j < k ? need_priority_[s.any.index[j]] : prefetch_priority_[s.any.index[j]];
      priority = std::max(priority, s.any.weight[j]);
    }
  };

  overdue_.clear();
  unknown_.clear();
  int searches = 0;
  for (int f : fans_in_view_) {
    const Eigen::Vector3f& p = fan_centre_[f];
    const Eigen::Vector3f to_current = current_centre - p;
    const float len_cur = to_current.norm();
    const Eigen::Vector3f dir_cur = to_current / len_cur;
    Search s(config.exhaustive ? extra : kCacheSize, k);
    new_stamp();
    if (config.exhaustive) {
      for (size_t i = 0; i < camera_count_; ++i) weigh(s, f, dir_cur, len_cur, static_cast<int>(i));
    } else if (!cache_known_[f]) {
      // Never searched: first in line (spread over the mesh); a neighbour may lend its list below.
      overdue_.emplace_back(std::numeric_limits<float>::infinity(), f);
      unknown_.push_back(f);
      continue;
    } else {
      // Re-weigh the fan's list. It is provably the exhaustive answer when its k-th camera beats
      // the most an unlisted camera can weigh now: at most cache_floor_ at the list's pose, plus
      // how far a weight can move as the current camera moves and turns (its gradient bound).
      for (int i : cache_[f])
        if (i >= 0) weigh(s, f, dir_cur, len_cur, slot_of_[i]);
      const float moved = (current_centre - cache_centre_[f]).norm();
      const float turned = (current_axis - cache_axis_[f]).norm();
      const float len_then = (cache_centre_[f] - p).norm();
      const float angle = moved >= len_then ? static_cast<float>(M_PI) : std::asin(moved / len_then);
      const float nearest = nearest_camera_[f];
      const float drift = params.gamma * (params.alpha * angle + params.beta * moved / nearest +
                                          (params.alpha + params.beta * (len_cur + moved) / nearest) * turned);
      // (The relative weighting also needs the best camera left out, the (k+1)-th, to be exact.)
      const int proven = params.weighting == Weighting::Relative ? k + 1 : k;
      const float kth = s.any.count >= proven ? s.any.weight[proven - 1] : 0.0f;
      const float shortfall = cache_complete_[f] ? -1.0f : cache_floor_[f] + drift - kth;
      // A fan with none of its listed cameras resident searches the whole tree for resident ones.
      if (shortfall > 0 || (usable && s.resident.count == 0)) overdue_.emplace_back(shortfall, f);
    }
    write(s, f);
    note_wanted(s);
  }
  // The fans whose list could not be proven, worst first, re-search up to a per-frame budget
  // (the others keep their list's answer this frame), so that the cost per frame stays bounded.
  // Never-searched fans come first, every n-th of them so that the searched ones spread out.
  const size_t unknown_count = unknown_.size();
  const int budget = config.search_budget > 0 ? config.search_budget : static_cast<int>(fans_in_view_.size());
  if (static_cast<int>(overdue_.size()) > budget) {
    if (unknown_count > static_cast<size_t>(budget)) {
      const size_t stride = unknown_count / budget;
      overdue_.clear();
      for (size_t i = 0; i < unknown_count && static_cast<int>(overdue_.size()) < budget; i += stride)
        overdue_.emplace_back(std::numeric_limits<float>::infinity(), unknown_[i]);
    } else {
      std::nth_element(overdue_.begin(), overdue_.begin() + budget, overdue_.end(),
                       [](const auto& a, const auto& b) { return a.first > b.first; });
      overdue_.resize(budget);
    }
  }
  stats_.unproven = static_cast<int>(overdue_.size());
  for (const auto& [shortfall, f] : overdue_) {
    const Eigen::Vector3f to_current = current_centre - fan_centre_[f];
    const float len_cur = to_current.norm();
    Search s(kCacheSize, k);
    tree_search(s, f, to_current / len_cur, len_cur);
    ++searches;
    write(s, f);
    note_wanted(s);
  }
  // Never-searched fans that did not get a search borrow a searched neighbour's list (spreading
  // ring by ring), weighed for themselves; they stay first in line for a search next frame.
  for (size_t round = 0; round < unknown_count && !unknown_.empty(); ++round) {
    size_t kept = 0;
    for (int f : unknown_) {
      if (cache_known_[f]) continue;
      int lender = -1;
      for (uint32_t neighbour : fan_neighbours_[f])
        if (cache_known_[neighbour] != 0) lender = static_cast<int>(neighbour);
      if (lender < 0) {
        unknown_[kept++] = f;
        continue;
      }
      const Eigen::Vector3f to_current = current_centre - fan_centre_[f];
      const float len_cur = to_current.norm();
      const Eigen::Vector3f dir_cur = to_current / len_cur;
      Search s(kCacheSize, k);
      new_stamp();
      for (int i : cache_[lender])
        if (i >= 0) weigh(s, f, dir_cur, len_cur, slot_of_[i]);
      cache_[f].fill(-1);
      for (int j = 0; j < s.any.count; ++j) cache_[f][j] = s.any.index[j];
      cache_known_[f] = 2;  // borrowed: not a search result, never proven
      write(s, f);
      note_wanted(s);
    }
    if (kept == unknown_.size()) break;  // no neighbour to borrow from
    unknown_.resize(kept);
  }
  // Borrowed lists are answers for this frame only; those fans search when the budget allows.
  for (int f : fans_in_view_)
    if (cache_known_[f] == 2) cache_known_[f] = 0;
  stats_.searches = searches;
  stats_.weights_per_fan = fans_in_view_.empty() ? 0.0 : static_cast<double>(weighed) / fans_in_view_.size();
  stats_.bounds_per_fan = fans_in_view_.empty() ? 0.0 : static_cast<double>(bounded) / fans_in_view_.size();

  // Wanted: the cameras some fan's unrestricted top-k uses (best weight first), then the next
  // best of each fan, for prefetching.
  for (size_t i = 0; i < camera_count_; ++i) {
    if (need_priority_[i] > 0) wanted_.push_back(static_cast<int>(i));
    else if (prefetch_priority_[i] > 0) prefetch_.push_back(static_cast<int>(i));
  }
  const auto by = [](const std::vector<float>& priority) {
    return [&priority](int a, int b) { return priority[a] > priority[b] || (priority[a] == priority[b] && a < b); };
  };
  std::sort(wanted_.begin(), wanted_.end(), by(need_priority_));
  std::sort(prefetch_.begin(), prefetch_.end(), by(prefetch_priority_));
  stats_.needed = static_cast<int>(wanted_.size());
  for (int i : wanted_)
    if (usable && !(*usable)[i]) ++stats_.needed_missing;
  wanted_.insert(wanted_.end(), prefetch_.begin(), prefetch_.end());
}

CameraSetAgreement compareCameraSets(const FanCameraTable& candidate, const FanCameraTable& reference) {
  CameraSetAgreement agreement;
  std::vector<int32_t> a, b;
  for (int f = 0; f < reference.fans; ++f) {
    a.clear();
    b.clear();
    for (int j = 0; j < reference.k; ++j)
      if (reference.cameraAt(f, j) >= 0) b.push_back(reference.cameraAt(f, j));
    if (b.empty()) continue;
    for (int j = 0; j < candidate.k; ++j)
      if (f < candidate.fans && candidate.cameraAt(f, j) >= 0) a.push_back(candidate.cameraAt(f, j));
    std::sort(a.begin(), a.end());
    std::sort(b.begin(), b.end());
    ++agreement.fans;
    agreement.same += a == b;
  }
  return agreement;
}

}  // namespace diminish
