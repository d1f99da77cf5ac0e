// Thresholds of pre-observation (paper sections 3.1-3.3). config/settings.h carries the same
// values as the [capture] section; the tools copy them across (captureOptionsFrom in settings).
#pragma once

#include <string>

namespace diminish {

enum class EssentialSolver {
  FivePoint,   // Nister's, through OpenCV
  EightPoint,  // the paper's: Hartley-normalised eight-point in our own RANSAC loop
};

struct CaptureOptions {
  // ---- Corners and Lucas-Kanade tracking (3.1) ----
  int max_corners = 500;               // Harris corners detected in a frame
  double corner_quality = 0.005;       // goodFeaturesToTrack qualityLevel
  double corner_min_distance_px = 8;   // minimum spacing of corners
  int lk_window_px = 21;               // LK window side (bootstrap; tracking_lk_window_px after)
  int lk_levels = 4;                   // pyramid levels above the base image
  double max_photometric_error = 25;   // LK mean absolute patch difference (grey levels)
  double max_forward_backward_px = 0.8;  // forward-then-backward disagreement
  // Pyramid levels above the base of the backward check (-1: lk_levels). The check starts where
  // the track began, so it needs no coarse levels to find it; CaptureSession's tracking uses 1.
  int lk_backward_levels = -1;

  // ---- Bootstrap (3.1) ----
  int min_tracks = 60;                 // fewer surviving tracks: retry from a new initial frame
  double min_parallax_px = 12;         // median rotation-compensated displacement before trying E
  double min_triangulation_angle_deg = 1.0;  // median over triangulated points
  double still_corner_px = 0.5;        // a corner that moved less than this has not moved
  double max_still_fraction = 0.2;     // more corners than this unmoved: the camera is still
  int max_bootstrap_frames = 45;       // frames one initial frame is given before retrying
  EssentialSolver essential_solver = EssentialSolver::FivePoint;
  double essential_threshold_px = 1.0;  // RANSAC inlier distance to the epipolar line
  double max_reprojection_px = 2.0;     // culling of triangulated points
  int min_points = 50;                  // triangulated points a bootstrap needs

  // ---- Still camera (no parallax: algo/capture/still_camera.h) ----
  double still_max_shift_px = 1.0;      // median corner motion since the still run began
  int min_still_frames = 10;            // a still run this long makes a still-camera model
  int max_still_frames_kept = 31;       // frames whose per-pixel median is the keyframe

  // ---- Camera that only turns (pan-tilt: algo/capture/rotation_sweep.h) ----
  double min_rotation_sweep_deg = 5;    // turned this far without translating: a rotation-only model
  double rotation_keyframe_deg = 6;     // a keyframe every this many degrees of turn
  double rotation_max_residual_px = 1.5;  // corners further off the best rotation: it translated too
  // The lens may zoom (a pan-tilt-zoom head): a rotation and a zoom without parallax is a
  // rotation-only model with keyframes at their own focal lengths, and the bootstrap waits for
  // more than a zoom. Off by default: moving towards a scene looks like a zoom for a while too
  // (the ViSP cube's capture would bootstrap at frame 29 instead of 21).
  bool zoom_lens = false;

  // ---- Mesh culling (3.2, beyond the paper) ----
  double min_triangle_angle_deg = 6;    // smallest interior angle (degenerate slivers)
  double max_edge_fraction = 0.25;      // longest edge, as a fraction of the image diagonal
  double max_depth_ratio = 1.35;        // deepest / nearest vertex: spans a depth discontinuity
  double max_grazing_angle_deg = 82;    // normal vs. viewing ray: seen edge-on

  // ---- Tracking and keyframes (3.3) ----
  int tracking_lk_window_px = 17;       // LK window side once bootstrapped (the model points, candidates)
  double pnp_threshold_px = 2.0;        // RANSAC inlier distance for EPnP
  int min_inliers = 25;                 // fewer: tracking is lost
  double keyframe_max_mean_error_px = 1.2;  // tracking quality: mean inlier error
  double keyframe_max_std_error_px = 1.0;   // tracking quality: its standard deviation
  double keyframe_min_distance = 0.03;  // model units (median depth of the first keyframe = 1)
  double keyframe_min_angle_deg = 2.5;  // or this much rotation from every nearby keyframe
  double keyframe_max_flow = 0.15;      // median image motion since the last frame / image width
  double keyframe_min_sharpness = 0.7;  // gradient energy / the sharpest of the last frames
  int keyframe_min_interval = 2;        // frames between two keyframes

  // ---- Map growth and refinement (beyond the paper) ----
  bool map_growth = true;
  double growth_min_angle_deg = 1.0;    // triangulation angle of a new vertex
  int max_vertices = 3000;
  int local_ba_keyframes = 6;           // local adjustment at each keyframe (0: none)
  // It runs on a worker thread and the frame path takes it up this many frames after the keyframe
  // (waiting only if it is not done by then: a fixed lag, so every run gives the same model).
  // 0: in line, before the keyframe's map growth.
  int local_ba_lag_frames = 1;
  bool bundle_adjustment = true;        // full adjustment before saving
  int ba_max_iterations = 50;
  double ba_huber_px = 1.5;
};

}  // namespace diminish
