#include "config/settings.h"

#include <algorithm>
#include <functional>
#include <optional>
#include <sstream>

#include <toml++/toml.h>

namespace diminish {

namespace {

// One documented option: where it lives in Settings and how to read/print it.
struct Option {
  std::string key;  // "section.name"
  std::string help;
  std::function<std::string(Settings&, const toml::node&)> assign;  // "" or why the value is bad
  std::function<std::string(const Settings&)> show;
};

Option intOption(std::string key, std::string help, int min, int max, std::function<int&(Settings&)> field) {
  Option o;
  o.key = std::move(key);
  o.help = std::move(help) + " (" + std::to_string(min) + ".." + std::to_string(max) + ")";
  o.assign = [=](Settings& s, const toml::node& node) -> std::string {
    // Asked only of an integer: toml++ converts a float to int64 with a plain cast, undefined for
    // 8e92 (found by fuzz_config).
    if (!node.is_integer()) return "must be an integer";
    const auto v = node.value<int64_t>();
    if (!v) return "must be an integer";
    if (*v < min || *v > max) return "must be in " + std::to_string(min) + ".." + std::to_string(max);
    field(s) = static_cast<int>(*v);
    return {};
  };
  o.show = [=](const Settings& s) {
    Settings copy = s;
    return std::to_string(field(copy));
  };
  return o;
}

// The other option kinds: real numbers, flags, choices, free text, integer choices.

std::string showReal(double v) {
  std::ostringstream s;
  s << v;
  std::string text = s.str();
  // TOML needs a float to look like one.
  if (text.find_first_of(".eE") == std::string::npos && text.find("inf") == std::string::npos) text += ".0";
  return text;
}

Option realOption(std::string key, std::string help, double min, double max, std::function<double&(Settings&)> field) {
  Option o;
  o.key = std::move(key);
  o.help = std::move(help) + " (" + showReal(min) + ".." + showReal(max) + ")";
  o.assign = [=](Settings& s, const toml::node& node) -> std::string {
    std::optional<double> v;
    if (node.is_floating_point()) v = node.value<double>();
    if (node.is_integer()) v = double(*node.value<int64_t>());
    if (!v) return "must be a number";
    if (!(*v >= min && *v <= max)) return "must be in " + showReal(min) + ".." + showReal(max);
    field(s) = *v;
    return {};
  };
  o.show = [=](const Settings& s) {
    Settings copy = s;
    return showReal(field(copy));
  };
  return o;
}

Option flagOption(std::string key, std::string help, std::function<bool&(Settings&)> field) {
  Option o;
  o.key = std::move(key);
  o.help = std::move(help) + " (true/false)";
  o.assign = [=](Settings& s, const toml::node& node) -> std::string {
    if (!node.is_boolean()) return "must be true or false";
    field(s) = *node.value<bool>();
    return {};
  };
  o.show = [=](const Settings& s) {
    Settings copy = s;
    return std::string(field(copy) ? "true" : "false");
  };
  return o;
}

Option choiceOption(std::string key, std::string help, std::vector<std::string> choices,
                    std::function<std::string&(Settings&)> field) {
  Option o;
  o.key = std::move(key);
  std::string list;
  for (const auto& c : choices) list += (list.empty() ? "" : ", ") + c;
  o.help = std::move(help) + " (" + list + ")";
  o.assign = [=](Settings& s, const toml::node& node) -> std::string {
    const auto v = node.value<std::string>();
    if (!node.is_string() || !v) return "must be a string";
    if (std::find(choices.begin(), choices.end(), *v) == choices.end()) return "must be one of " + list;
    field(s) = *v;
    return {};
  };
  o.show = [=](const Settings& s) {
    Settings copy = s;
    return "\"" + field(copy) + "\"";
  };
  return o;
}


Option textOption(std::string key, std::string help, std::function<std::string&(Settings&)> field) {
  Option o;
  o.key = std::move(key);
  o.help = std::move(help);
  o.assign = [=](Settings& s, const toml::node& node) -> std::string {
    const auto v = node.value<std::string>();
    if (!node.is_string() || !v) return "must be a string";
    field(s) = *v;
    return {};
  };
  o.show = [=](const Settings& s) {
    Settings copy = s;
    std::string quoted = "\"";
    for (char c : field(copy)) quoted += (c == '"' || c == '\\') ? std::string("\\") + c : std::string(1, c);
    return quoted + "\"";
  };
  return o;
}

// A choice stored as an enum: the name is converted once, here, and printed back from the table.
template <typename E>
Option enumOption(std::string key, std::string help, std::vector<std::pair<const char*, E>> names, std::function<E&(Settings&)> field) {
  Option o;
  o.key = std::move(key);
  std::string list;
  for (const auto& [name, value] : names) list += (list.empty() ? "" : ", ") + std::string(name);
  o.help = std::move(help) + " (" + list + ")";
  o.assign = [=](Settings& s, const toml::node& node) -> std::string {
    const auto v = node.value<std::string>();
    if (!node.is_string() || !v) return "must be a string";
    for (const auto& [name, value] : names)
      if (*v == name) {
        field(s) = value;
        return {};
      }
    return "must be one of " + list;
  };
  o.show = [=](const Settings& s) {
    Settings copy = s;
    for (const auto& [name, value] : names)
      if (field(copy) == value) return "\"" + std::string(name) + "\"";
    return std::string("\"?\"");
  };
  return o;
}

const std::vector<std::pair<const char*, ButtonAction>>& buttonActionNames() {
  static const std::vector<std::pair<const char*, ButtonAction>> names = {
      {"capture-toggle", ButtonAction::CaptureToggle}, {"capture-cancel", ButtonAction::CaptureCancel},
      {"diminish-toggle", ButtonAction::DiminishToggle}, {"roi-centre", ButtonAction::RoiCentre},
      {"roi-clear", ButtonAction::RoiClear}, {"snapshot", ButtonAction::Snapshot},
      {"calibrate-toggle", ButtonAction::CalibrateToggle}, {"none", ButtonAction::None}};
  return names;
}

Option buttonOption(std::string key, std::string help, std::function<ButtonAction&(Settings&)> field) {
  return enumOption<ButtonAction>(std::move(key), std::move(help), buttonActionNames(), std::move(field));
}

Option intChoiceOption(std::string key, std::string help, std::vector<int> choices, std::function<int&(Settings&)> field) {
  Option o;
  o.key = std::move(key);
  std::string list;
  for (int c : choices) list += (list.empty() ? "" : ", ") + std::to_string(c);
  o.help = std::move(help) + " (" + list + ")";
  o.assign = [=](Settings& s, const toml::node& node) -> std::string {
    // Asked only of an integer: toml++ converts a float to int64 with a plain cast, undefined for
    // 8e92 (found by fuzz_config).
    if (!node.is_integer()) return "must be an integer";
    const auto v = node.value<int64_t>();
    if (!v) return "must be an integer";
    if (std::find(choices.begin(), choices.end(), *v) == choices.end()) return "must be one of " + list;
    field(s) = static_cast<int>(*v);
    return {};
  };
  o.show = [=](const Settings& s) {
    Settings copy = s;
    return std::to_string(field(copy));
  };
  return o;
}


const std::vector<Option>& options() {
  static const std::vector<Option> all = {
      intOption("store.max_image_width", "Widest keyframe image a model may hold, in pixels", 16, 65536,
                [](Settings& s) -> int& { return s.store.max_image_width; }),
      intOption("store.max_image_height", "Tallest keyframe image a model may hold, in pixels", 16, 65536,
                [](Settings& s) -> int& { return s.store.max_image_height; }),
      textOption("store.state_dir", "Directory of models, calibrations and snapshots (the daemon's state directory)",
                 [](Settings& s) -> std::string& { return s.store.state_dir; }),
      intOption("capture.max_corners", "Harris corners detected in a frame", 10, 20000,
                [](Settings& s) -> int& { return s.capture.max_corners; }),
      realOption("capture.corner_quality", "goodFeaturesToTrack quality level (fraction of the strongest corner)", 1e-05, 1,
                [](Settings& s) -> double& { return s.capture.corner_quality; }),
      realOption("capture.corner_min_distance_px", "Minimum spacing of corners, in pixels", 1, 200,
                [](Settings& s) -> double& { return s.capture.corner_min_distance_px; }),
      intOption("capture.lk_window_px", "Lucas-Kanade window side while bootstrapping, in pixels", 5, 101,
                [](Settings& s) -> int& { return s.capture.lk_window_px; }),
      intOption("capture.lk_levels", "Lucas-Kanade pyramid levels above the base image", 0, 8,
                [](Settings& s) -> int& { return s.capture.lk_levels; }),
      realOption("capture.max_photometric_error", "Largest LK photometric error (mean absolute patch difference, grey levels) a track may have", 1, 255,
                [](Settings& s) -> double& { return s.capture.max_photometric_error; }),
      realOption("capture.max_forward_backward_px", "Largest forward-backward LK disagreement, in pixels", 0.05, 20,
                [](Settings& s) -> double& { return s.capture.max_forward_backward_px; }),
      intOption("capture.min_tracks", "Bootstrap: fewer surviving corner tracks than this and it retries from a new initial frame", 8, 20000,
                [](Settings& s) -> int& { return s.capture.min_tracks; }),
      realOption("capture.min_parallax_px", "Bootstrap: median corner motion, in pixels, before an essential matrix is tried", 0.5, 500,
                [](Settings& s) -> double& { return s.capture.min_parallax_px; }),
      realOption("capture.min_triangulation_angle_deg", "Bootstrap: median triangulation angle needed, in degrees", 0.05, 45,
                [](Settings& s) -> double& { return s.capture.min_triangulation_angle_deg; }),
      realOption("capture.still_corner_px", "Bootstrap: a corner that moved less than this (pixels) has not moved", 0.01, 10,
                [](Settings& s) -> double& { return s.capture.still_corner_px; }),
      realOption("capture.max_still_fraction", "Bootstrap: more unmoved corners than this fraction means a still camera (no parallax)", 0.01, 1,
                [](Settings& s) -> double& { return s.capture.max_still_fraction; }),
      realOption("capture.still_max_shift_px", "Still camera: a corner within this many pixels of where the still run began has not moved", 0.05, 20,
                [](Settings& s) -> double& { return s.capture.still_max_shift_px; }),
      intOption("capture.min_still_frames", "Still camera: frames without motion at the end of a capture that never bootstrapped that make a still-camera model", 2, 100000,
                [](Settings& s) -> int& { return s.capture.min_still_frames; }),
      intOption("capture.max_still_frames_kept", "Still camera: frames (spread over the still run) whose per-pixel median is the model's keyframe", 1, 255,
                [](Settings& s) -> int& { return s.capture.max_still_frames_kept; }),
      realOption("capture.min_rotation_sweep_deg", "Rotation only: degrees a camera that only turned (pan, tilt) must have swept for a rotation-only model", 0.5, 360,
                [](Settings& s) -> double& { return s.capture.min_rotation_sweep_deg; }),
      realOption("capture.rotation_keyframe_deg", "Rotation only: a keyframe every this many degrees of turn", 0.5, 90,
                [](Settings& s) -> double& { return s.capture.rotation_keyframe_deg; }),
      flagOption("capture.zoom_lens", "Rotation only: the lens may zoom (a pan-tilt-zoom head); a turn and a zoom without parallax make a rotation-only model (off: moving towards a scene looks like a zoom too)",
                [](Settings& s) -> bool& { return s.capture.zoom_lens; }),
      realOption("capture.rotation_max_residual_px", "Rotation only: median distance (pixels) of the corners from the best rotation beyond which the camera also translated", 0.05, 50,
                [](Settings& s) -> double& { return s.capture.rotation_max_residual_px; }),
      intOption("capture.max_bootstrap_frames", "Bootstrap: frames one initial frame is given before retrying from a new one", 2, 10000,
                [](Settings& s) -> int& { return s.capture.max_bootstrap_frames; }),
      enumOption<EssentialSolver>("capture.essential_solver", "Bootstrap: essential matrix solver, five-point (Nister) or eight-point (the paper's)",
                {{"five-point", EssentialSolver::FivePoint}, {"eight-point", EssentialSolver::EightPoint}},
                [](Settings& s) -> EssentialSolver& { return s.capture.essential_solver; }),
      realOption("capture.essential_threshold_px", "Bootstrap: RANSAC inlier distance to the epipolar line, in pixels", 0.1, 20,
                [](Settings& s) -> double& { return s.capture.essential_threshold_px; }),
      realOption("capture.max_reprojection_px", "Largest reprojection error of a triangulated point, in pixels", 0.1, 50,
                [](Settings& s) -> double& { return s.capture.max_reprojection_px; }),
      intOption("capture.min_points", "Bootstrap: triangulated points needed", 8, 20000,
                [](Settings& s) -> int& { return s.capture.min_points; }),
      realOption("capture.min_triangle_angle_deg", "Mesh: smallest interior angle of a triangle (degenerate slivers), in degrees", 0, 59,
                [](Settings& s) -> double& { return s.capture.min_triangle_angle_deg; }),
      realOption("capture.max_edge_fraction", "Mesh: longest triangle edge, as a fraction of the image diagonal", 0.01, 2,
                [](Settings& s) -> double& { return s.capture.max_edge_fraction; }),
      realOption("capture.max_depth_ratio", "Mesh: deepest / nearest vertex of a triangle; more spans a depth discontinuity", 1, 100,
                [](Settings& s) -> double& { return s.capture.max_depth_ratio; }),
      realOption("capture.max_grazing_angle_deg", "Mesh: largest angle between a triangle's normal and the viewing ray, in degrees", 1, 90,
                [](Settings& s) -> double& { return s.capture.max_grazing_angle_deg; }),
      intOption("capture.tracking_lk_window_px", "Tracking: Lucas-Kanade window side once bootstrapped, in pixels", 5, 101,
                [](Settings& s) -> int& { return s.capture.tracking_lk_window_px; }),
      realOption("capture.pnp_threshold_px", "Tracking: EPnP RANSAC inlier distance, in pixels", 0.1, 50,
                [](Settings& s) -> double& { return s.capture.pnp_threshold_px; }),
      intOption("capture.min_inliers", "Tracking: fewer inliers than this and tracking is lost", 6, 20000,
                [](Settings& s) -> int& { return s.capture.min_inliers; }),
      realOption("capture.keyframe_max_mean_error_px", "Keyframes: tracking quality, largest mean inlier reprojection error, in pixels", 0.01, 50,
                [](Settings& s) -> double& { return s.capture.keyframe_max_mean_error_px; }),
      realOption("capture.keyframe_max_std_error_px", "Keyframes: tracking quality, largest standard deviation of that error, in pixels", 0.01, 50,
                [](Settings& s) -> double& { return s.capture.keyframe_max_std_error_px; }),
      realOption("capture.keyframe_min_distance", "Keyframes: distance from every keyframe with a similar orientation, in model units (median depth of the first keyframe = 1)", 0, 100,
                [](Settings& s) -> double& { return s.capture.keyframe_min_distance; }),
      realOption("capture.keyframe_min_angle_deg", "Keyframes: or this much rotation from it, in degrees", 0, 180,
                [](Settings& s) -> double& { return s.capture.keyframe_min_angle_deg; }),
      realOption("capture.keyframe_max_flow", "Keyframes: largest median image motion since the last frame, as a fraction of the image width", 0.001, 10,
                [](Settings& s) -> double& { return s.capture.keyframe_max_flow; }),
      realOption("capture.keyframe_min_sharpness", "Keyframes: gradient energy, as a fraction of the sharpest of the last 10 frames", 0, 1,
                [](Settings& s) -> double& { return s.capture.keyframe_min_sharpness; }),
      intOption("capture.keyframe_min_interval", "Keyframes: frames between two keyframes", 1, 10000,
                [](Settings& s) -> int& { return s.capture.keyframe_min_interval; }),
      flagOption("capture.map_growth", "Triangulate new corners as the camera explores and extend the mesh",
                [](Settings& s) -> bool& { return s.capture.map_growth; }),
      realOption("capture.growth_min_angle_deg", "Map growth: triangulation angle a new vertex needs, in degrees", 0.05, 45,
                [](Settings& s) -> double& { return s.capture.growth_min_angle_deg; }),
      intOption("capture.max_vertices", "Map growth stops at this many vertices", 10, 1000000,
                [](Settings& s) -> int& { return s.capture.max_vertices; }),
      intOption("capture.local_ba_keyframes", "Local bundle adjustment of the last this many keyframes at each new keyframe (0: none)", 0, 1000,
                [](Settings& s) -> int& { return s.capture.local_ba_keyframes; }),
      intOption("capture.local_ba_lag_frames", "The local adjustment runs on a worker and is taken up this many frames after its keyframe (0: in line, on the frame path)", 0, 30,
                [](Settings& s) -> int& { return s.capture.local_ba_lag_frames; }),
      flagOption("capture.bundle_adjustment", "Bundle-adjust all keyframes and points before the model is saved",
                [](Settings& s) -> bool& { return s.capture.bundle_adjustment; }),
      intOption("capture.ba_max_iterations", "Bundle adjustment iterations", 1, 1000,
                [](Settings& s) -> int& { return s.capture.ba_max_iterations; }),
      realOption("capture.ba_huber_px", "Bundle adjustment Huber loss scale, in pixels", 0.01, 100,
                [](Settings& s) -> double& { return s.capture.ba_huber_px; }),
      // [gpu] and [render]: hal/gpu and algo/render (docs/rendering.md).
      choiceOption("gpu.platform", "EGL platform of the OpenGL ES 3 context: auto tries gbm, then device, then surfaceless",
                                     {"auto", "gbm", "device", "surfaceless"}, [](Settings& s) -> std::string& { return s.gpu.platform; }),
      textOption("gpu.drm_node", "GBM: the DRM node to open (empty: the first /dev/dri/renderD*, then card*)",
                [](Settings& s) -> std::string& { return s.gpu.drm_node; }),
      intOption("render.k", "Keyframe cameras blended per triangle fan", 1, 3, [](Settings& s) -> int& { return s.render.k; }),
      realOption("render.alpha", "Blending weight, equation (4): factor of the angular term (1)", 0, 100,
                [](Settings& s) -> double& { return s.render.alpha; }),
      realOption("render.beta", "Blending weight, equation (4): factor of the resolution term (2)", 0, 100,
                [](Settings& s) -> double& { return s.render.beta; }),
      realOption("render.gamma", "Blending weight, equation (4): scale of the field-of-view term (3)", 0, 100,
                [](Settings& s) -> double& { return s.render.gamma; }),
      realOption("render.v_min", "Blending weight, equation (3): floor of the field-of-view term", 0, 1,
                [](Settings& s) -> double& { return s.render.v_min; }),
      enumOption<Weighting>("render.weighting", "Blending weights of a fan's k cameras: relative (to the best camera left out, favouring one at the current place; beyond the paper) or paper (equation (4) renormalised)",
                {{"relative", Weighting::Relative}, {"paper", Weighting::Paper}}, [](Settings& s) -> Weighting& { return s.render.weighting; }),
      enumOption<BlendMode>("render.blend", "How fans are blended: fans (the paper's per-fan passes, alpha-composited) or single-pass (the same image in one pass)",
                {{"fans", BlendMode::Fans}, {"single-pass", BlendMode::SinglePass}}, [](Settings& s) -> BlendMode& { return s.render.blend; }),
      flagOption("render.visibility", "Per-keyframe depth test: a camera is dropped where the surface is hidden from it",
                [](Settings& s) -> bool& { return s.render.visibility; }),
      realOption("render.visibility_tolerance", "Visibility: a point deeper than a keyframe's depth map by this fraction is hidden from it", 0, 1,
                [](Settings& s) -> double& { return s.render.visibility_tolerance; }),
      intOption("render.visibility_downscale", "Visibility: keyframe depth maps are the image size divided by this", 1, 16,
                [](Settings& s) -> int& { return s.render.visibility_downscale; }),
      intOption("render.texture_budget_mib", "Memory for keyframe texture layers, in MiB (the default suits a 1 GiB board)", 8, 65536,
                [](Settings& s) -> int& { return s.render.texture_budget_mib; }),
      intOption("render.texture_downscale", "Keyframe textures are the image size divided by this", 1, 8,
                [](Settings& s) -> int& { return s.render.texture_downscale; }),
      enumOption<bool>("render.texture_filter", "How keyframe textures are sampled: linear (bilinear) or nearest (about a third cheaper on llvmpipe)",
                {{"linear", false}, {"nearest", true}}, [](Settings& s) -> bool& { return s.render.nearest_texels; }),
      intOption("render.max_uploads_per_frame", "Keyframe texture layers streamed in per frame at most", 0, 64,
                [](Settings& s) -> int& { return s.render.max_uploads_per_frame; }),
      intChoiceOption("render.readback_downscale", "IBR colour and depth are read back at the view size divided by this", {1, 2, 4},
                [](Settings& s) -> int& { return s.render.readback_downscale; }),
      flagOption("render.readback_pbo", "Read back through double-buffered PBOs (one frame of latency; faster on real GPUs)",
                [](Settings& s) -> bool& { return s.render.readback_pbo; }),
      // [diminish]: algo/diminish (docs/diminish.md).
      intOption("diminish.max_corners", "Tracking by synthesis: Harris corners detected in the previous IBR image", 10, 5000,
                [](Settings& s) -> int& { return s.diminish.max_corners; }),
      realOption("diminish.ransac_px", "Tracking: EPnP RANSAC inlier distance, in pixels", 0.1, 50,
                [](Settings& s) -> double& { return s.diminish.ransac_px; }),
      intOption("diminish.min_inliers", "Tracking gate: fewer inliers than this and the pose is not trusted (the live frame is shown)", 6, 5000,
                [](Settings& s) -> int& { return s.diminish.min_inliers; }),
      realOption("diminish.min_inlier_ratio", "Tracking gate: smallest fraction of tracked points that are inliers", 0, 1,
                [](Settings& s) -> double& { return s.diminish.min_inlier_ratio; }),
      realOption("diminish.max_rms_px", "Tracking gate: largest RMS reprojection error of the inliers, in pixels", 0.1, 50,
                [](Settings& s) -> double& { return s.diminish.max_rms_px; }),
      intOption("diminish.roi_margin_px", "Tracking: corners this close to an ROI (pixels) are left out", 0, 200,
                [](Settings& s) -> int& { return s.diminish.roi_margin_px; }),
      enumOption<bool>("diminish.relocalization_feature", "Relocalization: the local feature, sift (survives viewpoint and lighting change) or orb (faster, weaker)",
                {{"sift", false}, {"orb", true}}, [](Settings& s) -> bool& { return s.diminish.orb_relocalization; }),
      intOption("diminish.sift_features", "Relocalization: SIFT features per image", 100, 20000,
                [](Settings& s) -> int& { return s.diminish.sift_features; }),
      intOption("diminish.orb_features", "Relocalization: ORB features per image", 100, 20000,
                [](Settings& s) -> int& { return s.diminish.orb_features; }),
      enumOption<bool>("diminish.retrieval", "Relocalization: keyframes to match found by votes of the live features in an index of every keyframe's (votes) or by whole-image thumbnails (thumbnails)",
                {{"votes", false}, {"thumbnails", true}}, [](Settings& s) -> bool& { return s.diminish.thumbnail_retrieval; }),
      flagOption("diminish.photometric_registration", "Correct the IBR image's colour with per-vertex RGB ratios (paper section 5)",
                [](Settings& s) -> bool& { return s.diminish.photometric_registration; }),
      intOption("diminish.patch_px", "Photometric registration: side w of the patches of equation (5), in pixels", 3, 63,
                [](Settings& s) -> int& { return s.diminish.patch_px; }),
      realOption("diminish.ratio_smoothing", "Photometric registration: weight of a new measurement against the running ratio", 0.01, 1,
                [](Settings& s) -> double& { return s.diminish.ratio_smoothing; }),
      intOption("diminish.blur_radius_px", "Region blending: box-blur radius of the ROI mask, in pixels", 0, 100,
                [](Settings& s) -> int& { return s.diminish.blur_radius_px; }),
      intChoiceOption("diminish.tracking_downscale", "Tracking by synthesis runs on the IBR and live images shrunk by this (0: the most that leaves 320 pixels across)", {0, 1, 2, 4},
                [](Settings& s) -> int& { return s.diminish.tracking_downscale; }),
      flagOption("diminish.background_photometric", "Estimate the colour ratios of a frame on a worker thread while the next is tracked",
                [](Settings& s) -> bool& { return s.diminish.background_photometric; }),
      flagOption("diminish.background_tracking_reference", "Prepare the next frame's tracking reference (the corners of the IBR just drawn) on a worker thread while this frame is composited",
                [](Settings& s) -> bool& { return s.diminish.background_tracking_reference; }),
      flagOption("diminish.background_relocalization", "Live loops (the daemon, bench run): relocalize on a worker thread while the frames that arrive meanwhile pass through, instead of holding the frame path for it; offline tools (run, eval) always relocalize in line",
                [](Settings& s) -> bool& { return s.diminish.background_relocalization; }),
      intChoiceOption("diminish.render_downscale", "The IBR image is drawn at the view size divided by this and scaled back up (2: a quarter of the fragment work, a softer fill; 0: 2 from 640 pixels across, else 1)", {0, 1, 2},
                [](Settings& s) -> int& { return s.diminish.render_downscale; }),
      realOption("diminish.stale_fraction", "Stale model: the least fraction of the textured pixels around the ROI whose local correlation with the model is lost that says the model no longer matches (the bound is learned: the median of the first stale_frames frames plus stale_margin, within stale_fraction..stale_ceiling)", 0, 1,
                [](Settings& s) -> double& { return s.diminish.stale_fraction; }),
      realOption("diminish.stale_margin", "Stale model: how far above the first frames' median the fraction must rise", 0, 1,
                [](Settings& s) -> double& { return s.diminish.stale_margin; }),
      realOption("diminish.stale_ceiling", "Stale model: the most the learned bound may be (a scene changed around the object reads about 0.9)", 0, 1,
                [](Settings& s) -> double& { return s.diminish.stale_ceiling; }),
      intOption("diminish.stale_frames", "Stale model: frames in a row before the model is declared stale (or trusted again)", 1, 1000,
                [](Settings& s) -> int& { return s.diminish.stale_frames; }),
      // [daemon]: diminishd (docs/daemon.md).
      textOption("daemon.socket", "Control socket path (docs/protocol.md)",
                [](Settings& s) -> std::string& { return s.daemon.socket; }),
      textOption("daemon.group", "Group of the control socket (mode 0660) and of the clients that may change state besides root; empty: the daemon's own group",
                [](Settings& s) -> std::string& { return s.daemon.group; }),
      intOption("daemon.max_clients", "Control connections at once; more are refused", 1, 1024,
                [](Settings& s) -> int& { return s.daemon.max_clients; }),
      intOption("daemon.max_line_bytes", "Longest request line, in bytes; a longer one gets an error and the connection is closed", 256, 16777216,
                [](Settings& s) -> int& { return s.daemon.max_line_bytes; }),
      intOption("daemon.max_pending", "Requests of one client waiting for a reply; more get an error", 1, 1024,
                [](Settings& s) -> int& { return s.daemon.max_pending; }),
      textOption("daemon.model", "Model loaded at start when the state file names none (a name in state_dir/models; empty: none)",
                [](Settings& s) -> std::string& { return s.daemon.model; }),
      textOption("daemon.source", "Camera: v4l2:/dev/..., v4l2:card=NAME, libcamera:[ID], or a replayed sequence (docs/datasets.md)",
                [](Settings& s) -> std::string& { return s.daemon.source; }),
      textOption("daemon.intrinsics", "Calibration file `fx fy cx cy [k1 ...]` for a source that carries none (empty: state_dir/calibration.txt when it exists)",
                [](Settings& s) -> std::string& { return s.daemon.intrinsics; }),
      intOption("daemon.width", "Live camera: requested width, in pixels", 16, 8192,
                [](Settings& s) -> int& { return s.daemon.width; }),
      intOption("daemon.height", "Live camera: requested height, in pixels", 16, 8192,
                [](Settings& s) -> int& { return s.daemon.height; }),
      realOption("daemon.fps", "Live camera: requested frame rate", 1, 240,
                [](Settings& s) -> double& { return s.daemon.fps; }),
      enumOption<ReplayMode>("daemon.replay_mode", "Replayed source: live (paced like the recording, the freshest frame wins) or step (every frame in order, read only while capturing or diminishing; for tests and demos)",
                {{"live", ReplayMode::Live}, {"step", ReplayMode::Step}}, [](Settings& s) -> ReplayMode& { return s.daemon.replay_mode; }),
      flagOption("daemon.replay_loop", "Live replay: start again after the last frame",
                [](Settings& s) -> bool& { return s.daemon.replay_loop; }),
      textOption("daemon.replay_range", "Replayed source: frames A:B to play (0-based, B exclusive, may be empty; empty: all)",
                [](Settings& s) -> std::string& { return s.daemon.replay_range; }),
      textOption("daemon.output", "Where output frames go: null, file:out.avi, file:dir/, v4l2-out:/dev/videoN, kms[:card0[:connector[:WxH]]]",
                [](Settings& s) -> std::string& { return s.daemon.output; }),
      intOption("daemon.output_max_mib", "A file output (video or image folder) stops writing once it holds this many MiB, so that it cannot fill the disk", 1, 1048576,
                [](Settings& s) -> int& { return s.daemon.output_max_mib; }),
      textOption("daemon.button_chip", "GPIO chip of the buttons and the LED (gpiochipN, /dev/gpiochipN or a chip label)",
                [](Settings& s) -> std::string& { return s.daemon.button_chip; }),
      textOption("daemon.button_a", "GPIO line (name or offset) of button A; empty: none",
                [](Settings& s) -> std::string& { return s.daemon.button_a; }),
      textOption("daemon.button_b", "GPIO line (name or offset) of button B; empty: none",
                [](Settings& s) -> std::string& { return s.daemon.button_b; }),
      textOption("daemon.led", "GPIO line of the status LED (lit while capturing, blinking while diminishing); empty: none",
                [](Settings& s) -> std::string& { return s.daemon.led; }),
      intOption("daemon.long_press_ms", "A press held this long is a long press, in milliseconds", 100, 10000,
                [](Settings& s) -> int& { return s.daemon.long_press_ms; }),
      intOption("daemon.debounce_ms", "Button debounce time, in milliseconds", 0, 1000,
                [](Settings& s) -> int& { return s.daemon.debounce_ms; }),
      buttonOption("daemon.a_short", "Action of a short press of button A",
                [](Settings& s) -> ButtonAction& { return s.daemon.a_short; }),
      buttonOption("daemon.a_long", "Action of a long press of button A",
                [](Settings& s) -> ButtonAction& { return s.daemon.a_long; }),
      buttonOption("daemon.b_short", "Action of a short press of button B",
                [](Settings& s) -> ButtonAction& { return s.daemon.b_short; }),
      buttonOption("daemon.b_long", "Action of a long press of button B",
                [](Settings& s) -> ButtonAction& { return s.daemon.b_long; }),
      buttonOption("daemon.ab_long", "Action when buttons A and B are held together (their long presses within 400 ms)",
                [](Settings& s) -> ButtonAction& { return s.daemon.ab_long; }),
      textOption("daemon.calibration_pattern", "Board a calibration started by a button looks for: KIND:COLUMNSxROWS:SPACING_MM (chessboard, charuco, circles, acircles)",
                [](Settings& s) -> std::string& { return s.daemon.calibration_pattern; }),
      intOption("daemon.roi_radius_px", "ROI placed by a button or without a size: radius at its depth, in pixels", 2, 4096,
                [](Settings& s) -> int& { return s.daemon.roi_radius_px; }),
      intOption("daemon.roi_height_px", "ROI placed by a button or without a size: height at its depth, in pixels", 2, 4096,
                [](Settings& s) -> int& { return s.daemon.roi_height_px; }),
      // [web]: the setup page (docs/web.md).
      flagOption("web.enabled", "Serve the setup page (live preview, ROI placement, capture and diminish from a browser)",
                [](Settings& s) -> bool& { return s.web.enabled; }),
      textOption("web.listen", "Address of the setup page, HOST:PORT (an IPv4 address or localhost; port 0: any free one); an address other than loopback needs web.token_file",
                [](Settings& s) -> std::string& { return s.web.listen; }),
      textOption("web.token_file", "File holding the page's credential (its first line; mode 0600); empty: none, and the page listens on loopback only",
                [](Settings& s) -> std::string& { return s.web.token_file; }),
      intOption("web.preview_fps", "Preview frames a second at most (encoded off the frame path, only while someone watches)", 1, 60,
                [](Settings& s) -> int& { return s.web.preview_fps; }),
      intOption("web.max_connections", "HTTP connections at once; more are refused", 2, 256,
                [](Settings& s) -> int& { return s.web.max_connections; }),
  };
  return all;
}

const Option* findOption(const std::string& key) {
  for (const Option& o : options())
    if (o.key == key) return &o;
  return nullptr;
}

std::string where(const std::string& file, const toml::source_region& region) {
  std::ostringstream s;
  s << file;
  if (region.begin.line > 0) s << ":" << region.begin.line << ":" << region.begin.column;
  return s.str();
}

// toml++ tables iterate in key order; problems are reported in file order.
void applyTable(Settings& settings, const toml::table& root, const std::string& file, const std::vector<OptionCheck>& checks,
                std::vector<std::string>& all_problems) {
  std::vector<std::pair<toml::source_position, std::string>> problems;
  const auto report = [&](const toml::node& node, const std::string& what) {
    problems.emplace_back(node.source().begin, where(file, node.source()) + ": " + what);
  };
  for (const auto& [section_key, section_node] : root) {
    const std::string section(section_key.str());
    const toml::table* section_table = section_node.as_table();
    if (!section_table) {
      report(section_node, "'" + section + "' must be a [section]");
      continue;
    }
    for (const auto& [name_key, node] : *section_table) {
      const std::string key = section + "." + std::string(name_key.str());
      const Option* option = findOption(key);
      if (!option) {
        report(node, "unknown option '" + key + "'");
        continue;
      }
      std::string why = option->assign(settings, node);
      if (why.empty() && node.is_string())
        for (const OptionCheck& check : checks)
          if (check.key == key && why.empty())
            if (const std::string refused = check.why(*node.value<std::string>()); !refused.empty()) why = "is not usable: " + refused;
      if (!why.empty()) report(node, "'" + key + "' " + why);
    }
  }
  std::stable_sort(problems.begin(), problems.end(), [](const auto& a, const auto& b) {
    return a.first.line != b.first.line ? a.first.line < b.first.line : a.first.column < b.first.column;
  });
  for (auto& p : problems) all_problems.push_back(std::move(p.second));
}

}  // namespace

const char* toString(ButtonAction action) {
  for (const auto& [name, value] : buttonActionNames())
    if (value == action) return name;
  return "?";
}

const char* toString(ReplayMode mode) { return mode == ReplayMode::Step ? "step" : "live"; }

SettingsError::SettingsError(std::vector<std::string> problems)
    : std::runtime_error([&] {
        std::string all = "invalid configuration:";
        for (const auto& p : problems) all += "\n  " + p;
        return all;
      }()),
      problems_(std::move(problems)) {}

Settings loadSettings(const std::string& path, const std::vector<std::string>& overrides, const std::vector<OptionCheck>& checks) {
  for (const OptionCheck& check : checks)
    if (!findOption(check.key)) throw std::logic_error("a check for an unknown option '" + check.key + "'");
  Settings settings;
  std::vector<std::string> problems;
  if (!path.empty()) {
    try {
      const toml::table root = toml::parse_file(path);
      applyTable(settings, root, path, checks, problems);
    } catch (const toml::parse_error& e) {
      problems.push_back(where(path, e.source()) + ": " + std::string(e.description()));
    }
  }
  for (const std::string& item : overrides) {
    const auto eq = item.find('=');
    const std::string key = item.substr(0, eq);
    const auto dot = key.find('.');
    if (eq == std::string::npos || dot == std::string::npos) {
      problems.push_back("override '" + item + "': expected section.key=value");
      continue;
    }
    const std::string value = item.substr(eq + 1);
    toml::table parsed;
    try {
      parsed = toml::parse("v = " + value);
    } catch (const toml::parse_error&) {
      parsed = toml::table{{"v", value}};  // a bare word: take it as a string
    }
    toml::table root{{key.substr(0, dot), toml::table{{key.substr(dot + 1), *parsed.get("v")}}}};
    applyTable(settings, root, "override '" + item + "'", checks, problems);
  }
  if (!problems.empty()) throw SettingsError(std::move(problems));
  return settings;
}

std::optional<std::string> printOption(const Settings& settings, const std::string& key) {
  const Option* option = findOption(key);
  if (!option) return std::nullopt;
  return option->show(settings);
}

std::string printSettings(const Settings& settings) {
  std::ostringstream out;
  std::string section;
  for (const Option& o : options()) {
    const std::string this_section = o.key.substr(0, o.key.find('.'));
    if (this_section != section) {
      out << (section.empty() ? "" : "\n") << "[" << this_section << "]\n";
      section = this_section;
    }
    out << "# " << o.help << "\n" << o.key.substr(o.key.find('.') + 1) << " = " << o.show(settings) << "\n";
  }
  return out.str();
}

}  // namespace diminish
