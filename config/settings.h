// The one configuration of diminish (daemon and tools): typed settings with defaults, loaded from
// a TOML file (config/diminish.toml is the documented default) plus command-line overrides.
#pragma once

#include <functional>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "algo/capture/capture_options.h"  // the [capture] section is its thresholds
#include "algo/render/blend_weights.h"       // Weighting
#include "algo/render/ibr_renderer.h"        // BlendMode (a GL-free facade)  // algo/capture: the [capture] section is its thresholds

namespace diminish {

struct StoreSettings {
  // A stored keyframe image larger than this is refused before it is decoded (a corrupt or
  // hostile model must not make us allocate gigabytes).
  int max_image_width = 8192;
  int max_image_height = 8192;
  // Models, calibrations and snapshots live here (the daemon's StateDirectory); tools take it too.
  std::string state_dir = "/var/lib/diminish";
};

// [gpu]: where the OpenGL ES 3 context comes from (hal/gpu/gpu_context.h).
struct GpuConfig {
  std::string platform = "auto";  // auto (gbm, then device, then surfaceless), gbm, device, surfaceless
  std::string drm_node;           // GBM: the DRM node to open; empty = the first render node
};

// [render]: the image-based renderer (algo/render, docs/rendering.md). Mirrors
// diminish::RenderSettings of algo/render/ibr_renderer.h; the tools map one onto the other.
struct RenderConfig {
  int k = 3;                  // cameras blended per triangle fan
  double alpha = 1.0;         // equation (4): weight of the angular term (1)
  double beta = 1.0;          // equation (4): weight of the resolution term (2)
  double gamma = 1.0;         // equation (4): scale of the field-of-view term (3)
  double v_min = 0.1;         // equation (3): floor of the field-of-view term
  Weighting weighting = Weighting::Relative;  // relative (beyond the paper, docs/rendering.md) or paper
  BlendMode blend = BlendMode::SinglePass;   // fans (the paper's compositing) or single-pass (same image)
  bool visibility = false;    // per-keyframe depth test: drop a camera where the surface is hidden from it
  double visibility_tolerance = 0.02;
  int visibility_downscale = 4;
  int texture_budget_mib = 256;  // keyframe texture layers (sized for a 1 GiB board)
  int texture_downscale = 1;
  bool nearest_texels = false;  // texture_filter: linear (bilinear) or nearest (cheaper on llvmpipe)
  int max_uploads_per_frame = 2;
  int readback_downscale = 1;    // 1, 2 or 4 (the paper read back quarter-size images: 2)
  bool readback_pbo = false;     // double-buffered PBOs (one frame of latency; helps real GPUs)
};

// [diminish]: the diminish loop (algo/diminish, docs/diminish.md). Mirrors the tracking,
// photometric and stale-model parts of diminish::DiminishOptions; the tools map one onto the other.
struct DiminishConfig {
  int max_corners = 300;           // Harris corners in the previous IBR image (tracking by synthesis)
  double ransac_px = 3.0;          // EPnP RANSAC inlier distance
  int min_inliers = 30;            // tracking gate
  double min_inlier_ratio = 0.5;
  double max_rms_px = 2.0;
  int roi_margin_px = 12;          // corners this close to an ROI are left out
  // Relocalization (algo/diminish/relocalizer.h): the feature, its count per image, and how the
  // keyframes to match are retrieved (docs/diminish.md, "Relocalization").
  bool orb_relocalization = false;  // ORB instead of SIFT
  int orb_features = 1000;
  int sift_features = 2000;
  bool thumbnail_retrieval = false;  // whole-image thumbnails instead of feature votes
  bool photometric_registration = true;
  int patch_px = 15;               // w of equation (5)
  double ratio_smoothing = 0.8;    // weight of a new colour-ratio measurement (0.8: measured on `diminish eval`)
  int blur_radius_px = 8;          // soft border of the ROI mask
  int tracking_downscale = 0;      // tracking by synthesis on images shrunk by this (1, 2, 4; 0 = auto)
  bool background_photometric = true;  // colour ratios on a worker thread, off the frame path
  bool background_tracking_reference = true;  // the next frame's tracking reference on a worker thread
  bool background_relocalization = true;  // live loops: relocalize on a worker, frames pass through meanwhile
  int render_downscale = 0;        // the IBR drawn at the view size over this (1, 2; 0 = 2 from 640 px across) and scaled up
  double stale_fraction = 0.5;     // of textured pixels around the ROI that no longer correlate with the model: the bound's floor
  double stale_margin = 0.2;       // the bound: the first frames' median plus this
  double stale_ceiling = 0.85;     // ... and at most this
  int stale_frames = 10;
};

// What a button press does (docs/daemon.md, Buttons); named in the configuration, compared as this.
enum class ButtonAction { CaptureToggle, CaptureCancel, DiminishToggle, RoiCentre, RoiClear, Snapshot, CalibrateToggle, None };
const char* toString(ButtonAction action);  // "capture-toggle", ...

// How a replayed source plays in the daemon.
enum class ReplayMode {
  Live,  // paced like the recording; the freshest frame wins
  Step,  // every frame in order, read only while capturing or diminishing (tests and demos)
};
const char* toString(ReplayMode mode);  // "live", "step"

// [daemon]: diminishd, the appliance daemon (docs/daemon.md).
struct DaemonConfig {
  std::string socket = "/run/diminish/diminishd.sock";  // the control socket (docs/protocol.md)
  std::string group;               // the socket's group (mode 0660), and who besides root may change state; empty: the daemon's own
  int max_clients = 16;            // connections at once; more are refused
  int max_line_bytes = 65536;      // a longer request line gets an error and the connection is dropped
  int max_pending = 8;             // requests of one client waiting for a reply; more get an error
  std::string model;               // model to load at start when the state file names none; empty: none
  std::string source = "v4l2:/dev/video0";  // camera spec (hal/camera/open_camera_source.h) or a replay
  std::string intrinsics;          // calibration file `fx fy cx cy [k1 ...]` for a source without one; empty: state_dir/calibration.txt if present
  int width = 640, height = 480;   // live camera request
  double fps = 30;
  ReplayMode replay_mode = ReplayMode::Live;
  bool replay_loop = true;         // live replays start again after their last frame
  std::string replay_range;        // "A:B": the frames of a replay to play (B exclusive, may be empty)
  std::string output = "null";     // frame sink spec (hal/output/open_frame_sink.h)
  int output_max_mib = 1024;       // a file output (video or image folder) stops writing past this
  std::string button_chip = "gpiochip0";
  std::string button_a, button_b, led;  // GPIO line names or offsets; empty: none
  int long_press_ms = 1000;
  int debounce_ms = 30;
  ButtonAction a_short = ButtonAction::CaptureToggle, a_long = ButtonAction::CaptureCancel;
  ButtonAction b_short = ButtonAction::DiminishToggle, b_long = ButtonAction::RoiCentre;
  ButtonAction ab_long = ButtonAction::CalibrateToggle;  // both buttons held together
  std::string calibration_pattern = "chessboard:9x6:25";  // the board a button-started calibration looks for
  int roi_radius_px = 40, roi_height_px = 80;  // an ROI placed by button or `roi place` without a size
};

// [web]: the setup page (docs/web.md).
struct WebConfig {
  bool enabled = true;
  std::string listen = "127.0.0.1:8080";  // HOST:PORT; a non-loopback address needs token_file
  std::string token_file;                  // the credential (first line), a file of mode 0600; empty: none
  int preview_fps = 15;                    // preview frames a second, at most
  int max_connections = 16;
};

struct Settings {
  StoreSettings store;
  CaptureOptions capture;  // [capture]: pre-observation thresholds (docs/capture.md)
  GpuConfig gpu;
  RenderConfig render;
  DiminishConfig diminish;
  DaemonConfig daemon;
  WebConfig web;
};

// Every problem found, each as "file:line:column: message".
class SettingsError : public std::runtime_error {
 public:
  explicit SettingsError(std::vector<std::string> problems);
  const std::vector<std::string>& problems() const { return problems_; }

 private:
  std::vector<std::string> problems_;
};

// A check of a text option's value that needs more than the schema knows (a spec that hal/ parses,
// a pattern that algo/calib parses): the program that uses the option passes it to loadSettings,
// and a value it refuses is reported with file:line like any other bad value.
struct OptionCheck {
  std::string key;                                           // "section.name" of a text option
  std::function<std::string(const std::string& value)> why;  // empty when the value is good
};

// Reads `path` (empty: defaults only) then applies overrides of the form "section.key=value"
// (value in TOML syntax; a bare word is taken as a string). Unknown keys, wrong types and values
// that one of `checks` refuses are errors.
Settings loadSettings(const std::string& path, const std::vector<std::string>& overrides = {},
                      const std::vector<OptionCheck>& checks = {});

// The effective settings as TOML, each option preceded by its documentation.
std::string printSettings(const Settings& settings);
// One option's value as TOML ("16", "\"null\""); nullopt when `key` ("section.name") is no option.
std::optional<std::string> printOption(const Settings& settings, const std::string& key);

}  // namespace diminish
