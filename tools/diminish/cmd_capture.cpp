// diminish capture SOURCE -o model.t3dm: pre-observation from a recorded sequence (paper 3.1-3.3)
// through the same CaptureSession the daemon drives, or an offline build from posed images.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <optional>
#include <sstream>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "algo/capture/capture_session.h"
#include "algo/capture/offline_build.h"
#include "algo/core/numbers.h"
#include "algo/eval/trajectory.h"
#include "algo/model/model_store.h"
#include "config/option_mapping.h"
#include "generated/build_config.h"
#include "hal/camera/datasets/readers.h"
#include "hal/camera/replay/open_replay_source.h"
#include "tools/diminish/calibration_lookup.h"
#include "tools/diminish/commands.h"

namespace diminish::tool {
namespace {

using nlohmann::json;

struct CaptureArgs {
  std::string source, output, kind, intrinsics, visp_xml, stats, reference;
  int64_t start = 0, end = -1;
  bool no_growth = false, no_ba = false, offline = false, overwrite = false, quiet = false;
  CameraChoice camera;  // --camera, --state-dir: whose stored calibration to use
};

class Failed : public std::runtime_error {
  using std::runtime_error::runtime_error;
};

hal::ReplaySourceOptions sourceOptions(const CaptureArgs& a) {
  hal::ReplaySourceOptions o;
  o.kind = a.kind;
  o.intrinsics_file = a.intrinsics;
  o.visp_xml = a.visp_xml;
  o.replay.pacing = hal::Pacing::Fast;
  o.replay.start = a.start;
  if (a.end >= 0) o.replay.end = a.end;
  return o;
}

// 8-bit grey or BGR, what a keyframe holds.
cv::Mat loadImage(const std::filesystem::path& path) {
  cv::Mat image = cv::imread(path.string(), cv::IMREAD_UNCHANGED);
  if (image.empty()) throw Failed("cannot read image " + path.string());
  if (image.depth() != CV_8U) image.convertTo(image, CV_8U, image.depth() == CV_16U ? 1.0 / 257 : 1.0);
  if (image.channels() == 4) cv::cvtColor(image, image, cv::COLOR_BGRA2BGR);
  return image;
}

// The camera the capture used: its identity and, when it came from the store, which calibration.
struct CaptureCamera {
  std::string identity;
  std::string calibration_id;
};

ModelMetadata metadataFor(const TexturedModel& model, const CaptureCamera& camera) {
  ModelMetadata m = model.metadata;
  m.software_version = DIMINISH_VERSION;
  m.camera_identity = camera.identity;
  m.calibration_id = camera.calibration_id;
  return m;
}

// Writes the whole model to `path` atomically (config/option_mapping.h), with this capture's
// camera identity and stored calibration.
void writeWholeModel(const TexturedModel& model, const std::string& path, const CaptureCamera& camera) {
  TexturedModel copy = model;  // keyframe images are shared, not copied
  copy.metadata.calibration_id = camera.calibration_id;
  diminish::writeWholeModel(copy, path, camera.identity, diminishOptionsFrom(settings()).tracking);
}

std::optional<std::vector<hal::TrajectoryPose>> readReference(const std::string& file) {
  if (file.empty()) return std::nullopt;
  auto poses = hal::readTrajectory(file);
  if (!poses) throw Failed(poses.error());
  return std::move(poses.value());
}

void runOffline(const CaptureArgs& a, const CaptureOptions& options, json& stats) {
  auto dataset = hal::openDataset(a.source, sourceOptions(a));
  if (!dataset) throw Failed(dataset.error());
  std::vector<PosedImage> views;
  const int64_t end = a.end >= 0 ? std::min<int64_t>(a.end, int64_t(dataset->views.size())) : int64_t(dataset->views.size());
  size_t unposed = 0;
  CaptureCamera camera{a.camera.identity.empty() ? a.source : a.camera.identity, ""};
  std::optional<ResolvedCamera> stored;  // for datasets without a calibration of their own
  for (int64_t i = std::max<int64_t>(0, a.start); i < end; ++i) {
    const hal::DatasetView& v = dataset->views[size_t(i)];
    const CameraIntrinsics* k = dataset->intrinsicsOf(size_t(i));
    if (!k) {
      if (!stored) {
        auto size = hal::probeImageSize(v.image_path);
        if (!size) throw Failed(size.error());
        hal::SourceInfo info;
        info.identity = a.source;
        stored = resolveCamera(info, *size, a.camera);
        camera.calibration_id = stored->calibration_id;
        std::cout << "capture: camera intrinsics from " << stored->origin << "\n";
      }
      k = &stored->intrinsics;
    }
    if (!v.ground_truth) {
      ++unposed;
      continue;
    }
    PosedImage view;
    view.image = loadImage(v.image_path);
    view.intrinsics = *k;
    view.pose = *v.ground_truth;
    view.timestamp_ns = v.timestamp_ns.value_or(0);
    view.name = v.name;
    views.push_back(std::move(view));
  }
  if (unposed > 0)
    throw Failed("--offline needs posed images: " + std::to_string(unposed) + " of " + std::to_string(end - a.start) +
                 " views of " + a.source + " have no pose");
  OfflineOptions offline;
  offline.bundle_adjustment = options.bundle_adjustment;
  const OfflineResult built = buildFromPosedImages(views, options, offline);
  if (!built.message.empty()) throw Failed("offline build failed: " + built.message);
  writeWholeModel(built.model, a.output, camera);
  std::cout << "capture: offline build of " << views.size() << " posed images: " << built.model.vertices.size()
            << " vertices, " << built.model.triangles.size() << " triangles, " << built.matches << " matches";
  if (built.bundle.ran)
    std::cout << "; points refined, RMS " << fixed(built.bundle.rms_before_px, 2) << " -> " << fixed(built.bundle.rms_after_px, 2)
              << " px";
  std::cout << "\ncapture: wrote " << a.output << "\n";
  stats["mode"] = "offline";
  stats["keyframes"] = built.model.keyframes.size();
  stats["vertices"] = built.model.vertices.size();
  stats["triangles"] = built.model.triangles.size();
  stats["matches"] = built.matches;
  stats["ba_rms_before_px"] = built.bundle.rms_before_px;
  stats["ba_rms_after_px"] = built.bundle.rms_after_px;
}

void runLive(const CaptureArgs& a, const CaptureOptions& options, json& stats) {
  auto opened = hal::openReplaySource(a.source, sourceOptions(a));
  if (!opened) throw Failed(opened.error());
  hal::ReplaySource& source = *opened.value();
  const auto& info = source.info();
  // The first frame gives the capture mode a stored calibration is looked up by when the source
  // carries none; it is fed to the capture like every other.
  ImageFrame frame;
  const hal::ReadStatus first = source.read(frame, std::chrono::milliseconds(5000));
  if (first != hal::ReadStatus::Frame)
    throw Failed("reading " + a.source + ": " + (first == hal::ReadStatus::EndOfStream ? "no frames" : source.lastError()));
  const ResolvedCamera resolved = resolveCamera(info, frame.image.size(), a.camera);
  if (!resolved.origin.empty()) std::cout << "capture: camera intrinsics from " << resolved.origin << "\n";
  const CameraIntrinsics& intrinsics = resolved.intrinsics;
  const CaptureCamera camera{resolved.identity, resolved.calibration_id};
  const auto reference = readReference(a.reference);

  // The store is created at the first keyframe: a capture that never bootstraps leaves no file.
  std::optional<ModelStore> store;
  const auto sink = [&](const Keyframe& kf, size_t) {
    if (!store) {
      TexturedModel empty;
      empty.metadata.scale_convention = "median-depth";
      empty.metadata.calibration = intrinsics;
      CreateOptions create;
      create.overwrite = a.overwrite;
      store.emplace(ModelStore::create(a.output, metadataFor(empty, camera), create));
    }
    store->appendKeyframe(kf);
  };
  CaptureSession session(intrinsics, options, sink);
  size_t frames = 0;
  std::vector<double> tracking_ms;
  for (bool have_frame = true;; have_frame = false) {
    if (!have_frame) {
      const hal::ReadStatus status = source.read(frame, std::chrono::milliseconds(5000));
      if (status == hal::ReadStatus::EndOfStream) break;
      if (status != hal::ReadStatus::Frame) throw Failed("reading " + a.source + ": " + source.lastError());
    }
    const auto begin = std::chrono::steady_clock::now();
    const CaptureProgress p = session.feed(frame);
    if (p.state != CaptureState::Bootstrapping)
      tracking_ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - begin).count());
    ++frames;
    const bool report = p.state_changed || frames % 10 == 0 ||
                        (p.state == CaptureState::Bootstrapping && p.message.rfind("too", 0) == 0);
    if (!a.quiet && report) {
      std::cout << "frame " << p.frame_index << " " << toString(p.state) << ": ";
      if (p.state == CaptureState::Bootstrapping)
        std::cout << p.message;
      else
        std::cout << p.keyframes << " keyframes, " << p.vertices << " vertices, coverage "
                  << fixed(100 * p.coverage, 0) << "%, views span " << fixed(p.view_range_deg, 1) << " deg, error "
                  << fixed(p.median_error_px, 2) << " px" << (p.state == CaptureState::Lost ? " (" + p.message + ")" : "");
      std::cout << "\n";
    }
  }
  if (const std::string why = session.noModelReason(); !why.empty())
    throw Failed("no model after " + std::to_string(frames) + " frames: " + why + "; no model written");
  const CaptureSummary summary = session.finish();
  if (summary.bundle.ran || !store) {  // refined poses, or a still camera's model (made at the end)
    store.reset();  // the refined poses replace the ones stored while capturing
    writeWholeModel(session.model(), a.output, camera);
  } else {
    store->writeGeometry(session.model().vertices, session.model().triangles);
    store->writeColourRatios(session.model().colour_ratios);
  }
  if (session.model().metadata.camera_motion != "parallax")
    std::cout << "capture: " << summary.message << " (no parallax in " << frames << " frames: a "
              << (session.model().metadata.camera_motion == "still" ? "still-camera" : "rotation-only") << " model)\n";
  else
    std::cout << "capture: " << summary.message << "; bootstrap at frame " << session.bootstrapFrame() << ", "
              << session.trackedFrames() << " of " << frames << " frames tracked, median error (all tracked points) "
              << fixed(session.medianErrorAllFrames(), 2) << " px\n";
  stats["mode"] = "live";
  stats["camera_motion"] = session.model().metadata.camera_motion;
  stats["frames"] = frames;
  stats["bootstrap_frame"] = session.bootstrapFrame();
  stats["tracked_frames"] = session.trackedFrames();
  stats["keyframes"] = summary.keyframes;
  stats["vertices"] = summary.vertices;
  stats["triangles"] = summary.triangles;
  stats["median_error_all_px"] = session.medianErrorAllFrames();
  stats["ba_rms_before_px"] = summary.bundle.rms_before_px;
  stats["ba_rms_after_px"] = summary.bundle.rms_after_px;
  if (!tracking_ms.empty()) {
    std::sort(tracking_ms.begin(), tracking_ms.end());
    stats["tracking_ms_median"] = tracking_ms[tracking_ms.size() / 2];
    stats["tracking_ms_p99"] = tracking_ms[std::min(tracking_ms.size() - 1, size_t(0.99 * tracking_ms.size()))];
  }
  json trajectory = json::array();
  for (const TrackedPose& t : session.trajectory()) {
    const Eigen::Vector3d c = t.pose.cameraCentre();
    trajectory.push_back({{"frame", t.frame_index}, {"centre", {c.x(), c.y(), c.z()}}});
  }
  stats["trajectory"] = trajectory;
  if (reference) {
    std::map<int64_t, Eigen::Vector3d> by_index;
    for (const auto& r : *reference) by_index[int64_t(std::llround(r.stamp))] = r.camera_to_world.cameraCentre();
    std::vector<Eigen::Vector3d> est, ref;
    for (const TrackedPose& t : session.trajectory())
      if (auto it = by_index.find(t.frame_index); it != by_index.end()) {
        est.push_back(t.pose.cameraCentre());
        ref.push_back(it->second);
      }
    const eval::TrajectoryError e = eval::absoluteTrajectoryError(est, ref);
    std::cout << "capture: ATE " << fixed(e.ate_rmse, 4) << " (" << fixed(100 * e.relative, 2) << "% of the "
              << fixed(e.path_length, 3) << " path) over " << e.pairs << " frames, after similarity alignment\n";
    stats["ate_rmse"] = e.ate_rmse;
    stats["ate_relative"] = e.relative;
    stats["ate_frames"] = e.pairs;
  }
  std::cout << "capture: wrote " << a.output << "\n";
}

}  // namespace

