// diminish bench capture: the pre-observation figures of docs/capture.md, one row per sequence.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <thread>

#include <opencv2/imgcodecs.hpp>

#include "algo/capture/capture_session.h"
#include "algo/capture/offline_build.h"
#include "algo/core/numbers.h"
#include "algo/eval/trajectory.h"
#include "hal/camera/datasets/readers.h"
#include "tools/diminish/commands.h"
#include "tools/synth/synthetic_scene.h"

#ifndef DIMINISH_SHARED_DIR
#define DIMINISH_SHARED_DIR "../shared"
#endif

namespace diminish::tool {
namespace {

namespace fs = std::filesystem;

struct Row {
  std::string name;
  std::string bootstrap = "-", keyframes = "-", vertices = "-", coverage = "-", error = "-", ate = "-", ba = "-",
              cost = "-";
};

struct LiveSequence {
  std::vector<cv::Mat> frames;
  CameraIntrinsics intrinsics;
  std::map<int64_t, Eigen::Vector3d> reference;  // frame -> camera centre
};

struct LiveFigures {
  int64_t bootstrap = -1;
  size_t keyframes = 0, vertices = 0, tracked = 0;
  double coverage = 0, median_error = 0, ate = 0, ate_relative = 0, path = 0, ba_before = 0, ba_after = 0;
  std::vector<CaptureStageTimes> stages;  // per tracked frame
  size_t local_adjustments = 0, local_adjustment_waits = 0;
};

// `paced`: frames are fed at their timestamps (a 30 fps camera), so that work on the session's
// worker (the local adjustment) overlaps the wait for the next frame as it does live.
LiveFigures runLive(const LiveSequence& seq, CaptureOptions options, bool paced) {
  LiveFigures f;
  CaptureSession session(seq.intrinsics, options);
  ImageFrame frame;
  const auto first = std::chrono::steady_clock::now();
  for (size_t i = 0; i < seq.frames.size(); ++i) {
    frame.image = seq.frames[i];
    frame.sequence = i;
    frame.source_index = int64_t(i);
    frame.timestamp_ns = int64_t(i) * 33'333'333;
    if (paced) std::this_thread::sleep_until(first + std::chrono::nanoseconds(frame.timestamp_ns));
    const bool tracking = session.state() != CaptureState::Bootstrapping;
    const CaptureProgress progress = session.feed(frame);
    if (tracking) f.stages.push_back(progress.stage_ms);
  }
  f.bootstrap = session.bootstrapFrame();
  f.tracked = session.trackedFrames();
  f.median_error = session.medianErrorAllFrames();
  f.coverage = session.meanCoverage();
  std::vector<Eigen::Vector3d> est, ref;
  for (const TrackedPose& t : session.trajectory())
    if (auto it = seq.reference.find(t.frame_index); it != seq.reference.end()) {
      est.push_back(t.pose.cameraCentre());
      ref.push_back(it->second);
    }
  const eval::TrajectoryError e = eval::absoluteTrajectoryError(est, ref);
  f.ate = e.ate_rmse;
  f.ate_relative = e.relative;
  f.path = e.path_length;
  const CaptureSummary summary = session.finish();
  f.keyframes = summary.keyframes;
  f.local_adjustments = session.localAdjustments();
  f.local_adjustment_waits = session.localAdjustmentWaits();
  f.vertices = summary.vertices;
  f.ba_before = summary.bundle.rms_before_px;
  f.ba_after = summary.bundle.rms_after_px;
  return f;
}

std::string medianAndP99(std::vector<double> ms) {
  if (ms.empty()) return "-";
  std::sort(ms.begin(), ms.end());
  return fixed(ms[ms.size() / 2], 2) + " / " + fixed(ms[std::min(ms.size() - 1, size_t(0.99 * ms.size()))], 2);
}

// Where the tracked frames' time went, one row per step of CaptureSession::feed.
void printStageTable(const std::string& name, const std::vector<CaptureStageTimes>& stages, const std::string& waits) {
  if (stages.empty()) return;
  const std::pair<const char*, double CaptureStageTimes::*> steps[] = {
      {"pyramid", &CaptureStageTimes::pyramid},       {"LK of the model points", &CaptureStageTimes::lk},
      {"candidates, sharpness", &CaptureStageTimes::candidates}, {"re-acquisition", &CaptureStageTimes::reacquire},
      {"pose", &CaptureStageTimes::pose},             {"keyframe insertion", &CaptureStageTimes::keyframe},
      {"local BA taken up", &CaptureStageTimes::local_ba},
      {"coverage", &CaptureStageTimes::coverage},     {"total", &CaptureStageTimes::total}};
  std::cout << "\n" << name << ", fed at 30 fps, " << stages.size() << " tracked frames; " << waits << "; ms:\n\n"
            << "| step | median / p99 (all frames) | mean | frames it ran in | median / max where it ran |\n"
            << "|---|---|---|---|---|\n";
  for (const auto& [label, field] : steps) {
    std::vector<double> all, ran;
    double sum = 0;
    for (const CaptureStageTimes& t : stages) {
      all.push_back(t.*field);
      sum += t.*field;
      if (t.*field > 0) ran.push_back(t.*field);
    }
    std::sort(ran.begin(), ran.end());
    std::cout << "| " << label << " | " << medianAndP99(all) << " | " << fixed(sum / double(stages.size()), 2) << " | "
              << ran.size() << " | "
              << (ran.empty() ? std::string("-") : fixed(ran[ran.size() / 2], 2) + " / " + fixed(ran.back(), 2))
              << " |\n";
  }
}

Row liveRow(const std::string& name, const LiveSequence& seq, const CaptureOptions& options, bool with_cost,
            std::vector<CaptureStageTimes>* stages = nullptr, std::string* waits = nullptr) {
  Row row;
  row.name = name;
  if (seq.frames.empty()) {
    row.bootstrap = "(data absent)";
    return row;
  }
  const LiveFigures grown = runLive(seq, options, with_cost);
  CaptureOptions no_growth = options;
  no_growth.map_growth = false;
  const LiveFigures plain = runLive(seq, no_growth, false);
  row.bootstrap = std::to_string(grown.bootstrap);
  row.keyframes = std::to_string(grown.keyframes) + " (" + std::to_string(grown.tracked) + "/" +
                  std::to_string(seq.frames.size()) + " tracked)";
  row.vertices = std::to_string(grown.vertices) + " / " + std::to_string(plain.vertices);
  row.coverage = fixed(100 * grown.coverage, 0) + "% / " + fixed(100 * plain.coverage, 0) + "%";
  row.error = fixed(grown.median_error, 2);
  if (!seq.reference.empty()) row.ate = fixed(grown.ate, 4) + " (" + fixed(100 * grown.ate_relative, 2) + "%)";
  row.ba = fixed(grown.ba_before, 2) + " -> " + fixed(grown.ba_after, 2);
  if (with_cost) {
    std::vector<double> totals;
    for (const CaptureStageTimes& t : grown.stages) totals.push_back(t.total);
    row.cost = medianAndP99(totals);
  }
  if (stages) *stages = grown.stages;
  if (waits) *waits = "local adjustments on the worker: " + std::to_string(grown.local_adjustments) +
                     ", waited for at take-up: " + std::to_string(grown.local_adjustment_waits);
  return row;
}

std::map<int64_t, Eigen::Vector3d> referenceCentres(const fs::path& file) {
  std::map<int64_t, Eigen::Vector3d> centres;
  auto poses = hal::readTrajectory(file);
  if (!poses) return centres;
  for (const auto& p : *poses) centres[int64_t(std::llround(p.stamp))] = p.camera_to_world.cameraCentre();
  return centres;
}

LiveSequence imageSequence(const fs::path& dir, const CameraIntrinsics& intrinsics, const fs::path& reference) {
  LiveSequence seq;
  auto files = hal::listImageFiles(dir);
  if (!files) return seq;
  for (const auto& f : *files) seq.frames.push_back(cv::imread(f.string(), cv::IMREAD_UNCHANGED));
  seq.intrinsics = intrinsics;
  seq.reference = referenceCentres(reference);
  return seq;
}

LiveSequence syntheticSequence(const std::string& shared) {
  LiveSequence seq;
  const auto photos = synth::defaultPhotographs(shared, "/usr/share/visp-images-data/ViSP-images");
  if (photos.empty()) return seq;
  const synth::Scene scene = synth::tabletopScene(photos);
  seq.intrinsics = CameraIntrinsics::pinhole(640, 480, 520, 520, 319.5, 239.5);
  synth::PathOptions path;
  path.frames = 90;
  path.sweep_degrees = 40;
  synth::RenderOptions render;
  render.noise_sigma = 2;
  render.supersampling = 1;
  const auto poses = synth::orbitPath(path);
  for (size_t i = 0; i < poses.size(); ++i) {
    seq.frames.push_back(synth::renderView(scene, seq.intrinsics, poses[i], render));
    seq.reference[int64_t(i)] = poses[i].cameraCentre();
  }
  return seq;
}

Row offlineRow(const std::string& name, const fs::path& folder, const CaptureOptions& options) {
  Row row;
  row.name = name + " (offline, 2/3 views)";
  const auto dataset = hal::readMiddlebury(folder);
  if (!dataset) {
    row.bootstrap = "(data absent)";
    return row;
  }
  std::vector<PosedImage> training, held_out;
  for (size_t i = 0; i < dataset->views.size(); ++i) {
    PosedImage v;
    v.image = cv::imread(dataset->views[i].image_path.string(), cv::IMREAD_COLOR);
    v.intrinsics = *dataset->intrinsicsOf(i);
    v.pose = *dataset->views[i].ground_truth;
    (i % 3 == 2 ? held_out : training).push_back(std::move(v));
  }
  const OfflineResult built = buildFromPosedImages(training, options);
  std::vector<double> errors;
  for (const auto& v : held_out) {
    const auto e = heldOutReprojectionErrors(built, training, v, OfflineOptions{});
    errors.insert(errors.end(), e.begin(), e.end());
  }
  row.keyframes = std::to_string(built.model.keyframes.size());
  row.vertices = std::to_string(built.model.vertices.size());
  if (!errors.empty()) {
    std::nth_element(errors.begin(), errors.begin() + errors.size() / 2, errors.end());
    row.error = fixed(errors[errors.size() / 2], 2) + " held-out (" + std::to_string(errors.size()) + " pts)";
  }
  row.ba = fixed(built.bundle.rms_before_px, 2) + " -> " + fixed(built.bundle.rms_after_px, 2);
  return row;
}

void printTable(const std::vector<Row>& rows) {
  std::cout << "| sequence | bootstrap frame | keyframes | vertices (growth / none) | coverage (growth / none) | "
               "median error px (all tracked) | ATE (rel. to path) | BA RMS px | tracking ms median / p99 |\n"
               "|---|---|---|---|---|---|---|---|---|\n";
  for (const Row& r : rows)
    std::cout << "| " << r.name << " | " << r.bootstrap << " | " << r.keyframes << " | " << r.vertices << " | "
              << r.coverage << " | " << r.error << " | " << r.ate << " | " << r.ba << " | " << r.cost << " |\n";
}

}  // namespace

void addBenchCaptureCommand(CLI::App& bench) {
  static std::string shared = DIMINISH_SHARED_DIR;
  CLI::App* cmd = bench.add_subcommand("capture", "Pre-observation figures: synthetic, ViSP cube, KITTI-07, Middlebury");
  cmd->add_option("--shared", shared, "The team's shared/ folder");
  cmd->callback([] {
    try {
      const CaptureOptions options = settings().capture;
      const fs::path data = fs::path(shared) / "data";
      std::vector<Row> rows;
      std::vector<CaptureStageTimes> synthetic_stages;
      std::string synthetic_waits;
      rows.push_back(liveRow("synthetic 640x480 (noise 2)", syntheticSequence(shared), options, true, &synthetic_stages,
                             &synthetic_waits));
      CameraIntrinsics cube = CameraIntrinsics::pinhole(384, 288, 0, 0, 0, 0);
      if (auto k = hal::readIntrinsicsText(data / "visp-cube-moving/intrinsics.txt", {384, 288})) cube = *k;
      rows.push_back(liveRow("ViSP cube 384x288", imageSequence(data / "visp-cube-moving/images", cube,
                                                                 data / "visp-cube-moving/colmap/reference-poses.txt"),
                             options, false));
      const CameraIntrinsics kitti = CameraIntrinsics::pinhole(1226, 370, 707.0912, 707.0912, 601.8873, 183.1104);
      rows.push_back(liveRow("KITTI-07 1226x370", imageSequence(data / "kitti07/image_0", kitti,
                                                                data / "kitti07/colmap/reference-poses.txt"),
                             options, false));
      rows.push_back(offlineRow("templeRing", data / "templeRing", options));
      rows.push_back(offlineRow("dino", data / "dino", options));
      printTable(rows);
      printStageTable("synthetic 640x480", synthetic_stages, synthetic_waits);
    } catch (const std::exception& e) {
      std::cerr << "diminish: bench capture: " << e.what() << "\n";
      exitCode() = 1;
    }
  });
}

}  // namespace diminish::tool
