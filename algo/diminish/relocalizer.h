// Relocalization (paper 4.1): the initial pose in diminish mode, and recovery when tracking by
// synthesis is lost, by matching the live frame to the T-3DM's view-dependent images. Keyframes
// are retrieved by the similarity of small blurred thumbnails (whole-image correlation), then
// ORB features of the live frame (spread over the image) are matched to the retrieved keyframes'
// features, whose 3D positions are where neighbouring keyframes agree (triangulated, or the
// mesh's depth when a neighbour confirms it), and the pose is solved with EPnP + RANSAC per
// keyframe and on all their matches together, refined, behind the same kind of quality gate as
// tracking.
#pragma once

#include <cstddef>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>

#include "algo/core/camera_intrinsics.h"
#include "algo/diminish/synthesis_tracker.h"
#include "algo/diminish/tracking_options.h"
#include "algo/model/textured_model.h"

namespace diminish {

class Relocalizer {
 public:
  explicit Relocalizer(const TrackingOptions& options);

  // Load time: per keyframe (its image undistorted when its intrinsics have distortion), ORB
  // features on the mesh's coverage, matched in its relocalization_neighbours nearest keyframes
  // (known poses, epipolar check): a feature is triangulated where at least two neighbours agree
  // on one point at a usable angle, else placed at the mesh depth (renderMeshDepth at the keyframe
  // pose) when a neighbour's match agrees with it, else left out; and a thumbnail for retrieval.
  // Keyframes without an image, or with fewer placed features than a relocalization needs, are
  // left out (keyframeCount() says how many remain).
  void build(const TexturedModel& model);
  size_t keyframeCount() const { return entries_.size(); }
  // How build() placed the keyframes' features in 3D.
  struct BuildStats {
    size_t triangulated = 0;    // from the matches in neighbouring keyframes
    size_t mesh_confirmed = 0;  // at the mesh depth, which a neighbour's match agrees with
    size_t unconfirmed = 0;     // no neighbour agreed: left out
  };
  const BuildStats& buildStats() const { return stats_; }

  // Initial pose / recovery after loss: retrieves the retrieval_candidates keyframes whose
  // thumbnails correlate best with the live frame's, matches ORB to their 3D points, PnP +
  // RANSAC per candidate and on the candidates' matches pooled, refines; the best attempt, ok
  // when the gate passes. `live_grey` is the undistorted CV_8UC1 frame seen
  // through the pinhole `live_view`; `exclude` (CV_8U, live size, non-zero = the ROI; may be
  // empty) masks out features (dilated by roi_margin_px) and thumbnail pixels. `keyframe` is the
  // index in the model's keyframes of the one that matched.
  TrackingResult relocalize(const cv::Mat& live_grey, const CameraIntrinsics& live_view, const cv::Mat& exclude);

  // The model keyframe indices the last relocalize() tried, best thumbnail first.
  const std::vector<int>& lastCandidates() const { return candidates_; }
  // The live frame's ORB features of the last relocalize().
  const std::vector<cv::KeyPoint>& lastFeatures() const { return keypoints_; }

 private:
  struct Entry {
    int keyframe = -1;                // index in the model's keyframes
    cv::Mat descriptors;              // ORB, one row per point
    std::vector<cv::Point3f> points;  // world positions of the features
    cv::Mat thumbnail;                // CV_32F, blurred
  };
  // ORB features spread over the image: orb_features of them, dealt out over a grid.
  void detectSpread(const cv::Mat& grey, const cv::Mat& mask, std::vector<cv::KeyPoint>& keypoints, cv::Mat& descriptors);
  static constexpr int kOversampling = 4;  // detected per feature kept
  // Blurred CV_32F thumbnail of `grey` and the weight of each of its pixels (1 outside the
  // excluded region, which counts for nothing).
  void makeThumbnail(const cv::Mat& grey, const cv::Mat& exclude, cv::Mat& thumbnail, cv::Mat& weight);

  TrackingOptions options_;
  cv::Ptr<cv::ORB> orb_;
  cv::BFMatcher matcher_{cv::NORM_HAMMING};
  PoseSolver solver_;
  cv::Mat roi_kernel_;
  std::vector<Entry> entries_;
  BuildStats stats_;

  // Buffers of relocalize().
  cv::Mat small_, thumbnail_, weight_, small_mask_, feature_mask_, descriptors_;
  std::vector<cv::KeyPoint> keypoints_, detected_;
  std::vector<std::vector<const cv::KeyPoint*>> cells_;
  std::vector<std::vector<cv::DMatch>> knn_;
  std::vector<cv::Point3f> object_;
  std::vector<cv::Point2f> image_;
  std::vector<std::pair<double, size_t>> scores_;
  std::vector<int> candidates_;
  struct Pooled {
    int distance = 1 << 30;  // Hamming distance of the match; none yet
    cv::Point3f point;
  };
  std::vector<Pooled> pooled_;  // per live feature: its closest ratio-test match among all the candidates
};

}  // namespace diminish
