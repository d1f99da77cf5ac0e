// Relocalization (paper 4.1): the initial pose in diminish mode, and recovery when tracking by
// synthesis is lost, by matching the live frame to the T-3DM's view-dependent images. Features
// of the live frame (SIFT by default, or ORB; spread over the image) are matched to the keyframes'
// features, whose 3D positions are where neighbouring keyframes agree (triangulated, or the mesh's
// depth when a neighbour confirms it). The keyframes to match are retrieved by votes: each live
// feature's nearest descriptors in an index of every keyframe's features vote for their keyframes
// (or, optionally, by the correlation of small blurred thumbnails). The pose is solved with EPnP +
// RANSAC on the matches to the best-voted keyframes and their neighbours, then a guided search
// projects those keyframes' 3D points with it, matches each to the live features near it, and
// solves again; refined, behind the same kind of quality gate as tracking.
#pragma once

#include <cstddef>
#include <limits>
#include <string>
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

  // Load time: per keyframe (its image undistorted when its intrinsics have distortion), features
  // (TrackingOptions::relocalization_feature) on the mesh's coverage, matched in its relocalization_neighbours nearest keyframes
  // (known poses, epipolar check): a feature is triangulated where at least two neighbours agree
  // on one point at a usable angle, else placed at the mesh depth (renderMeshDepth at the keyframe
  // pose) when a neighbour's match agrees with it, else left out; the index of all the placed
  // features' descriptors, and a thumbnail per keyframe for retrieval.
  // Keyframes without an image, or with fewer placed features than a relocalization needs, are
  // left out (keyframeCount() says how many remain).
  //
  // When keyframes carry stored features of this configuration's kind (featureKind(); model
  // format 4), those are used as they are and nothing is detected or triangulated: the keyframes
  // without them are left out. Otherwise everything is computed from the images.
  void build(const TexturedModel& model);
  size_t keyframeCount() const { return entries_.size(); }
  // Whether the last build() used the model's stored features.
  bool builtFromStoredFeatures() const { return from_stored_; }
  // What a keyframe's stored features must say to be used: the feature and every option that
  // shapes the features and their 3D points (a changed setting makes stored ones stale).
  std::string featureKind() const;
  // After build(): each keyframe's placed features, to store with the model (keyframes left out
  // get none).
  void storeFeatures(TexturedModel& model) const;
  // How build() placed the keyframes' features in 3D.
  struct BuildStats {
    size_t triangulated = 0;    // from the matches in neighbouring keyframes
    size_t mesh_confirmed = 0;  // at the mesh depth, which a neighbour's match agrees with
    size_t unconfirmed = 0;     // no neighbour agreed: left out
    size_t stored = 0;          // taken as they were stored with the model
  };
  const BuildStats& buildStats() const { return stats_; }

  // Initial pose / recovery after loss: retrieves the retrieval_candidates keyframes with the most
  // votes (or the best thumbnail correlation), matches the live features to their 3D points and
  // those of their neighbouring keyframes, PnP + RANSAC on those matches (and, with thumbnails,
  // per candidate), then the guided search from the best pose; the best attempt, ok when the gate
  // passes. `live_grey` is the undistorted CV_8UC1 frame seen through the pinhole `live_view`;
  // `exclude` (CV_8U, live size, non-zero = the ROI; may be empty) masks out features (dilated by
  // roi_margin_px) and thumbnail pixels. `keyframe` is the index in the model's keyframes of the
  // best candidate.
  TrackingResult relocalize(const cv::Mat& live_grey, const CameraIntrinsics& live_view, const cv::Mat& exclude);

  // A frame registered since the model was built (stills: the last view found) joins the next
  // relocalizations as one more keyframe, tried only when the model's keyframes alone give no
  // pose: a view three ring steps from the model's keyframes is one step from its neighbour, but
  // a frame the model finds is not led by the remembered one's error. Takes the features of the last
  // relocalize() call, so call it for that frame, with the pose accepted for it, the model's depth
  // drawn there (CV_32F camera z, 0 = none) and its intrinsics (the view's, maybe scaled), and
  // `exclude` (CV_8U, live size, non-zero = the ROI: features on the object to remove are not the
  // model's). Features at a depth edge are left out. forgetRegisteredFrame(): back to the model's
  // keyframes alone.
  void rememberRegisteredFrame(const WorldToCamera& pose, const cv::Mat& depth, const CameraIntrinsics& depth_view,
                               const cv::Mat& exclude);
  void forgetRegisteredFrame() { registered_.points.clear(); }

  // The last relocalize()'s matches (the last solve's: the guided search's when it ran) that
  // `pose` projects within `max_px` of their live feature: the feature's pixel (in the frame given
  // to relocalize(), seen through `live_view`) and the point's world position. Replaces both.
  void matchesAt(const WorldToCamera& pose, const CameraIntrinsics& live_view, double max_px,
                 std::vector<cv::Point2f>& pixels, std::vector<cv::Point3f>& points) const;

  // Where the last relocalize() spent its time (milliseconds), for bench reloc.
  struct Times {
    double features = 0, retrieval = 0, first_pose = 0, guided = 0;
  };
  const Times& lastTimes() const { return times_; }

  // The model keyframe indices the last relocalize() retrieved, best first.
  const std::vector<int>& lastCandidates() const { return candidates_; }
  // The live frame's features of the last relocalize().
  const std::vector<cv::KeyPoint>& lastFeatures() const { return keypoints_; }

 private:
  struct Entry {
    int keyframe = -1;                // index in the model's keyframes
    WorldToCamera pose;
    cv::Mat descriptors;              // one row per point (ORB CV_8U, SIFT CV_32F)
    std::vector<cv::Point3f> points;  // world positions of the features
    cv::Mat thumbnail;                // CV_32F, blurred
    std::vector<int> neighbours;      // the entries its features were matched with at build time
    std::vector<cv::Point2f> pixels;  // where the features are in the undistorted keyframe image
  };
  // build() from stored features; false when the model holds none of featureKind().
  bool buildFromStored(const TexturedModel& model);
  // The neighbours of each entry (nearest camera centres among those looking the same way, as
  // build() matches them), the point tolerance and the index of every entry's descriptors.
  void finishBuild(const std::vector<double>& depths);
  // The keyframes `a` is matched with: the relocalization_neighbours nearest camera centres among
  // those whose optical axes are within relocalization_neighbour_max_deg (null poses left out).
  std::vector<size_t> neighboursOf(size_t a, const std::vector<const WorldToCamera*>& poses) const;
  // The `count` nearest camera centres to `pose` among `poses` whose optical axes are within
  // relocalization_neighbour_max_deg of its own (null poses and index `skip` left out).
  std::vector<size_t> nearestCameras(const WorldToCamera& pose, const std::vector<const WorldToCamera*>& poses,
                                     size_t count, size_t skip) const;
  // The pooled matches (pooled_) into object_ / image_.
  void usePooledMatches();
  // Features spread over the image: featureBudget() of them, dealt out over a grid.
  void detectSpread(const cv::Mat& grey, const cv::Mat& mask, std::vector<cv::KeyPoint>& keypoints, cv::Mat& descriptors);
  int featureBudget() const;
  static constexpr int kOrbOversampling = 4;   // detected per feature kept
  static constexpr int kSiftOversampling = 2;
  bool binary() const { return options_.relocalization_feature == TrackingOptions::Feature::Orb; }
  cv::Ptr<cv::DescriptorMatcher> makeMatcher() const;
  // Blurred CV_32F thumbnail of `grey` and the weight of each of its pixels (1 outside the
  // excluded region, which counts for nothing).
  void makeThumbnail(const cv::Mat& grey, const cv::Mat& exclude, cv::Mat& thumbnail, cv::Mat& weight);
  // Matches of the live features to the points of entries_[e] for every e with use_[e]: per live
  // feature the closest that passes the ratio test within one entry; into object_ / image_.
  void retrieveByVotes(size_t wanted);
  void retrieveByThumbnails(const cv::Mat& live_grey, const cv::Mat& exclude, size_t wanted);
  // The guided search from `pose`: every point of the entries with use_[e] that projects into the
  // live frame is matched to the live features within `radius_px`; into object_ / image_.
  void guidedMatches(const WorldToCamera& pose, const cv::Matx33d& k, double radius_px);
  double descriptorDistance(const cv::Mat& a, int row_a, const cv::Mat& b, int row_b) const;

  TrackingOptions options_;
  cv::Ptr<cv::Feature2D> detector_;  // ORB or SIFT
  cv::Ptr<cv::DescriptorMatcher> index_;  // every entry's descriptors, for the votes
  std::vector<std::pair<int, int>> owner_;  // per row of the index: its entry and row there
  PoseSolver solver_{PoseSolver::Ransac::OpenCv};  // synthesis_tracker.h says why
  cv::Mat roi_kernel_;
  std::vector<Entry> entries_;
  BuildStats stats_;
  double point_tolerance_ = 0;  // points closer than this are one point seen in several keyframes
  bool from_stored_ = false;
  Times times_;

  // Buffers of relocalize().
  cv::Mat small_, thumbnail_, weight_, small_mask_, feature_mask_, descriptors_, detected_descriptors_;
  std::vector<cv::KeyPoint> keypoints_, detected_;
  std::vector<std::vector<size_t>> cells_;
  std::vector<size_t> chosen_;
  std::vector<std::vector<cv::DMatch>> knn_;
  std::vector<cv::Point3f> object_;
  std::vector<cv::Point2f> image_;
  std::vector<std::pair<double, size_t>> scores_;
  std::vector<int> candidates_;
  std::vector<char> use_;  // per entry: its points take part in this relocalization
  struct Pooled {
    float distance = std::numeric_limits<float>::infinity();  // of the match; none yet
    cv::Point3f point;
  };
  std::vector<Pooled> pooled_;  // per live feature: its closest match
  std::vector<std::vector<int>> live_cells_;  // the live features per cell of the guided search's grid
  CameraIntrinsics live_view_;  // of the last relocalize()

  // rememberRegisteredFrame(): its features with their points, and the model's entries nearest it
  // (their points join the guided search from a pose found through it).
  struct Registered {
    cv::Mat descriptors;
    std::vector<cv::Point3f> points;
    std::vector<size_t> near;  // entry indices
    int keyframe = -1;         // the nearest entry's keyframe
  } registered_;
  bool guide_with_registered_ = false;  // its points join this guided search (the pose came through it)
};

// Gives the keyframes of `model` the relocalization features of `options`, to be stored with it
// (model format 4): computed from the images unless the model already holds features of that
// kind. Returns how many keyframes have features.
size_t addRelocalizationFeatures(TexturedModel& model, const TrackingOptions& options);

}  // namespace diminish
