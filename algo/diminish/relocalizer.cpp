#include "algo/diminish/relocalizer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <utility>

#include <opencv2/core/hal/hal.hpp>
#include <opencv2/flann.hpp>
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
      roi_kernel_(options.roi_margin_px > 0 ? cv::getStructuringElement(
                                                  cv::MORPH_RECT, cv::Size(2 * options.roi_margin_px + 1, 2 * options.roi_margin_px + 1))
                                            : cv::Mat()) {
  if (binary()) {
    detector_ = cv::ORB::create(featureBudget() * kOrbOversampling);
  } else {
    detector_ = cv::SIFT::create(featureBudget() * kSiftOversampling, 3, options.sift_contrast_threshold);
  }
}

int Relocalizer::featureBudget() const {
  return std::max(1, binary() ? options_.orb_features : options_.sift_features);
}

cv::Ptr<cv::DescriptorMatcher> Relocalizer::makeMatcher() const {
  if (binary()) return cv::makePtr<cv::BFMatcher>(cv::NORM_HAMMING);
  // Randomised k-d trees: an exhaustive L2 search of 128 floats against tens of thousands of
  // keyframe features would take most of the time budget.
  return cv::makePtr<cv::FlannBasedMatcher>(cv::makePtr<cv::flann::KDTreeIndexParams>(4),
                                            cv::makePtr<cv::flann::SearchParams>(32));
}

double Relocalizer::descriptorDistance(const cv::Mat& a, int row_a, const cv::Mat& b, int row_b) const {
  if (binary()) return cv::hal::normHamming(a.ptr<uchar>(row_a), b.ptr<uchar>(row_b), a.cols);
  return std::sqrt(cv::hal::normL2Sqr_(a.ptr<float>(row_a), b.ptr<float>(row_b), a.cols));
}

void Relocalizer::detectSpread(const cv::Mat& grey, const cv::Mat& mask, std::vector<cv::KeyPoint>& keypoints,
                               cv::Mat& descriptors) {
  // A detector keeps the strongest features of the whole image. A strongly textured object (the
  // object to diminish itself: eval's pasted box took ~200 of 1000 ORB features on dino and left
  // the dinosaur a third of the matches it needs) then starves the rest of the scene. So more
  // are detected, and the budget is dealt out over a grid of cells in turns, strongest first.
  if (binary()) {
    detector_->detect(grey, detected_, mask);
  } else {
    detector_->detectAndCompute(grey, mask, detected_, detected_descriptors_);  // one pyramid for both
  }
  const int cell = std::max(32, std::min(grey.cols, grey.rows) / 3);
  const int columns = (grey.cols + cell - 1) / cell, rows = (grey.rows + cell - 1) / cell;
  cells_.resize(size_t(columns * rows));
  for (auto& c : cells_) c.clear();
  for (size_t i = 0; i < detected_.size(); ++i) {
    const cv::KeyPoint& k = detected_[i];
    const int x = std::clamp(int(k.pt.x) / cell, 0, columns - 1), y = std::clamp(int(k.pt.y) / cell, 0, rows - 1);
    cells_[size_t(y * columns + x)].push_back(i);
  }
  for (auto& c : cells_)
    std::sort(c.begin(), c.end(), [&](size_t a, size_t b) { return detected_[a].response > detected_[b].response; });
  chosen_.clear();
  const size_t budget = size_t(featureBudget());
  for (size_t turn = 0; chosen_.size() < budget; ++turn) {
    bool any = false;
    for (const auto& c : cells_)
      if (turn < c.size() && chosen_.size() < budget) {
        chosen_.push_back(c[turn]);
        any = true;
      }
    if (!any) break;
  }
  keypoints.clear();
  for (size_t i : chosen_) keypoints.push_back(detected_[i]);
  if (binary()) {
    detector_->compute(grey, keypoints, descriptors);  // drops those too close to the border
  } else {
    descriptors.create(int(chosen_.size()), detected_descriptors_.cols, detected_descriptors_.type());
    for (size_t r = 0; r < chosen_.size(); ++r) detected_descriptors_.row(int(chosen_[r])).copyTo(descriptors.row(int(r)));
  }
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
// What a match between two keyframes must satisfy: the epipolar line of the fundamental matrix, or,
// for two views from one centre (a rotation-only model: no baseline, no epipolar geometry), the
// homography K_b R K_a^-1 that then maps every point, whatever its depth.
struct PairGeometry {
  Eigen::Matrix3d matrix;  // F, or H when `same_centre`
  bool same_centre = false;
};

PairGeometry pairGeometry(const KeyframeFeatures& a, const KeyframeFeatures& b) {
  const RelativePose m = relativePose(a.pose, b.pose);
  Eigen::Matrix3d ka, kb;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      ka(r, c) = a.k(r, c);
      kb(r, c) = b.k(r, c);
    }
  if (m.translation.norm() < 1e-9) return {kb * m.rotation * ka.inverse(), true};
  Eigen::Matrix3d tx;
  tx << 0, -m.translation.z(), m.translation.y(), m.translation.z(), 0, -m.translation.x(), -m.translation.y(),
      m.translation.x(), 0;
  return {kb.inverse().transpose() * tx * m.rotation * ka.inverse(), false};
}

