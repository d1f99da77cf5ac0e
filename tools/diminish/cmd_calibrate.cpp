// diminish calibrate SOURCE --pattern KIND --size WxH --square MM: intrinsics and distortion of a
// camera from views of a board, with the quality report (algo/calib), stored per camera identity
// and capture mode under the state directory, where `capture` and `run` find it.
// SOURCE is an image folder (every view the board is found in is used), a recording or a live
// camera spec (only views that add position, tilt or scale are kept; a live camera stops when
// there are enough).
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "algo/calib/calibration_session.h"
#include "algo/calib/calibration_store.h"
#include "generated/build_config.h"
#include "hal/camera/open_camera_source.h"
#include "tools/diminish/calibration_lookup.h"
#include "tools/diminish/commands.h"

namespace diminish::tool {
namespace {

using nlohmann::json;

struct CalibrateArgs {
  std::string source, kind, pattern, size, dictionary = "DICT_4X4_50", json_out, select = "auto";
  double square_mm = 0, marker_mm = 0;
  int width = 640, height = 480, max_frames = 0, step = 1;
  double fps = 30;
  bool no_store = false, quiet = false;
  CameraChoice camera;
};

class Failed : public std::runtime_error {
  using std::runtime_error::runtime_error;
};

calib::PatternSpec patternFrom(const CalibrateArgs& a) {
  calib::PatternSpec spec;
  const auto kind = calib::patternKindFromName(a.pattern);
  if (!kind) throw Failed("--pattern '" + a.pattern + "' is not one of chessboard, charuco, circles, acircles");
  spec.kind = *kind;
  const auto size = calib::parsePatternSize(a.size);
  if (!size) throw Failed("--size '" + a.size + "' is not WxH (e.g. 9x6)");
  spec.columns = size->width;
  spec.rows = size->height;
  spec.spacing_mm = a.square_mm;
  spec.marker_mm = a.marker_mm;
  spec.dictionary = a.dictionary;
  if (const std::string why = spec.validationError(); !why.empty()) throw Failed("pattern: " + why);
  return spec;
}

bool isLive(const hal::SourceInfo& info) { return info.backend == "v4l2" || info.backend == "libcamera"; }

json reportJson(const calib::CalibrationReport& r) {
  const CameraIntrinsics& k = r.intrinsics;
  json views = json::array();
  for (const auto& v : r.views) views.push_back({{"name", v.name}, {"rms_px", v.rms_px}, {"points", v.points}, {"dropped", v.dropped}});
  return {{"intrinsics", {{"width", k.width}, {"height", k.height}, {"fx", k.fx}, {"fy", k.fy}, {"cx", k.cx}, {"cy", k.cy},
                          {"distortion", k.distortion}}},
          {"rms_px", r.rms_px},
          {"views_used", r.views_used},
          {"points_used", r.points_used},
          {"views", views},
          {"dropped", r.dropped},
          {"coverage", r.coverage},
          {"uncovered", r.uncovered},
          {"tilt_spread_deg", r.tilt_spread_deg},
          {"sigma_px", {{"fx", r.sigma_fx}, {"fy", r.sigma_fy}, {"cx", r.sigma_cx}, {"cy", r.sigma_cy}}},
          {"jackknife_px", {{"fx", r.jackknife_fx}, {"fy", r.jackknife_fy}, {"cx", r.jackknife_cx}, {"cy", r.jackknife_cy}}},
          {"sigma_distortion", r.sigma_distortion},
          {"verdict", calib::toString(r.verdict)},
          {"reason", r.reason}};
}

void run(const CalibrateArgs& a) {
  const calib::PatternSpec spec = patternFrom(a);
  hal::ReplaySourceOptions replay;
  replay.kind = a.kind;
  replay.replay.pacing = hal::Pacing::Fast;
  hal::LiveCameraOptions live;
  live.width = a.width;
  live.height = a.height;
  live.fps = a.fps;
  auto opened = hal::openCameraSource(a.source, live, replay);
  if (!opened) throw Failed(opened.error());
  hal::CameraSource& source = *opened.value();
  const hal::SourceInfo& info = source.info();

  calib::SessionOptions options;
  options.pattern = spec;
  if (a.select == "auto")
    options.select_views = info.backend != "image-dir";
  else
    options.select_views = a.select == "on";
  calib::CalibrationSession session(options);
  const bool live_camera = isLive(info);
  if (!a.quiet)
    std::cout << "calibrate: " << spec.describe() << " in " << a.source << " (" << info.backend << "), "
              << (options.select_views ? "keeping views that add position, tilt or scale" : "every view the board is in")
              << "\n";

  ImageFrame frame;
  int64_t index = 0;
  while (a.max_frames <= 0 || session.progress().frames < size_t(a.max_frames)) {
    const hal::ReadStatus status = source.read(frame, std::chrono::milliseconds(5000));
    if (status == hal::ReadStatus::EndOfStream) break;
    if (status == hal::ReadStatus::Timeout) continue;
    if (status != hal::ReadStatus::Frame) throw Failed("reading " + a.source + ": " + source.lastError());
    if (index++ % std::max(1, a.step) != 0) continue;
    // Views are named by their file when the source is a folder or dataset, so that the report
    // names outlier views an installer can find and delete.
    std::string name = "frame " + std::to_string(frame.source_index >= 0 ? frame.source_index : int64_t(frame.sequence));
    if (const auto* replay = dynamic_cast<const hal::ReplaySource*>(&source); replay && replay->dataset() &&
        frame.source_index >= 0 && size_t(frame.source_index) < replay->dataset()->views.size())
      name = replay->dataset()->views[size_t(frame.source_index)].image_path.filename().string();
    const calib::FeedResult r = session.feed(frame.image, name);
    const calib::CalibrationProgress& p = session.progress();
    if (!a.quiet && (r.accepted || (r.found && !live_camera) || (live_camera && p.frames % 30 == 0)))
      std::printf("  %s: %s; %zu views, coverage %.0f%%, angles span %.0f deg%s%s\n", name.c_str(),
                  r.accepted ? "kept" : (r.found ? r.reason.c_str() : "no board"), p.accepted, 100 * p.coverage,
                  p.tilt_spread_deg, p.enough ? "; enough" : "", p.hint.empty() || p.enough ? "" : ("; next: " + p.hint).c_str());
    if (live_camera && p.enough) break;
  }
  const calib::CalibrationOutcome outcome = session.finish();
  if (!outcome.ok()) throw Failed(outcome.message);
  const calib::CalibrationReport& report = *outcome.report;
  std::cout << report.text();

  const std::string identity = a.camera.identityOf(info);
  calib::CaptureMode mode;
  mode.width = session.imageSize().width;
  mode.height = session.imageSize().height;
  json out = reportJson(report);
  out["source"] = a.source;
  out["camera_identity"] = identity;
  out["pattern"] = spec.describe();
  out["frames"] = session.progress().frames;
  out["found"] = session.progress().found;
  if (report.verdict == calib::Verdict::Redo) {
    out["stored"] = nullptr;
    if (!a.json_out.empty()) std::ofstream(a.json_out) << out.dump(2) << "\n";
    throw Failed("the calibration is not good enough to use (verdict redo: " + report.reason + "); nothing stored");
  }
  if (!a.no_store) {
    calib::StoredCalibration stored = calib::storedCalibrationFrom(report, identity, mode, spec.describe(), DIMINISH_VERSION);
    const calib::CalibrationStore store(a.camera.stateDir());
    try {
      const auto path = store.save(stored);
      std::cout << "calibrate: stored " << stored.id << " in " << path.string() << "\n";
      out["stored"] = {{"id", stored.id}, {"path", path.string()}};
    } catch (const calib::CalibrationStoreError& e) {
      throw Failed(e.what());
    }
  }
  if (!a.json_out.empty()) {
    std::ofstream file(a.json_out);
    file << out.dump(2) << "\n";
    if (!file) throw Failed("cannot write " + a.json_out);
  }
}

}  // namespace

void addCalibrateCommand(CLI::App& app) {
  static CalibrateArgs a;
  CLI::App* cmd = app.add_subcommand("calibrate", "Calibrate a camera from views of a board and store the result");
  cmd->add_option("SOURCE", a.source, "Image folder, recording, or live camera (v4l2:..., libcamera:...)")->required();
  cmd->add_option("--pattern", a.pattern, "chessboard, charuco, circles or acircles")->required();
  cmd->add_option("--size", a.size,
                  "WxH: inner corners (chessboard), squares (charuco), dots (circles; acircles as OpenCV counts them)")
      ->required();
  cmd->add_option("--square", a.square_mm,
                  "Square side in mm (chessboard, charuco); dot spacing (circles); row spacing (acircles)")
      ->required();
  cmd->add_option("--marker", a.marker_mm, "ChArUco marker side in mm (default 0.75 of the square)");
  cmd->add_option("--dictionary", a.dictionary, "ChArUco ArUco dictionary")->capture_default_str();
  cmd->add_option("--kind", a.kind, "Source kind, when the path does not tell it");
  cmd->add_option("--select", a.select, "Keep only views that add position, tilt or scale: auto (not for image folders), on, off")
      ->check(CLI::IsMember({"auto", "on", "off"}))
      ->capture_default_str();
  cmd->add_option("--step", a.step, "Look at every Nth frame of a recording")->check(CLI::PositiveNumber);
  cmd->add_option("--max-frames", a.max_frames, "Stop after this many frames (0: the recording's end; live: until enough)");
  cmd->add_option("--width", a.width, "Live camera: requested width")->capture_default_str();
  cmd->add_option("--height", a.height, "Live camera: requested height")->capture_default_str();
  cmd->add_option("--fps", a.fps, "Live camera: requested rate")->capture_default_str();
  addCameraOptions(cmd, a.camera);
  cmd->add_flag("--no-store", a.no_store, "Report only; store nothing");
  cmd->add_option("--json", a.json_out, "Write the report as JSON here");
  cmd->add_flag("-q,--quiet", a.quiet, "No progress lines");
  cmd->callback([] {
    try {
      run(a);
    } catch (const std::exception& e) {
      std::cerr << "diminish: calibrate: " << e.what() << "\n";
      exitCode() = 1;
    }
  });
}

}  // namespace diminish::tool
