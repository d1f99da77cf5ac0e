#include "algo/capture/offline_build.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <unordered_map>

#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include "algo/capture/feature_tracking.h"
#include "algo/capture/two_view_geometry.h"

namespace diminish {

namespace {

constexpr double kDegree = M_PI / 180.0;

struct UnionFind {
  std::vector<uint32_t> parent;
  explicit UnionFind(size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  uint32_t find(uint32_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void unite(uint32_t a, uint32_t b) { parent[find(a)] = find(b); }
};

Eigen::Matrix3d skew(const Eigen::Vector3d& t) {
  Eigen::Matrix3d m;
  m << 0, -t.z(), t.y(), t.z(), 0, -t.x(), -t.y(), t.x(), 0;
  return m;
}

// Distance (pixels) of the second point to the epipolar line of the first, and vice versa.
double epipolarDistance(const Eigen::Matrix3d& f, const cv::Point2f& a, const cv::Point2f& b) {
  const Eigen::Vector3d x1(a.x, a.y, 1), x2(b.x, b.y, 1);
  const Eigen::Vector3d l2 = f * x1, l1 = f.transpose() * x2;
  const double d2 = std::abs(x2.dot(l2)) / std::hypot(l2.x(), l2.y());
  const double d1 = std::abs(x1.dot(l1)) / std::hypot(l1.x(), l1.y());
  return std::max(d1, d2);
}

std::vector<std::vector<int>> nearestViews(const std::vector<PosedImage>& views, int k) {
  std::vector<std::vector<int>> result(views.size());
  for (size_t i = 0; i < views.size(); ++i) {
    std::vector<std::pair<double, int>> d;
    for (size_t j = 0; j < views.size(); ++j)
      if (j != i) d.emplace_back((views[i].pose.cameraCentre() - views[j].pose.cameraCentre()).norm(), int(j));
    std::sort(d.begin(), d.end());
    for (int n = 0; n < k && n < int(d.size()); ++n) result[i].push_back(d[n].second);
  }
  return result;
}

}  // namespace

ViewFeatures detectViewFeatures(const PosedImage& view, int max_features) {
  ViewFeatures f;
  cv::Mat grey_buffer;
  const cv::Mat& grey = greyOf(view.image, grey_buffer);
  cv::Ptr<cv::SIFT> sift = cv::SIFT::create(max_features);
  sift->detectAndCompute(grey, cv::noArray(), f.keypoints, f.descriptors);
  std::vector<cv::Point2f> pixels;
  for (const auto& kp : f.keypoints) pixels.push_back(kp.pt);
  undistortToIdeal(view.intrinsics, pixels, f.ideal);
  f.vertex.assign(f.keypoints.size(), -1);
  return f;
}

OfflineResult buildFromPosedImages(const std::vector<PosedImage>& views, const CaptureOptions& capture,
                                   const OfflineOptions& options) {
  OfflineResult r;
  if (views.size() < 2) {
    r.message = "an offline build needs at least 2 posed images, got " + std::to_string(views.size());
    return r;
  }
  for (size_t i = 0; i < views.size(); ++i) {
    const std::string why = views[i].intrinsics.validationError();
    if (views[i].image.empty() || !why.empty()) {
      r.message = "view " + std::to_string(i) + " (" + views[i].name + "): " + (why.empty() ? "no image" : why);
      return r;
    }
  }
  for (const auto& v : views) r.features.push_back(detectViewFeatures(v, options.max_features));

  // Feature ids across all views, for the union-find of tracks.
  std::vector<uint32_t> offset(views.size() + 1, 0);
  for (size_t i = 0; i < views.size(); ++i) offset[i + 1] = offset[i] + uint32_t(r.features[i].keypoints.size());
  UnionFind tracks(offset.back());

  cv::BFMatcher matcher(cv::NORM_L2);
  const auto neighbours = nearestViews(views, options.neighbours);
  std::vector<std::pair<int, int>> pairs;
  for (size_t i = 0; i < views.size(); ++i)
    for (int j : neighbours[i]) pairs.emplace_back(std::min(int(i), j), std::max(int(i), j));
  std::sort(pairs.begin(), pairs.end());
  pairs.erase(std::unique(pairs.begin(), pairs.end()), pairs.end());
  for (const auto& [i, j] : pairs) {
    const ViewFeatures& a = r.features[i];
    const ViewFeatures& b = r.features[j];
    if (a.descriptors.empty() || b.descriptors.empty()) continue;
    std::vector<std::vector<cv::DMatch>> ab, ba;
    matcher.knnMatch(a.descriptors, b.descriptors, ab, 2);
    matcher.knnMatch(b.descriptors, a.descriptors, ba, 1);
    const RelativePose rel = relativePose(views[i].pose, views[j].pose);
    const Eigen::Matrix3d f = views[j].intrinsics.K().inverse().transpose() * skew(rel.translation) * rel.rotation *
                              views[i].intrinsics.K().inverse();
    for (const auto& m : ab) {
      if (m.size() < 2 || m[0].distance > options.ratio * m[1].distance) continue;
      const int qa = m[0].queryIdx, qb = m[0].trainIdx;
      if (ba[qb].empty() || ba[qb][0].trainIdx != qa) continue;  // mutual best
      if (epipolarDistance(f, a.ideal[qa], b.ideal[qb]) > options.max_epipolar_px) continue;
      tracks.unite(offset[i] + uint32_t(qa), offset[j] + uint32_t(qb));
      ++r.matches;
    }
  }

  // Gather tracks: (view, feature) lists per root.
  std::unordered_map<uint32_t, std::vector<std::pair<int, int>>> members;
  for (size_t v = 0; v < views.size(); ++v)
    for (uint32_t k = 0; k < r.features[v].keypoints.size(); ++k) {
      const uint32_t root = tracks.find(offset[v] + k);
      members[root].emplace_back(int(v), int(k));
    }
  std::vector<std::vector<std::pair<int, int>>> track_list;
  for (auto& [root, list] : members)
    if (list.size() >= 2) track_list.push_back(std::move(list));
  std::sort(track_list.begin(), track_list.end());  // deterministic order
  r.tracks = track_list.size();

  // Triangulate each track with the known poses, dropping the worst view until all agree.
  TexturedModel& model = r.model;
  for (auto& track : track_list) {
    std::sort(track.begin(), track.end());
    bool conflict = false;
    for (size_t i = 1; i < track.size(); ++i) conflict |= track[i].first == track[i - 1].first;
    if (conflict) continue;  // two features of one view in one track: ambiguous
    Eigen::Vector3d x;
    while (track.size() >= 2) {
      std::vector<WorldToCamera> poses;
      std::vector<Eigen::Vector2d> normalised;
      for (const auto& [v, k] : track) {
        poses.push_back(views[v].pose);
        normalised.push_back(toNormalised(views[v].intrinsics.cameraMatrix(), r.features[v].ideal[k]));
      }
      x = triangulateLinear(poses, normalised);
      size_t worst = 0;
      double worst_error = -1;
      for (size_t t = 0; t < track.size(); ++t) {
        const auto [v, k] = track[t];
        const bool in_front = x.allFinite() && views[v].pose.apply(x).z() > 0;
        const double e = in_front ? (projectIdeal(views[v].intrinsics.cameraMatrix(), views[v].pose, x) -
                                     Eigen::Vector2d(r.features[v].ideal[k].x, r.features[v].ideal[k].y))
                                        .norm()
                                  : 1e9;
        if (e > worst_error) {
          worst_error = e;
          worst = t;
        }
      }
      if (worst_error <= options.max_reprojection_px) break;
      track.erase(track.begin() + long(worst));
    }
    if (track.size() < 2) continue;
    double widest = 0;
    for (size_t a = 0; a < track.size(); ++a)
      for (size_t b = a + 1; b < track.size(); ++b)
        widest = std::max(widest, triangulationAngle(x, views[track[a].first].pose.cameraCentre(),
                                                     views[track[b].first].pose.cameraCentre()));
    if (widest < options.min_angle_deg * kDegree) continue;
    const uint32_t id = uint32_t(model.vertices.size());
    model.vertices.push_back(x.cast<float>());
    for (const auto& [v, k] : track) {
      r.features[v].vertex[k] = int32_t(id);
      r.observations.push_back({uint32_t(v), id, Eigen::Vector2d(r.features[v].ideal[k].x, r.features[v].ideal[k].y)});
    }
  }
  for (const auto& v : views) {
    Keyframe kf;
    kf.id = int64_t(model.keyframes.size());
    kf.intrinsics = v.intrinsics;
    kf.pose = v.pose;
    kf.timestamp_ns = v.timestamp_ns;
    kf.image = v.image;
    model.keyframes.push_back(std::move(kf));
  }
  if (model.vertices.empty()) {
    r.message = "no point could be triangulated (" + std::to_string(r.matches) + " matches, " +
                std::to_string(r.tracks) + " tracks)";
    return r;
  }
  if (options.bundle_adjustment) {
    BundleOptions ba;
    ba.refine_poses = false;
    ba.max_iterations = capture.ba_max_iterations;
    ba.huber_px = capture.ba_huber_px;
    r.bundle = bundleAdjust(model, r.observations, ba);
  }

  // Mesh: the view that sees the most points first, then each next view where the mesh does
  // not reach yet, each time with only the points that view observed.
  std::vector<std::vector<char>> seen(views.size(), std::vector<char>(model.vertices.size(), 0));
  std::vector<size_t> count(views.size(), 0);
  for (const Observation& o : r.observations) {
    seen[o.keyframe][o.vertex] = 1;
    ++count[o.keyframe];
  }
  std::vector<size_t> order(views.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return count[a] > count[b]; });
  std::vector<char> meshed(model.vertices.size(), 0);
  for (size_t v : order) {
    std::vector<uint32_t> fresh;
    for (uint32_t p = 0; p < model.vertices.size(); ++p)
      if (seen[v][p] && !meshed[p]) fresh.push_back(p);
    if (fresh.empty()) continue;
    const CameraIntrinsics ideal = views[v].intrinsics.withoutDistortion();
    r.mesh += extendMeshInView(model.triangles, model.vertices, fresh, views[v].pose, ideal,
                               MeshCulling::from(capture, ideal), &seen[v]);
    for (const Triangle& t : model.triangles)
      for (uint32_t p : t) meshed[p] = 1;
  }
  model.fans = buildTriangleFans(model.triangles, model.vertices.size());
  model.colour_ratios.assign(model.vertices.size(), ColourRatio(1, 1, 1));
  model.metadata.scale_convention = "dataset";
  model.metadata.calibration = views.front().intrinsics;
  return r;
}

std::vector<double> heldOutReprojectionErrors(const OfflineResult& built, const std::vector<PosedImage>& training,
                                              const PosedImage& view, const OfflineOptions& options,
                                              int compare_with) {
  std::vector<double> errors;
  const ViewFeatures probe = detectViewFeatures(view, options.max_features);
  if (probe.descriptors.empty()) return errors;
  std::vector<std::pair<double, size_t>> nearest;
  for (size_t i = 0; i < training.size(); ++i)
    nearest.emplace_back((training[i].pose.cameraCentre() - view.pose.cameraCentre()).norm(), i);
  std::sort(nearest.begin(), nearest.end());
  cv::BFMatcher matcher(cv::NORM_L2);
  const cv::Matx33d k = view.intrinsics.cameraMatrix();
  std::vector<char> used(built.model.vertices.size(), 0);
  for (int n = 0; n < compare_with && n < int(nearest.size()); ++n) {
    const ViewFeatures& train = built.features[nearest[n].second];
    // Only the training features that became model points take part.
    std::vector<int> rows;
    for (size_t f = 0; f < train.vertex.size(); ++f)
      if (train.vertex[f] >= 0) rows.push_back(int(f));
    if (rows.size() < 2) continue;
    cv::Mat descriptors(int(rows.size()), train.descriptors.cols, train.descriptors.type());
    for (size_t i = 0; i < rows.size(); ++i) train.descriptors.row(rows[i]).copyTo(descriptors.row(int(i)));
    std::vector<std::vector<cv::DMatch>> matches;
    matcher.knnMatch(probe.descriptors, descriptors, matches, 2);
    for (const auto& m : matches) {
      if (m.size() < 2 || m[0].distance > options.ratio * m[1].distance) continue;
      const int32_t vertex = train.vertex[rows[m[0].trainIdx]];
      if (used[vertex]) continue;
      used[vertex] = 1;
      const Eigen::Vector3d x = built.model.vertices[vertex].cast<double>();
      if (view.pose.apply(x).z() <= 0) continue;
      const cv::Point2f& seen = probe.ideal[m[0].queryIdx];
      errors.push_back((projectIdeal(k, view.pose, x) - Eigen::Vector2d(seen.x, seen.y)).norm());
    }
  }
  return errors;
}

}  // namespace diminish