// The distance of xb from where the pair's geometry allows it (the epipolar line, or H xa).
double pairDistance(const PairGeometry& g, const cv::Point2f& xa, const cv::Point2f& xb) {
  const Eigen::Vector3d v = g.matrix * Eigen::Vector3d(xa.x, xa.y, 1);
  if (g.same_centre) return v.z() > 0 ? std::hypot(v.x() / v.z() - xb.x, v.y() / v.z() - xb.y) : 1e9;
  const double norm = std::hypot(v.x(), v.y());
  return norm > 0 ? std::abs(v.dot(Eigen::Vector3d(xb.x, xb.y, 1))) / norm : 1e9;
}

}  // namespace

std::string Relocalizer::featureKind() const {
  const TrackingOptions& o = options_;
  char kind[256];
  if (binary())
    std::snprintf(kind, sizeof kind, "orb n=%d", o.orb_features);
  else
    std::snprintf(kind, sizeof kind, "sift n=%d contrast=%g", o.sift_features, o.sift_contrast_threshold);
  char placement[256];
  std::snprintf(placement, sizeof placement, " ratio=%g neighbours=%d within=%gdeg angle=%gdeg error=%gpx rim=%g mesh=%d min=%d",
                o.orb_ratio, o.relocalization_neighbours, o.relocalization_neighbour_max_deg, o.relocalization_min_angle_deg,
                o.relocalization_max_point_error_px, o.relocalization_rim_margin, o.relocalization_mesh_depth_points ? 1 : 0,
                o.min_relocalization_inliers);
  return std::string(kind) + placement;
}

void Relocalizer::storeFeatures(TexturedModel& model) const {
  const std::string kind = featureKind();
  for (Keyframe& kf : model.keyframes) kf.features = {};
  for (const Entry& e : entries_) {
    if (e.keyframe < 0 || size_t(e.keyframe) >= model.keyframes.size()) continue;
    RelocalizationFeatures& f = model.keyframes[size_t(e.keyframe)].features;
    f.kind = kind;
    f.pixels = e.pixels;
    f.points.clear();
    for (const cv::Point3f& p : e.points) f.points.emplace_back(p.x, p.y, p.z);
    f.descriptors = e.descriptors.clone();
  }
}

std::vector<size_t> Relocalizer::nearestCameras(const WorldToCamera& pose, const std::vector<const WorldToCamera*>& poses,
                                                size_t count, size_t skip) const {
  std::vector<std::pair<double, size_t>> nearest;
  const double min_dot = std::cos(options_.relocalization_neighbour_max_deg * M_PI / 180);
  for (size_t b = 0; b < poses.size(); ++b) {
    if (b == skip || !poses[b] || pose.opticalAxis().dot(poses[b]->opticalAxis()) < min_dot) continue;
    nearest.emplace_back((pose.cameraCentre() - poses[b]->cameraCentre()).norm(), b);
  }
  std::sort(nearest.begin(), nearest.end());
  nearest.resize(std::min(nearest.size(), count));
  std::vector<size_t> out;
  for (const auto& n : nearest) out.push_back(n.second);
  return out;
}

std::vector<size_t> Relocalizer::neighboursOf(size_t a, const std::vector<const WorldToCamera*>& poses) const {
  return nearestCameras(*poses[a], poses, size_t(std::max(0, options_.relocalization_neighbours)), a);
}

