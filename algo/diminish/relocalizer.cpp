#include "algo/diminish/relocalizer.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <utility>

#include <opencv2/imgproc.hpp>

#include "algo/capture/feature_tracking.h"
#include "algo/capture/two_view_geometry.h"
#include "algo/diminish/mesh_depth.h"

namespace diminish {

namespace {

// Weighted normalised cross-correlation of two thumbnails of the same size.
double correlation(const cv::Mat& a, const cv::Mat& b, const cv::Mat& weight) {
  double sw = 0, sa = 0, sb = 0;
  for (int y = 0; y < a.rows; ++y) {
    const float *pa = a.ptr<float>(y), *pb = b.ptr<float>(y), *pw = weight.ptr<float>(y);
    for (int x = 0; x < a.cols; ++x) {
      sw += pw[x];
      sa += pw[x] * pa[x];
      sb += pw[x] * pb[x];
    }
  }
  if (!(sw > 0)) return -1;
  const double ma = sa / sw, mb = sb / sw;
  double cov = 0, va = 0, vb = 0;
  for (int y = 0; y < a.rows; ++y) {
    const float *pa = a.ptr<float>(y), *pb = b.ptr<float>(y), *pw = weight.ptr<float>(y);
    for (int x = 0; x < a.cols; ++x) {
      const double da = pa[x] - ma, db = pb[x] - mb;
      cov += pw[x] * da * db;
      va += pw[x] * da * da;
      vb += pw[x] * db * db;
    }
  }
  return va > 0 && vb > 0 ? cov / std::sqrt(va * vb) : -1;
}

}  // namespace

Relocalizer::Relocalizer(const TrackingOptions& options)
    : options_(options),
      orb_(cv::ORB::create(std::max(1, options.orb_features) * kOversampling)),
      roi_kernel_(options.roi_margin_px > 0 ? cv::getStructuringElement(
                                                  cv::MORPH_RECT, cv::Size(2 * options.roi_margin_px + 1, 2 * options.roi_margin_px + 1))
                                            : cv::Mat()) {}

void Relocalizer::detectSpread(const cv::Mat& grey, const cv::Mat& mask, std::vector<cv::KeyPoint>& keypoints,
                               cv::Mat& descriptors) {
  // ORB keeps the strongest features of the whole image. A strongly textured object (the
  // object to diminish itself: eval's pasted box took ~200 of 1000 features on dino and left
  // the dinosaur a third of the matches it needs) then starves the rest of the scene. So more
  // are detected, and the budget is dealt out over a grid of cells in turns, strongest first.
  orb_->detect(grey, detected_, mask);
  const int cell = std::max(32, std::min(grey.cols, grey.rows) / 3);
  const int columns = (grey.cols + cell - 1) / cell, rows = (grey.rows + cell - 1) / cell;
  cells_.resize(size_t(columns * rows));
  for (auto& c : cells_) c.clear();
  for (const cv::KeyPoint& k : detected_) {
    const int x = std::clamp(int(k.pt.x) / cell, 0, columns - 1), y = std::clamp(int(k.pt.y) / cell, 0, rows - 1);
    cells_[size_t(y * columns + x)].push_back(&k);
  }
  for (auto& c : cells_)
    std::sort(c.begin(), c.end(), [](const cv::KeyPoint* a, const cv::KeyPoint* b) { return a->response > b->response; });
  keypoints.clear();
  const size_t budget = size_t(std::max(1, options_.orb_features));
  for (size_t turn = 0; keypoints.size() < budget; ++turn) {
    bool any = false;
    for (const auto& c : cells_)
      if (turn < c.size() && keypoints.size() < budget) {
        keypoints.push_back(*c[turn]);
        any = true;
      }
    if (!any) break;
  }
  orb_->compute(grey, keypoints, descriptors);
}

void Relocalizer::makeThumbnail(const cv::Mat& grey, const cv::Mat& exclude, cv::Mat& thumbnail, cv::Mat& weight) {
  // A fixed size for every image (4:3), so that any keyframe compares with any live frame.
  const int width = std::max(8, options_.thumbnail_width);
  const cv::Size size(width, std::max(6, width * 3 / 4));
  cv::resize(grey, small_, size, 0, 0, cv::INTER_AREA);
  small_.convertTo(thumbnail, CV_32F);
  cv::GaussianBlur(thumbnail, thumbnail, cv::Size(0, 0), 1.0);
  if (exclude.empty()) {
    weight.create(size, CV_32F);
    weight.setTo(1);
  } else {
    // A thumbnail pixel counts only when none of the region falls into it.
    cv::resize(exclude, small_mask_, size, 0, 0, cv::INTER_AREA);
    cv::compare(small_mask_, 0, small_mask_, cv::CMP_EQ);
    small_mask_.convertTo(weight, CV_32F, 1.0 / 255);
  }
}

namespace {

// One keyframe's ORB features during build(): where they are, and their 3D from the mesh depth
// (NaN where the mesh has none, or the depth straddles an edge).
struct KeyframeFeatures {
  int keyframe = -1;
  WorldToCamera pose;
  cv::Matx33d k;
  std::vector<cv::KeyPoint> keypoints;
  cv::Mat descriptors;
  std::vector<Eigen::Vector3d> mesh_point;
  cv::Mat grey;  // undistorted, for the thumbnail
};

bool finite(const Eigen::Vector3d& p) { return p.allFinite(); }

// The fundamental matrix of two posed pinhole views: x_b^T F x_a = 0.
Eigen::Matrix3d fundamental(const KeyframeFeatures& a, const KeyframeFeatures& b) {
  const RelativePose m = relativePose(a.pose, b.pose);
  Eigen::Matrix3d tx;
  tx << 0, -m.translation.z(), m.translation.y(), m.translation.z(), 0, -m.translation.x(), -m.translation.y(),
      m.translation.x(), 0;
  Eigen::Matrix3d ka, kb;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      ka(r, c) = a.k(r, c);
      kb(r, c) = b.k(r, c);
    }
  return kb.inverse().transpose() * tx * m.rotation * ka.inverse();
}

double epipolarDistance(const Eigen::Matrix3d& f, const cv::Point2f& xa, const cv::Point2f& xb) {
  const Eigen::Vector3d line = f * Eigen::Vector3d(xa.x, xa.y, 1);
  const double norm = std::hypot(line.x(), line.y());
  return norm > 0 ? std::abs(line.dot(Eigen::Vector3d(xb.x, xb.y, 1))) / norm : 1e9;
}

}  // namespace

