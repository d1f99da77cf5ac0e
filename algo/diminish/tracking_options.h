// Geometric registration in diminish mode (paper 4.1): thresholds of tracking by synthesis and of
// relocalization, and what one registration attempt reports.
#pragma once

#include "algo/core/pose.h"

namespace diminish {

struct TrackingOptions {
  // ---- Tracking by synthesis: corners in the previous IBR image, LK into the live frame ----
  int max_corners = 300;          // Harris corners detected in the previous IBR image
  double corner_quality = 0.001;  // goodFeaturesToTrack qualityLevel
  int corner_min_distance = 7;    // pixels between corners
  int coverage_margin_px = 4;     // corners this close to the rim of the IBR's coverage are left out
                                  // (the rim against the uncovered black is a corner the live frame lacks)
  double max_depth_step = 0.03;   // a corner whose 3x3 depths differ by more than this fraction
                                  // straddles a depth edge: its 3D position is ambiguous, left out
  int lk_window = 21;
  int lk_levels = 3;
  // LK mean absolute patch difference (grey levels) a track may have; 255: no bound. The live
  // frame may be lit differently from the capture (why section 5 exists), and the IBR of a sparse
  // model ghosts: capture's bound of 30 kept 12-24 of ~73 corners on templeRing under the
  // simulated light change and lost every frame; a gain-blind bound (normalised correlation of
  // the patches >= 0.8 / 0.6) still lost 2-3 / 0-1 of 5. The forward-backward check and RANSAC
  // reject the wrong tracks (cube: the same within 0.05 dB without any bound).
  double max_photometric_error = 255;
  double max_forward_backward_px = 1.0; // forward-then-backward disagreement
  bool constant_velocity = true;  // predict the pose (and LK's start) from the last frame-to-frame motion

  // ---- 3D-2D registration and the quality gate ----
  double ransac_reprojection_px = 3.0;
  int ransac_iterations = 100;
  int min_inliers = 30;
  double min_inlier_ratio = 0.5;  // inliers / tracked points
  double max_rms_px = 2.0;        // RMS reprojection error of the inliers after refinement
  int roi_margin_px = 12;         // corners this close to the excluded region (the ROI) are left out
  // A tracked pose with fewer inliers than this that turned more than confident_motion_deg from
  // the last pose is doubtful: the frame is relocalized too (DiminishPipeline).
  int confident_inliers = 60;
  double confident_motion_deg = 2.0;

  // ---- Relocalization: keyframe retrieval, feature matching to their 3D points ----
  // The features of relocalization (relocalizer.h). SIFT survives the viewpoint change of a view
  // three ring steps (~22 deg) from the nearest keyframe, which ORB does not (measured on the
  // Middlebury stills: docs/diminish.md).
  enum class Feature { Orb, Sift };
  Feature relocalization_feature = Feature::Sift;
  int orb_features = 1000;        // per image, when the feature is ORB
  int sift_features = 2000;       // per image, when the feature is SIFT
  double sift_contrast_threshold = 0.01;  // cv::SIFT contrastThreshold (its default 0.04 finds too few on dino)
  // How the keyframes to match are found: by the correlation of blurred thumbnails, or by votes
  // of the live features' nearest descriptors in an index of every keyframe's features.
  enum class Retrieval { Thumbnails, Voting };
  Retrieval retrieval = Retrieval::Voting;
  int retrieval_candidates = 3;
  // Guided search: the 3D points of the candidates and their neighbouring keyframes projected with
  // the first PnP pose, each matched to the live features within this radius, then solved again.
  bool relocalization_guided_search = true;
  double relocalization_guided_radius_px = 12;
  // ... and then, within half that radius, solved on the matches within this reprojection error
  // (0: not at all); its pose, when it passes the gate, is the answer.
  double relocalization_final_px = 1.5;
  double relocalization_guided_min_ratio = 0.4;  // inliers / guided matches the guided solves need
  int relocalization_unconfirmed_min_inliers = 50;  // a pose the close (final_px) solve does not confirm
  int min_relocalization_inliers = 25;
  double min_relocalization_inlier_ratio = 0.2;  // inliers / ratio-test matches
  double orb_ratio = 0.8;                  // Lowe's ratio test on descriptor distances (ORB and SIFT)
  double relocalization_reprojection_px = 4.0;
  // RMS error of the relocalization's inliers. Its own, not max_rms_px: ORB keypoints come from
  // pyramid levels up to 3.6x coarser than LK's corners; at poses within 1.5 deg of the truth
  // their inliers measured 0.9-2.4 px (cube, templeRing, dino), while a chance consensus spreads
  // evenly over the 4 px disc (2.8 px). The pose is refined by synthesis and gated again after.
  double max_relocalization_rms_px = 2.5;
  int relocalization_ransac_iterations = 500;
  int thumbnail_width = 40;                // retrieval thumbnails (blurred, zero-mean): 40 x 30 at 4:3
  // Keyframe features get their 3D where neighbouring keyframes agree (relocalizer.h):
  int relocalization_neighbours = 4;             // nearest keyframes each is matched with
  double relocalization_neighbour_max_deg = 45;  // ... among those whose optical axes are this close
  double relocalization_min_angle_deg = 2;       // triangulated when the rays meet at least this wide
  double relocalization_max_point_error_px = 1.5;  // epipolar distance and reprojection error allowed
  // Keyframe features closer to the rim of the mesh's coverage than this many keypoint radii are
  // left out (0: none): mostly occluding contours, not fixed 3D points.
  double relocalization_rim_margin = 1;
  bool relocalization_mesh_depth_points = true;    // a feature no two neighbours triangulate may sit at a confirmed mesh depth
};

struct TrackingResult {
  bool ok = false;
  WorldToCamera pose;  // the estimate (also when the gate refused it, if one was computed)
  int corners = 0, tracked = 0, inliers = 0;
  double inlier_ratio = 0, rms_px = 0;
  const char* failure = "";  // why not ok: a static string (no per-frame allocation)
  int keyframe = -1;         // relocalization: the keyframe that matched
  // Relocalization: the close solve (relocalization_final_px) agreed with the pose, or there was
  // none to ask. An unconfirmed pose may be right, but is not solid enough to chain from.
  bool confirmed = true;
  double focal_scale = 1;    // a zoom: the live focal length over the one tracked with (PoseSolver::setFitZoom)
};

}  // namespace diminish