bool Relocalizer::buildFromStored(const TexturedModel& model) {
  const std::string kind = featureKind();
  const int type = binary() ? CV_8UC1 : CV_32FC1;
  std::vector<double> depths;
  cv::Mat grey_buffer, unused_weight;
  for (size_t k = 0; k < model.keyframes.size(); ++k) {
    const Keyframe& kf = model.keyframes[k];
    const RelocalizationFeatures& f = kf.features;
    if (f.empty() || f.kind != kind || f.descriptors.type() != type || f.descriptors.rows != int(f.points.size())) continue;
    Entry entry;
    entry.keyframe = int(k);
    entry.pose = kf.pose;
    entry.descriptors = f.descriptors;
    entry.pixels = f.pixels;
    for (const Eigen::Vector3f& p : f.points) {
      entry.points.emplace_back(p.x(), p.y(), p.z());
      depths.push_back(kf.pose.apply(p.cast<double>()).z());
    }
    stats_.stored += entry.points.size();
    if (!kf.image.empty()) makeThumbnail(greyOf(kf.image, grey_buffer), cv::Mat(), entry.thumbnail, unused_weight);
    entries_.push_back(std::move(entry));
  }
  if (entries_.empty()) return false;
  // Neighbours as build() chooses them.
  std::vector<const WorldToCamera*> poses;
  for (const Entry& e : entries_) poses.push_back(&model.keyframes[size_t(e.keyframe)].pose);
  for (size_t a = 0; a < entries_.size(); ++a)
    for (size_t b : neighboursOf(a, poses)) entries_[a].neighbours.push_back(int(b));
  finishBuild(depths);
  return true;
}

void Relocalizer::build(const TexturedModel& model) {
  entries_.clear();
  stats_ = {};
  from_stored_ = buildFromStored(model);
  if (from_stored_) return;
  entries_.clear();
  std::vector<std::pair<CameraIntrinsics, std::unique_ptr<ImageUndistorter>>> undistorters;
  cv::Mat grey_buffer, undistorted, depth_mask, unused_weight, rim_distance;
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
    if (options_.relocalization_rim_margin > 0 && !v.keypoints.empty()) {
      // Features at the rim of the model's coverage are most often on an occluding contour (an
      // object against its background): where they are depends on the viewpoint, so they are not
      // one 3D point, and placed as one they pull the pose towards the keyframe's viewpoint.
      cv::distanceTransform(depth_mask, rim_distance, cv::DIST_L2, 3);
      std::vector<cv::KeyPoint> kept;
      cv::Mat kept_descriptors;
      for (size_t i = 0; i < v.keypoints.size(); ++i) {
        const cv::KeyPoint& kp = v.keypoints[i];
        const int x = std::clamp(int(kp.pt.x + 0.5f), 0, rim_distance.cols - 1), y = std::clamp(int(kp.pt.y + 0.5f), 0, rim_distance.rows - 1);
        if (rim_distance.at<float>(y, x) < options_.relocalization_rim_margin * std::max(2.0f, kp.size / 2)) continue;
        kept.push_back(kp);
        kept_descriptors.push_back(v.descriptors.row(int(i)));
      }
      v.keypoints.swap(kept);
      v.descriptors = kept_descriptors;
    }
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
  std::vector<const WorldToCamera*> view_poses;  // none for a view without features
  for (const KeyframeFeatures& v : views) view_poses.push_back(v.descriptors.empty() ? nullptr : &v.pose);
  std::vector<WorldToCamera> poses;
  std::vector<Eigen::Vector2d> normalised;
  std::vector<Eigen::Vector3d> point;
  std::vector<char> placed;
  std::vector<cv::Ptr<cv::DescriptorMatcher>> view_matchers(views.size());  // trained on each view's features
  std::vector<int> view_entry(views.size(), -1);
  std::vector<std::vector<size_t>> entry_neighbours;  // per entry: the views it was matched with
  std::vector<double> depths;                         // of the placed points, in their keyframes
  const auto errorIn = [&](size_t view, const cv::Point2f& pixel, const Eigen::Vector3d& x) {
    const KeyframeFeatures& v = views[view];
    if (!(v.pose.apply(x).z() > 0)) return std::numeric_limits<double>::infinity();
    return (projectIdeal(v.k, v.pose, x) - Eigen::Vector2d(pixel.x, pixel.y)).norm();
  };
  for (size_t a = 0; a < views.size(); ++a) {
    const KeyframeFeatures& va = views[a];
    const std::vector<size_t> nearest = neighboursOf(a, view_poses);
    seen.assign(va.keypoints.size(), {});
    for (size_t b : nearest) {
      if (va.descriptors.empty()) break;
      const KeyframeFeatures& vb = views[b];
      const PairGeometry geometry = pairGeometry(va, vb);
      if (!view_matchers[b]) {
        view_matchers[b] = makeMatcher();
        view_matchers[b]->add(std::vector<cv::Mat>{vb.descriptors});
        view_matchers[b]->train();
      }
      knn.clear();
      view_matchers[b]->knnMatch(va.descriptors, knn, 2);
      for (const auto& m : knn) {
        if (m.empty()) continue;
        if (m.size() == 2 && !(m[0].distance < options_.orb_ratio * m[1].distance)) continue;
        const cv::Point2f& xa = va.keypoints[size_t(m[0].queryIdx)].pt;
        const cv::Point2f& xb = vb.keypoints[size_t(m[0].trainIdx)].pt;
        if (pairDistance(geometry, xa, xb) <= max_error) seen[size_t(m[0].queryIdx)].push_back({b, xb});
      }
    }
    point.assign(va.keypoints.size(), Eigen::Vector3d::Zero());
    placed.assign(va.keypoints.size(), 0);
    for (size_t i = 0; i < va.keypoints.size(); ++i) {
      // A model of one keyframe (a still camera's) has no other view to confirm its points in:
      // the mesh's depth is all there is.
      if (views.size() == 1 && options_.relocalization_mesh_depth_points && finite(va.mesh_point[i])) {
        point[i] = va.mesh_point[i];
        placed[i] = 1;
        continue;
      }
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
      if (!options_.relocalization_mesh_depth_points || !finite(va.mesh_point[i])) continue;
      for (const Seen& o : seen[i])
        if (errorIn(o.view, o.pixel, va.mesh_point[i]) <= max_error) {
          point[i] = va.mesh_point[i];
          placed[i] = 1;
          break;
        }
    }
    Entry entry;
    entry.keyframe = va.keyframe;
    entry.pose = va.pose;
    for (size_t i = 0; i < va.keypoints.size(); ++i) {
      if (!placed[i]) continue;
      (placed[i] == 2 ? stats_.triangulated : stats_.mesh_confirmed)++;
      entry.points.emplace_back(float(point[i].x()), float(point[i].y()), float(point[i].z()));
      entry.pixels.push_back(va.keypoints[i].pt);
      entry.descriptors.push_back(va.descriptors.row(int(i)));
      depths.push_back(va.pose.apply(point[i]).z());
    }
    stats_.unconfirmed += va.keypoints.size() - entry.points.size();
    if (int(entry.points.size()) < options_.min_relocalization_inliers) continue;
    makeThumbnail(va.grey, cv::Mat(), entry.thumbnail, unused_weight);
    view_entry[a] = int(entries_.size());
    entry_neighbours.push_back(nearest);
    entries_.push_back(std::move(entry));
  }
  for (size_t e = 0; e < entries_.size(); ++e)
    for (size_t view : entry_neighbours[e])
      if (view_entry[view] >= 0) entries_[e].neighbours.push_back(view_entry[view]);
  finishBuild(depths);
}