void Relocalizer::build(const TexturedModel& model) {
  entries_.clear();
  stats_ = {};
  std::vector<std::pair<CameraIntrinsics, std::unique_ptr<ImageUndistorter>>> undistorters;
  cv::Mat grey_buffer, undistorted, depth_mask, unused_weight;
  std::vector<KeyframeFeatures> views;
  for (size_t k = 0; k < model.keyframes.size(); ++k) {
    const Keyframe& kf = model.keyframes[k];
    if (kf.image.empty() || !kf.intrinsics.validationError().empty()) continue;
    const cv::Mat* grey = &greyOf(kf.image, grey_buffer);
    if (kf.intrinsics.hasDistortion()) {
      auto it = std::find_if(undistorters.begin(), undistorters.end(), [&](const auto& u) { return u.first == kf.intrinsics; });
      if (it == undistorters.end()) {
        undistorters.emplace_back(kf.intrinsics, std::make_unique<ImageUndistorter>(kf.intrinsics));
        it = std::prev(undistorters.end());
      }
      it->second->undistort(*grey, undistorted);
      grey = &undistorted;
    }
    const CameraIntrinsics pinhole = kf.intrinsics.withoutDistortion();
    const cv::Mat depth = renderMeshDepth(model, kf.pose, pinhole);
    cv::compare(depth, 0, depth_mask, cv::CMP_GT);
    KeyframeFeatures v;
    v.keyframe = int(k);
    v.pose = kf.pose;
    v.k = pinhole.cameraMatrix();
    detectSpread(*grey, depth_mask, v.keypoints, v.descriptors);
    const CameraToWorld to_world = kf.pose.inverse();
    v.mesh_point.assign(v.keypoints.size(), Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN()));
    for (size_t i = 0; i < v.keypoints.size(); ++i) {
      const cv::Point2f& p = v.keypoints[i].pt;
      const float z = surfaceDepthAt(depth, p, options_.max_depth_step);
      if (z > 0)
        v.mesh_point[i] =
            to_world.apply(Eigen::Vector3d((p.x - pinhole.cx) / pinhole.fx * z, (p.y - pinhole.cy) / pinhole.fy * z, z));
    }
    grey->copyTo(v.grey);
    views.push_back(std::move(v));
  }

  // The features' 3D positions. The mesh interpolates between its vertices, so away from them
  // its depth can be off the surface (a coarse mesh bridges the gaps between columns); such
  // points are consistently wrong, and many of them pull a PnP pose towards the keyframe they
  // came from (measured on templeRing: 1.6 deg from the keyframe, 6.4 deg from the truth, for a
  // view 7.7 deg away). So each feature is matched in the neighbouring keyframes (known poses,
  // epipolar check) and placed where the views agree: triangulated when at least two
  // neighbours agree on one point (two views alone always agree with a match near its epipolar
  // line, right or wrong: on the weak texture of dino most such points were wrong) and the
  // rays meet at a usable angle; else at the mesh depth when a neighbour sees it there (short
  // baselines of a video capture, smooth surfaces). A feature no neighbour confirms is left out.
  const double min_angle = options_.relocalization_min_angle_deg * M_PI / 180;
  const double max_error = options_.relocalization_max_point_error_px;
  struct Seen {
    size_t view;
    cv::Point2f pixel;
  };
  std::vector<std::vector<Seen>> seen;  // per feature of the keyframe: its matches in the neighbours
  std::vector<std::vector<cv::DMatch>> knn;
  std::vector<std::pair<double, size_t>> nearest;
  std::vector<WorldToCamera> poses;
  std::vector<Eigen::Vector2d> normalised;
  std::vector<Eigen::Vector3d> point;
  std::vector<char> placed;
  const auto errorIn = [&](size_t view, const cv::Point2f& pixel, const Eigen::Vector3d& x) {
    const KeyframeFeatures& v = views[view];
    if (!(v.pose.apply(x).z() > 0)) return std::numeric_limits<double>::infinity();
    return (projectIdeal(v.k, v.pose, x) - Eigen::Vector2d(pixel.x, pixel.y)).norm();
  };
  for (size_t a = 0; a < views.size(); ++a) {
    const KeyframeFeatures& va = views[a];
    // Neighbours: the nearest camera centres among the keyframes that look the same way.
    nearest.clear();
    for (size_t b = 0; b < views.size(); ++b) {
      if (b == a || views[b].descriptors.empty()) continue;
      if (va.pose.opticalAxis().dot(views[b].pose.opticalAxis()) < std::cos(options_.relocalization_neighbour_max_deg * M_PI / 180))
        continue;
      nearest.emplace_back((va.pose.cameraCentre() - views[b].pose.cameraCentre()).norm(), b);
    }
    std::sort(nearest.begin(), nearest.end());
    nearest.resize(std::min(nearest.size(), size_t(std::max(0, options_.relocalization_neighbours))));
    seen.assign(va.keypoints.size(), {});
    for (const auto& [distance, b] : nearest) {
      if (va.descriptors.empty()) break;
      const KeyframeFeatures& vb = views[b];
      const Eigen::Matrix3d f = fundamental(va, vb);
      knn.clear();
      matcher_.knnMatch(va.descriptors, vb.descriptors, knn, 2);
      for (const auto& m : knn) {
        if (m.empty()) continue;
        if (m.size() == 2 && !(m[0].distance < options_.orb_ratio * m[1].distance)) continue;
        const cv::Point2f& xa = va.keypoints[size_t(m[0].queryIdx)].pt;
        const cv::Point2f& xb = vb.keypoints[size_t(m[0].trainIdx)].pt;
        if (epipolarDistance(f, xa, xb) <= max_error) seen[size_t(m[0].queryIdx)].push_back({b, xb});
      }
    }
    point.assign(va.keypoints.size(), Eigen::Vector3d::Zero());
    placed.assign(va.keypoints.size(), 0);
    for (size_t i = 0; i < va.keypoints.size(); ++i) {
      if (seen[i].empty()) continue;
      const cv::Point2f& xa = va.keypoints[i].pt;
      // Triangulated from all the views, once more from those that agree with it.
      std::vector<Seen> agree = seen[i];
      Eigen::Vector3d x = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
      for (int round = 0; round < 2 && agree.size() >= 2; ++round) {
        poses.assign(1, va.pose);
        normalised.assign(1, toNormalised(va.k, xa));
        for (const Seen& o : agree) {
          poses.push_back(views[o.view].pose);
          normalised.push_back(toNormalised(views[o.view].k, o.pixel));
        }
        x = triangulateLinear(poses, normalised);
        if (!x.allFinite() || errorIn(a, xa, x) > max_error) {
          agree.clear();
          break;
        }
        std::vector<Seen> kept;
        for (const Seen& o : agree)
          if (errorIn(o.view, o.pixel, x) <= max_error) kept.push_back(o);
        agree.swap(kept);
      }
      double widest = 0;
      for (const Seen& o : agree) widest = std::max(widest, triangulationAngle(x, va.pose.cameraCentre(), views[o.view].pose.cameraCentre()));
      if (agree.size() >= 2 && x.allFinite() && widest >= min_angle) {
        point[i] = x;
        placed[i] = 2;
        continue;
      }
      if (!finite(va.mesh_point[i])) continue;
      for (const Seen& o : seen[i])
        if (errorIn(o.view, o.pixel, va.mesh_point[i]) <= max_error) {
          point[i] = va.mesh_point[i];
          placed[i] = 1;
          break;
        }
    }
    Entry entry;
    entry.keyframe = va.keyframe;
    for (size_t i = 0; i < va.keypoints.size(); ++i) {
      if (!placed[i]) continue;
      (placed[i] == 2 ? stats_.triangulated : stats_.mesh_confirmed)++;
      entry.points.emplace_back(float(point[i].x()), float(point[i].y()), float(point[i].z()));
      entry.descriptors.push_back(va.descriptors.row(int(i)));
    }
    stats_.unconfirmed += va.keypoints.size() - entry.points.size();
    if (int(entry.points.size()) < options_.min_relocalization_inliers) continue;
    makeThumbnail(va.grey, cv::Mat(), entry.thumbnail, unused_weight);
    entries_.push_back(std::move(entry));
  }
}

