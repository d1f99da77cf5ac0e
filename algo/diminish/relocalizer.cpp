#include "diminish/relocalizer.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <utility>

#include <opencv2/imgproc.hpp>

#include "capture/feature_tracking.h"
#include "diminish/mesh_depth.h"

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
      orb_(cv::ORB::create(std::max(1, options.orb_features))),
      roi_kernel_(options.roi_margin_px > 0 ? cv::getStructuringElement(
                                                  cv::MORPH_RECT, cv::Size(2 * options.roi_margin_px + 1, 2 * options.roi_margin_px + 1))
                                            : cv::Mat()) {}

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

void Relocalizer::build(const TexturedModel& model) {
  entries_.clear();
  std::vector<std::pair<CameraIntrinsics, std::unique_ptr<ImageUndistorter>>> undistorters;
  cv::Mat grey_buffer, undistorted, depth_mask, unused_weight;
  std::vector<cv::KeyPoint> keypoints;
  cv::Mat descriptors;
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
    orb_->detectAndCompute(*grey, depth_mask, keypoints, descriptors);
    Entry entry;
    entry.keyframe = int(k);
    const CameraToWorld to_world = kf.pose.inverse();
    for (size_t i = 0; i < keypoints.size(); ++i) {
      const cv::Point2f& p = keypoints[i].pt;
      const float z = surfaceDepthAt(depth, p, options_.max_depth_step);
      if (!(z > 0)) continue;
      const Eigen::Vector3d w =
          to_world.apply(Eigen::Vector3d((p.x - pinhole.cx) / pinhole.fx * z, (p.y - pinhole.cy) / pinhole.fy * z, z));
      entry.points.emplace_back(float(w.x()), float(w.y()), float(w.z()));
      entry.descriptors.push_back(descriptors.row(int(i)));
    }
    if (int(entry.points.size()) < options_.min_relocalization_inliers) continue;
    makeThumbnail(*grey, cv::Mat(), entry.thumbnail, unused_weight);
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
  orb_->detectAndCompute(live_grey, feature_mask_, keypoints_, descriptors_);
  result.corners = int(keypoints_.size());
  if (result.corners < options_.min_relocalization_inliers) {
    result.failure = "too few ORB features in the live frame";
    return result;
  }

  // ---- Per candidate: ratio-test matches to its 3D points, EPnP + RANSAC, refinement, gate ----
  PoseSolver::Gate gate;
  gate.reprojection_px = options_.relocalization_reprojection_px;
  gate.iterations = options_.relocalization_ransac_iterations;
  gate.min_inliers = options_.min_relocalization_inliers;
  gate.min_inlier_ratio = options_.min_relocalization_inlier_ratio;
  gate.max_rms_px = options_.max_rms_px;
  const cv::Matx33d k = live_view.cameraMatrix();
  result.failure = "no keyframe matched";
  bool have_best = false;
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
    }
    TrackingResult attempt;
    attempt.corners = result.corners;
    attempt.tracked = int(object_.size());
    attempt.keyframe = entry.keyframe;
    solver_.solve(object_, image_, k, nullptr, gate, attempt);
    // The best attempt: one that passes the gate beats one that does not, then more inliers.
    const bool better = !have_best || (attempt.ok && !result.ok) ||
                        (attempt.ok == result.ok && attempt.inliers > result.inliers);
    if (better) {
      result = attempt;
      have_best = true;
    }
  }
  return result;
}

}  // namespace diminish