void Relocalizer::finishBuild(const std::vector<double>& depths_in) {
  std::vector<double> depths = depths_in;
  // One point seen from several keyframes is triangulated in each a little differently: within
  // a few tenths of a percent of its depth at these baselines. 2% of the median depth tells such
  // copies from another point with a similar descriptor.
  if (!depths.empty()) {
    std::nth_element(depths.begin(), depths.begin() + long(depths.size() / 2), depths.end());
    point_tolerance_ = 0.02 * depths[depths.size() / 2];
  }
  // The index of every entry's features, for the votes.
  index_ = makeMatcher();
  owner_.clear();
  std::vector<cv::Mat> all;
  for (size_t e = 0; e < entries_.size(); ++e) {
    for (int r = 0; r < entries_[e].descriptors.rows; ++r) owner_.emplace_back(int(e), r);
    all.push_back(entries_[e].descriptors);
  }
  if (!all.empty()) {
    cv::Mat joined;
    cv::vconcat(all, joined);
    index_->add(std::vector<cv::Mat>{joined});
    index_->train();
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

  live_view_ = live_view;
  using Clock = std::chrono::steady_clock;
  times_ = {};
  Clock::time_point mark = Clock::now();
  const auto lap = [&mark] {
    const Clock::time_point now = Clock::now();
    const double ms = std::chrono::duration<double, std::milli>(now - mark).count();
    mark = now;
    return ms;
  };

  // ---- Features in the live frame, away from the excluded region ----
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
  times_.features = lap();
  result.corners = int(keypoints_.size());
  if (result.corners < options_.min_relocalization_inliers) {
    result.failure = "too few features in the live frame";
    return result;
  }

  PoseSolver::Gate gate;
  gate.reprojection_px = options_.relocalization_reprojection_px;
  gate.iterations = options_.relocalization_ransac_iterations;
  gate.min_inliers = options_.min_relocalization_inliers;
  gate.min_inlier_ratio = options_.min_relocalization_inlier_ratio;
  gate.max_rms_px = options_.max_relocalization_rms_px;
  const cv::Matx33d k = live_view.cameraMatrix();
  result.failure = "no keyframe matched";
  bool have_best = false;
  bool replaced = false;  // by the last attempt
  const auto keepBetter = [&](const TrackingResult& attempt) {
    // One that passes the gate beats one that does not, then more inliers.
    replaced = !have_best || (attempt.ok && !result.ok) || (attempt.ok == result.ok && attempt.inliers > result.inliers);
    if (replaced) {
      result = attempt;
      have_best = true;
    }
  };
  const auto attempt = [&](int keyframe, const WorldToCamera* guess, const PoseSolver::Gate& with) {
    TrackingResult a;
    a.corners = result.corners;
    a.tracked = int(object_.size());
    a.keyframe = keyframe;
    solver_.solve(object_, image_, k, guess, with, a);
    keepBetter(a);
    return a;
  };

  const size_t wanted = std::min(entries_.size(), size_t(std::max(1, options_.retrieval_candidates)));
  use_.assign(entries_.size(), 0);
  if (options_.retrieval == TrackingOptions::Retrieval::Voting) {
    // ---- Votes of the nearest descriptors among all keyframes; the matches to the best-voted
    // keyframes and their neighbours, pooled ----
    retrieveByVotes(wanted);
    times_.retrieval = lap();
    if (candidates_.empty()) return result;
    attempt(candidates_.front(), nullptr, gate);
    times_.first_pose = lap();
  } else {
    // ---- Thumbnails: per candidate, ratio-test matches to its 3D points, EPnP + RANSAC; then
    // all the candidates' matches together (a view between two keyframes, as in the middle of a
    // gap, shares part of the scene with each, and enough with neither alone) ----
    retrieveByThumbnails(live_grey, exclude, wanted);
    pooled_.assign(keypoints_.size(), {});
    for (size_t c = 0; c < wanted; ++c) {
      const size_t e = scores_[c].second;
      const Entry& entry = entries_[e];
      knn_.clear();  // knnMatch appends
      cv::BFMatcher(binary() ? cv::NORM_HAMMING : cv::NORM_L2).knnMatch(descriptors_, entry.descriptors, knn_, 2);
      object_.clear();
      image_.clear();
      for (const auto& m : knn_) {
        if (m.empty()) continue;
        if (m.size() == 2 && !(m[0].distance < options_.orb_ratio * m[1].distance)) continue;
        object_.push_back(entry.points[size_t(m[0].trainIdx)]);
        image_.push_back(keypoints_[size_t(m[0].queryIdx)].pt);
        Pooled& pooled = pooled_[size_t(m[0].queryIdx)];  // per live feature, the closest descriptor
        if (m[0].distance < pooled.distance) pooled = {m[0].distance, entry.points[size_t(m[0].trainIdx)]};
      }
      attempt(entry.keyframe, nullptr, gate);
    }
    if (wanted > 1) {
      usePooledMatches();
      attempt(candidates_.front(), nullptr, gate);
    }
  }

  // ---- A frame registered since, as one more keyframe: ratio-test matches to its points ----
  // Only when the model's keyframes alone give no pose: the chain reaches views they cannot
  // (stills several steps from a keyframe), but each link passes its error on, and along a video
  // the links pile up (KITTI-07 under light, every frame preferring the last: 0.53 degrees at
  // one frame, 1.08 eleven frames later).
  bool through_registered = false;
  if (!registered_.points.empty() && !result.ok) {
    knn_.clear();
    cv::BFMatcher(binary() ? cv::NORM_HAMMING : cv::NORM_L2).knnMatch(descriptors_, registered_.descriptors, knn_, 2);
    object_.clear();
    image_.clear();
    for (const auto& m : knn_) {
      if (m.empty() || (m.size() == 2 && !(m[0].distance < options_.orb_ratio * m[1].distance))) continue;
      object_.push_back(registered_.points[size_t(m[0].trainIdx)]);
      image_.push_back(keypoints_[size_t(m[0].queryIdx)].pt);
    }
    attempt(registered_.keyframe, nullptr, gate);
    through_registered = replaced;
  }

  // ---- Guided search: the candidates' (and their neighbours') points projected with the best
  // pose so far, matched near where they land, solved again: twice, the second time closer ----
  if (options_.relocalization_guided_search && result.inliers >= 6) {
    guide_with_registered_ = through_registered;
    if (through_registered) {
      for (size_t e : registered_.near) use_[e] = 1;
    } else {
      for (size_t c = 0; c < candidates_.size() && c < wanted; ++c) {
        const auto it = std::find_if(entries_.begin(), entries_.end(), [&](const Entry& e) { return e.keyframe == candidates_[c]; });
        const size_t e = size_t(it - entries_.begin());
        use_[e] = 1;
        for (int n : entries_[e].neighbours) use_[size_t(n)] = 1;
      }
    }
    const int keyframe = result.keyframe;
    const WorldToCamera first = result.pose;
    // Near a right pose most of the guided matches agree with it (measured: 0.6-0.95 of them);
    // near a wrong one, only the few the search let in by chance.
    PoseSolver::Gate guided = gate;
    guided.min_inlier_ratio = std::max(gate.min_inlier_ratio, options_.relocalization_guided_min_ratio);
    guidedMatches(first, k, options_.relocalization_guided_radius_px);
    const TrackingResult wide = attempt(keyframe, &first, guided);
    bool confirmed = false;  // by the close solve
    if (wide.inliers >= 6 && options_.relocalization_final_px > 0) {
      // Closer, and solved with only the points that agree within relocalization_final_px: the
      // wide disc lets in points a few pixels off (features on contours, which move with the
      // viewpoint), and many such pull the pose along the direction a narrow field of view
      // leaves weakest (a turn about the object against a sideways shift).
      PoseSolver::Gate tight = guided;
      tight.reprojection_px = options_.relocalization_final_px;
      guidedMatches(wide.pose, k, options_.relocalization_guided_radius_px / 2);
      TrackingResult fine;
      fine.corners = result.corners;
      fine.tracked = int(object_.size());
      fine.keyframe = keyframe;
      solver_.solve(object_, image_, k, &wide.pose, tight, fine);
      // The tight pose replaces the wide one when it passes and most of the wide one's inliers
      // agree with it; where only a minority do (templeRing: 100 of ~300, and 1.0 deg off where
      // the wide pose was 0.1), the bound cuts into the good points' own spread.
      if (fine.ok && 2 * fine.inliers >= wide.inliers) {
        result = fine;
        confirmed = true;
      }
    }
    // A pose the close solve does not confirm needs more support: on dino such poses were right
    // with 74 and 81 inliers and 1.3 degrees wrong with 33.
    if (options_.relocalization_final_px > 0 && !confirmed) {
      result.confirmed = false;
      if (result.ok && result.inliers < options_.relocalization_unconfirmed_min_inliers) {
        result.ok = false;
        result.failure = "too few inliers for a pose the close solve does not confirm";
      }
    }
  }
  times_.guided = lap();
  return result;
}

void Relocalizer::matchesAt(const WorldToCamera& pose, const CameraIntrinsics& live_view, double max_px,
                            std::vector<cv::Point2f>& pixels, std::vector<cv::Point3f>& points) const {
  pixels.clear();
  points.clear();
  const double max2 = max_px * max_px;
  for (size_t i = 0; i < object_.size() && i < image_.size(); ++i) {
    const Eigen::Vector3d c = pose.apply(Eigen::Vector3d(object_[i].x, object_[i].y, object_[i].z));
    if (!(c.z() > 0)) continue;
    const double du = live_view.fx * c.x() / c.z() + live_view.cx - image_[i].x;
    const double dv = live_view.fy * c.y() / c.z() + live_view.cy - image_[i].y;
    if (!(du * du + dv * dv <= max2)) continue;
    pixels.push_back(image_[i]);
    points.push_back(object_[i]);
  }
}

void Relocalizer::rememberRegisteredFrame(const WorldToCamera& pose, const cv::Mat& depth, const CameraIntrinsics& depth_view,
                                          const cv::Mat& exclude) {
  registered_.points.clear();
  registered_.near.clear();
  if (depth.empty() || depth.type() != CV_32FC1 || depth.cols != depth_view.width || depth.rows != depth_view.height ||
      live_view_.width <= 0 || entries_.empty())
    return;
  const bool masked = !exclude.empty() && exclude.type() == CV_8UC1 && exclude.cols == live_view_.width &&
                      exclude.rows == live_view_.height;
  const double sx = double(depth_view.width) / live_view_.width, sy = double(depth_view.height) / live_view_.height;
  const CameraToWorld to_world = pose.inverse();
  std::vector<int> rows;
  for (size_t i = 0; i < keypoints_.size(); ++i) {
    const cv::Point2f& px = keypoints_[i].pt;
    if (masked && exclude.at<uchar>(std::clamp(int(px.y), 0, exclude.rows - 1), std::clamp(int(px.x), 0, exclude.cols - 1)))
      continue;
    const int u = int((px.x + 0.5) * sx), v = int((px.y + 0.5) * sy);
    if (u < 1 || v < 1 || u >= depth.cols - 1 || v >= depth.rows - 1) continue;
    // The surface there, and the same around it: a feature on a silhouette takes no depth.
    const float z = depth.at<float>(v, u);
    if (!(z > 0) || !std::isfinite(z)) continue;
    bool flat = true;
    for (int dv = -1; dv <= 1 && flat; ++dv)
      for (int du = -1; du <= 1 && flat; ++du) {
        const float n = depth.at<float>(v + dv, u + du);
        flat = n > 0 && std::abs(n - z) <= 0.02f * z;
      }
    if (!flat) continue;
    const Eigen::Vector3d camera((px.x - live_view_.cx) / live_view_.fx * z, (px.y - live_view_.cy) / live_view_.fy * z, z);
    const Eigen::Vector3d world = to_world.apply(camera);
    registered_.points.emplace_back(float(world.x()), float(world.y()), float(world.z()));
    rows.push_back(int(i));
  }
  if (int(registered_.points.size()) < options_.min_relocalization_inliers) {
    registered_.points.clear();
    return;
  }
  registered_.descriptors.create(int(rows.size()), descriptors_.cols, descriptors_.type());
  for (size_t r = 0; r < rows.size(); ++r) descriptors_.row(rows[r]).copyTo(registered_.descriptors.row(int(r)));
  // The entries nearest it, chosen as a keyframe's neighbours are, for the guided search: as many
  // as the retrieved candidates and their neighbours would bring in.
  std::vector<const WorldToCamera*> poses;
  for (const Entry& e : entries_) poses.push_back(&e.pose);
  const size_t count = size_t(std::max(1, options_.relocalization_neighbours + options_.retrieval_candidates));
  registered_.near = nearestCameras(pose, poses, count, poses.size());
  registered_.keyframe = registered_.near.empty() ? -1 : entries_[registered_.near.front()].keyframe;
  if (registered_.near.empty()) registered_.points.clear();
}

void Relocalizer::retrieveByVotes(size_t wanted) {
  // Each live feature's nearest descriptors among all the keyframes. One scene point is usually in
  // several keyframes with nearly the same descriptor, so the ratio test compares the nearest with
  // the nearest that is another point (farther than point_tolerance_); every keyframe that holds
  // the point among the hits before that one gets the feature's vote.
  const int k = int(std::min<size_t>(8, owner_.size()));
  knn_.clear();
  index_->knnMatch(descriptors_, knn_, k);
  scores_.assign(entries_.size(), {0.0, 0});
  for (size_t e = 0; e < entries_.size(); ++e) scores_[e].second = e;
  pooled_.assign(keypoints_.size(), {});
  const float tolerance2 = float(point_tolerance_ * point_tolerance_);
  std::vector<char> voted(entries_.size(), 0);
  std::vector<int> voters;
  for (const auto& m : knn_) {
    if (m.empty()) continue;
    const auto [e0, r0] = owner_[size_t(m[0].trainIdx)];
    const cv::Point3f p0 = entries_[size_t(e0)].points[size_t(r0)];
    size_t same = 1;
    bool distinct = false;
    for (; same < m.size(); ++same) {
      const auto [e, r] = owner_[size_t(m[same].trainIdx)];
      const cv::Point3f d = entries_[size_t(e)].points[size_t(r)] - p0;
      if (d.dot(d) > tolerance2) {
        distinct = true;
        break;
      }
    }
    if (distinct && !(m[0].distance < options_.orb_ratio * m[same].distance)) continue;
    voters.clear();
    for (size_t i = 0; i < same; ++i) {
      const int e = owner_[size_t(m[i].trainIdx)].first;
      if (!voted[size_t(e)]) {
        voted[size_t(e)] = 1;
        voters.push_back(e);
        scores_[size_t(e)].first += 1;
      }
    }
    for (int e : voters) voted[size_t(e)] = 0;
    pooled_[size_t(m[0].queryIdx)] = {m[0].distance, p0};
  }
  std::partial_sort(scores_.begin(), scores_.begin() + long(wanted), scores_.end(),
                    [](const auto& a, const auto& b) { return a.first > b.first; });
  candidates_.clear();
  for (size_t c = 0; c < wanted; ++c) {
    if (!(scores_[c].first > 0)) break;
    const size_t e = scores_[c].second;
    candidates_.push_back(entries_[e].keyframe);
    use_[e] = 1;
    for (int n : entries_[e].neighbours) use_[size_t(n)] = 1;
  }
  // The matches whose nearest hit is in a candidate or a neighbour of one.
  object_.clear();
  image_.clear();
  for (const auto& m : knn_) {
    if (m.empty()) continue;
    const size_t q = size_t(m[0].queryIdx);
    if (!std::isfinite(pooled_[q].distance) || !use_[size_t(owner_[size_t(m[0].trainIdx)].first)]) continue;
    object_.push_back(pooled_[q].point);
    image_.push_back(keypoints_[q].pt);
  }
}

void Relocalizer::retrieveByThumbnails(const cv::Mat& live_grey, const cv::Mat& exclude, size_t wanted) {
  makeThumbnail(live_grey, exclude, thumbnail_, weight_);
  scores_.clear();
  for (size_t i = 0; i < entries_.size(); ++i) scores_.emplace_back(correlation(entries_[i].thumbnail, thumbnail_, weight_), i);
  std::partial_sort(scores_.begin(), scores_.begin() + long(wanted), scores_.end(),
                    [](const auto& a, const auto& b) { return a.first > b.first; });
  candidates_.clear();
  for (size_t c = 0; c < wanted; ++c) candidates_.push_back(entries_[scores_[c].second].keyframe);
}

void Relocalizer::guidedMatches(const WorldToCamera& pose, const cv::Matx33d& k, double radius_px) {
  // The live features on a grid of cells of the radius.
  const int width = int(std::ceil(2 * k(0, 2))) + 1, height = int(std::ceil(2 * k(1, 2))) + 1;
  const double cell = std::max(4.0, radius_px);
  const int columns = int(width / cell) + 2, rows = int(height / cell) + 2;
  live_cells_.resize(size_t(columns * rows));
  for (auto& c : live_cells_) c.clear();
  const auto cellOf = [&](double x, double y, int& cx, int& cy) {
    cx = int(std::floor(x / cell)) + 1;
    cy = int(std::floor(y / cell)) + 1;
    return cx >= 0 && cy >= 0 && cx < columns && cy < rows;
  };
  for (size_t q = 0; q < keypoints_.size(); ++q) {
    int cx, cy;
    if (cellOf(keypoints_[q].pt.x, keypoints_[q].pt.y, cx, cy)) live_cells_[size_t(cy * columns + cx)].push_back(int(q));
  }
  pooled_.assign(keypoints_.size(), {});
  const Eigen::Matrix3d r = pose.rotation;
  const Eigen::Vector3d t = pose.translation;
  const double radius2 = radius_px * radius_px;
  const auto matchNear = [&](const std::vector<cv::Point3f>& points, const cv::Mat& descriptors) {
    for (size_t i = 0; i < points.size(); ++i) {
      const cv::Point3f& p = points[i];
      const Eigen::Vector3d c = r * Eigen::Vector3d(p.x, p.y, p.z) + t;
      if (!(c.z() > 0)) continue;
      const double u = k(0, 0) * c.x() / c.z() + k(0, 2), v = k(1, 1) * c.y() / c.z() + k(1, 2);
      int cx, cy;
      if (!cellOf(u, v, cx, cy)) continue;
      double best = std::numeric_limits<double>::infinity(), second = best;
      int best_q = -1;
      for (int y = std::max(0, cy - 1); y <= std::min(rows - 1, cy + 1); ++y)
        for (int x = std::max(0, cx - 1); x <= std::min(columns - 1, cx + 1); ++x)
          for (int q : live_cells_[size_t(y * columns + x)]) {
            const double du = keypoints_[size_t(q)].pt.x - u, dv = keypoints_[size_t(q)].pt.y - v;
            if (du * du + dv * dv > radius2) continue;
            const double d = descriptorDistance(descriptors_, q, descriptors, int(i));
            if (d < best) {
              second = best;
              best = d;
              best_q = q;
            } else if (d < second) {
              second = d;
            }
          }
      if (best_q < 0 || !(best < options_.orb_ratio * second)) continue;
      Pooled& pooled = pooled_[size_t(best_q)];
      if (best < pooled.distance) pooled = {float(best), p};
    }
  };
  for (size_t e = 0; e < entries_.size(); ++e)
    if (use_[e]) matchNear(entries_[e].points, entries_[e].descriptors);
  if (guide_with_registered_) matchNear(registered_.points, registered_.descriptors);
  usePooledMatches();
}

void Relocalizer::usePooledMatches() {
  object_.clear();
  image_.clear();
  for (size_t q = 0; q < pooled_.size(); ++q)
    if (std::isfinite(pooled_[q].distance)) {
      object_.push_back(pooled_[q].point);
      image_.push_back(keypoints_[q].pt);
    }
}

size_t addRelocalizationFeatures(TexturedModel& model, const TrackingOptions& options) {
  Relocalizer relocalizer(options);
  relocalizer.build(model);
  if (!relocalizer.builtFromStoredFeatures()) relocalizer.storeFeatures(model);
  return relocalizer.keyframeCount();
}

}  // namespace diminish