TrackingResult Relocalizer::relocalize(const cv::Mat& live_grey, const CameraIntrinsics& live_view, const cv::Mat& exclude) {
  TrackingResult result;
  candidates_.clear();
  if (live_grey.empty() || live_grey.type() != CV_8UC1) {
    result.failure = "live frame is not a CV_8UC1 grey image";
    return result;
  }
  if (live_view.width != live_grey.cols || live_view.height != live_grey.rows) {
    result.failure = "live view intrinsics do not match the live frame size";
    return result;
  }
  if (live_view.hasDistortion()) {
    result.failure = "live view must be pinhole (undistort the live frame first)";
    return result;
  }
  if (!exclude.empty() && (exclude.type() != CV_8UC1 || exclude.size() != live_grey.size())) {
    result.failure = "exclude mask is not CV_8U of the live frame's size";
    return result;
  }
  if (entries_.empty()) {
    result.failure = "no keyframes to relocalize against";
    return result;
  }

  // ---- Retrieval: the keyframes whose thumbnails correlate best with the live frame's ----
  makeThumbnail(live_grey, exclude, thumbnail_, weight_);
  scores_.clear();
  for (size_t i = 0; i < entries_.size(); ++i) scores_.emplace_back(correlation(entries_[i].thumbnail, thumbnail_, weight_), i);
  const size_t wanted = std::min(entries_.size(), size_t(std::max(1, options_.retrieval_candidates)));
  std::partial_sort(scores_.begin(), scores_.begin() + wanted, scores_.end(),
                    [](const auto& a, const auto& b) { return a.first > b.first; });

  // ---- ORB in the live frame, away from the excluded region ----
  if (exclude.empty()) {
    feature_mask_.release();
  } else {
    if (roi_kernel_.empty()) {
      exclude.copyTo(feature_mask_);
    } else {
      cv::dilate(exclude, feature_mask_, roi_kernel_);
    }
    cv::compare(feature_mask_, 0, feature_mask_, cv::CMP_EQ);
  }
  detectSpread(live_grey, feature_mask_, keypoints_, descriptors_);
  result.corners = int(keypoints_.size());
  if (result.corners < options_.min_relocalization_inliers) {
    result.failure = "too few ORB features in the live frame";
    return result;
  }

  // ---- Per candidate: ratio-test matches to its 3D points, EPnP + RANSAC, refinement, gate;
  // then all the candidates' matches together (a view between two keyframes, as in the middle
  // of a gap, shares part of the scene with each, and enough with neither alone) ----
  PoseSolver::Gate gate;
  gate.reprojection_px = options_.relocalization_reprojection_px;
  gate.iterations = options_.relocalization_ransac_iterations;
  gate.min_inliers = options_.min_relocalization_inliers;
  gate.min_inlier_ratio = options_.min_relocalization_inlier_ratio;
  gate.max_rms_px = options_.max_relocalization_rms_px;
  const cv::Matx33d k = live_view.cameraMatrix();
  result.failure = "no keyframe matched";
  bool have_best = false;
  const auto keepBetter = [&](const TrackingResult& attempt) {
    // One that passes the gate beats one that does not, then more inliers.
    if (!have_best || (attempt.ok && !result.ok) || (attempt.ok == result.ok && attempt.inliers > result.inliers)) {
      result = attempt;
      have_best = true;
    }
  };
  pooled_.assign(keypoints_.size(), {});
  for (size_t c = 0; c < wanted; ++c) {
    const Entry& entry = entries_[scores_[c].second];
    candidates_.push_back(entry.keyframe);
    knn_.clear();  // knnMatch appends
    matcher_.knnMatch(descriptors_, entry.descriptors, knn_, 2);
    object_.clear();
    image_.clear();
    for (const auto& m : knn_) {
      if (m.empty()) continue;
      if (m.size() == 2 && !(m[0].distance < options_.orb_ratio * m[1].distance)) continue;
      object_.push_back(entry.points[size_t(m[0].trainIdx)]);
      image_.push_back(keypoints_[size_t(m[0].queryIdx)].pt);
      Pooled& pooled = pooled_[size_t(m[0].queryIdx)];  // per live feature, the closest descriptor
      if (int(m[0].distance) < pooled.distance) pooled = {int(m[0].distance), entry.points[size_t(m[0].trainIdx)]};
    }
    TrackingResult attempt;
    attempt.corners = result.corners;
    attempt.tracked = int(object_.size());
    attempt.keyframe = entry.keyframe;
    solver_.solve(object_, image_, k, nullptr, gate, attempt);
    keepBetter(attempt);
  }
  if (wanted > 1) {
    object_.clear();
    image_.clear();
    for (size_t q = 0; q < pooled_.size(); ++q)
      if (pooled_[q].distance < Pooled{}.distance) {
        object_.push_back(pooled_[q].point);
        image_.push_back(keypoints_[q].pt);
      }
    TrackingResult attempt;
    attempt.corners = result.corners;
    attempt.tracked = int(object_.size());
    attempt.keyframe = candidates_.front();
    solver_.solve(object_, image_, k, nullptr, gate, attempt);
    keepBetter(attempt);
  }
  return result;
}

}  // namespace diminish