void addCaptureCommand(CLI::App& app) {
  static CaptureArgs a;
  CLI::App* cmd = app.add_subcommand("capture", "Build a T-3DM from a recorded sequence (pre-observation)");
  cmd->add_option("SOURCE", a.source, "Image folder, video, dataset (middlebury, nerf, colmap, tum, visp)")->required();
  cmd->add_option("-o,--output", a.output, "The model file to write (.t3dm)")->required();
  cmd->add_option("--kind", a.kind, "Source kind, when the path does not tell it");
  cmd->add_option("--intrinsics", a.intrinsics, "Calibration file: `fx fy cx cy [k1 ...]`")->check(CLI::ExistingFile);
  cmd->add_option("--visp-xml", a.visp_xml, "ViSP camera XML calibrating an image folder")->check(CLI::ExistingFile);
  addCameraOptions(cmd, a.camera);  // without --intrinsics: the stored calibration of the camera (diminish calibrate)
  cmd->add_option("--start", a.start, "First frame (0-based)")->check(CLI::NonNegativeNumber);
  cmd->add_option("--end", a.end, "One past the last frame");
  cmd->add_flag("--no-growth", a.no_growth, "Keep the bootstrap's mesh: no map growth");
  cmd->add_flag("--no-ba", a.no_ba, "No bundle adjustment before saving");
  cmd->add_flag("--offline", a.offline, "Offline build from posed images (poses from the dataset)");
  cmd->add_option("--reference", a.reference, "Reference trajectory (`index tx ty tz qx qy qz qw`) to report the ATE against")
      ->check(CLI::ExistingFile);
  cmd->add_option("--stats", a.stats, "Write figures and the trajectory as JSON here");
  cmd->add_flag("--overwrite", a.overwrite, "Replace an existing model file");
  cmd->add_flag("-q,--quiet", a.quiet, "No progress lines");
  cmd->callback([] {
    try {
      if (!a.overwrite && std::filesystem::exists(a.output))
        throw Failed(a.output + " exists: give --overwrite to replace it");
      CaptureOptions options = settings().capture;
      if (a.no_growth) options.map_growth = false;
      if (a.no_ba) options.bundle_adjustment = false;
      json stats;
      stats["source"] = a.source;
      if (a.offline)
        runOffline(a, options, stats);
      else
        runLive(a, options, stats);
      if (!a.stats.empty()) {
        std::ofstream out(a.stats);
        out << stats.dump(2) << "\n";
        if (!out) throw Failed("cannot write " + a.stats);
      }
    } catch (const std::exception& e) {
      std::cerr << "diminish: " << e.what() << "\n";
      exitCode() = 1;
    }
  });
}

}  // namespace diminish::tool
