// `diminish bench reloc`: relocalization from scratch (no prior pose) of every held-out frame of
// each sequence file (docs/eval.md), against the independent reference poses mapped into the
// model's frame. Two rows per sequence and lighting:
//  - "relocalizer": Relocalizer::relocalize() alone, on the undistorted frame with the pasted box
//    in it (what the system sees; no ROI is known before a pose);
//  - "pipeline": the diminish loop's first frame after reset(), the relocalization refined by
//    synthesis against the same frame, as every real start and recovery runs it.
// An accepted pose is right when it is within --max-deg of the reference rotation and its centre
// within --max-depth-fraction of the frame's median scene depth (the model's surface at the
// reference pose); an accepted pose outside that is counted as wrong. docs/diminish.md holds a
// run's table.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "algo/diminish/diminish_pipeline.h"
#include "algo/diminish/relocalizer.h"
#include "algo/eval/occluder.h"
#include "tools/diminish/commands.h"
#include "tools/diminish/eval_sequence.h"
#include "tools/diminish/run_support.h"

namespace diminish::tool {

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct RelocArgs {
  std::vector<std::string> sequence_files, sequences;
  int max_width = 1280;
  bool lighting = true;
  double max_deg = 1.0, max_depth_fraction = 0.02;
  bool log_frames = false;
};

struct Tally {
  size_t attempts = 0, right = 0, wrong = 0;
  std::vector<double> ms, rotation_deg, centre_fraction;  // errors of the accepted poses
  std::vector<double> features_ms, retrieval_ms, first_pose_ms, guided_ms;  // the relocalizer's stages
};

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, size_t(q * double(v.size())))];
}

void count(Tally& t, const char* what, const PreparedBlock& p, size_t j, const HeldFrame& h, const TrackingResult& r, bool ok,
           double ms, const RelocArgs& a) {
  ++t.attempts;
  t.ms.push_back(ms);
  double deg = 0, fraction = 0;
  if (ok) {
    const WorldToCamera& truth = p.held_poses[j];
    deg = rotationAngleBetween(r.pose.rotation, truth.rotation) * 180 / M_PI;
    fraction = h.median_depth > 0 ? (r.pose.cameraCentre() - truth.cameraCentre()).norm() / h.median_depth : INFINITY;
    t.rotation_deg.push_back(deg);
    t.centre_fraction.push_back(fraction);
    (deg <= a.max_deg && fraction <= a.max_depth_fraction ? t.right : t.wrong)++;
  }
  if (a.log_frames) {
    std::fprintf(stderr, "bench reloc: %s: %-11s frame %lld: ", p.name.c_str(), what, (long long)p.held[j]);
    if (ok)
      std::fprintf(stderr, "accepted, %d inliers, %.2f deg, %.2f%% of depth, %.0f ms%s\n", r.inliers, deg, 100 * fraction, ms,
                   deg <= a.max_deg && fraction <= a.max_depth_fraction ? "" : "  WRONG");
    else
      std::fprintf(stderr, "refused (%s), %.0f ms\n", r.failure, ms);
  }
}

void printRow(const std::string& column, const char* what, const Tally& t) {
  std::printf("| %s | %s | %zu | %zu (%.0f%%) | %zu | %.2f / %.2f | %.2f / %.2f | %.0f / %.0f |\n", column.c_str(), what, t.attempts,
              t.right, t.attempts ? 100.0 * double(t.right) / double(t.attempts) : 0.0, t.wrong, percentile(t.rotation_deg, 0.5),
              percentile(t.rotation_deg, 1.0), 100 * percentile(t.centre_fraction, 0.5), 100 * percentile(t.centre_fraction, 1.0),
              percentile(t.ms, 0.5), percentile(t.ms, 0.95));
}

void runReloc(const RelocArgs& a) {
  const std::vector<SequenceFile> sequences = selectSequences(a.sequence_files, a.sequences);
  const Settings& config = settings();
  const auto gpu = makeGpuContext();
  const DiminishOptions options = offlineDiminishOptionsFrom(config);
  const RenderSettings render = renderSettingsFrom(config.render);

  std::vector<LoadedSequence> loaded_sequences;  // all checked before any work
  for (const SequenceFile& spec : sequences) loaded_sequences.push_back(loadSequence(spec, a.max_width));
  std::printf("## diminish bench reloc\n\nRelocalization from scratch of every held-out frame (the pasted box in view), against the\n"
              "reference poses. Right: accepted within %.2g deg and %.3g%% of the median scene depth; wrong: accepted\n"
              "outside that. Errors over the accepted poses (median / max); time per attempt (median / p95).\n\n",
              a.max_deg, 100 * a.max_depth_fraction);
  std::printf("| sequence | path | attempts | right | wrong | rotation deg | centre %% of depth | ms |\n|---|---|---|---|---|---|---|---|\n");
  bool failed = false;
  for (const LoadedSequence& loaded : loaded_sequences) {
    const SequenceFile& spec = loaded.spec;
    Tally tallies[2][2];  // [lit][relocalizer, pipeline]
    double build_ms = 0;
    for (const FrameBlock& block : spec.held_out) {
      PreparedBlock p;
      try {
        p = prepareBlock(loaded, block, config);
      } catch (const std::exception& e) {
        std::printf("| %s | skipped: %s |\n", spec.name.c_str(), e.what());
        failed = true;
        break;
      }
      Relocalizer relocalizer(options.tracking);
      const Clock::time_point begin = Clock::now();
      relocalizer.build(*p.model);
      build_ms += std::chrono::duration<double, std::milli>(Clock::now() - begin).count();
      DiminishPipeline pipeline(p.model, p.camera, options, render);
      const CameraIntrinsics view = p.camera.withoutDistortion();
      const ImageUndistorter undistort(p.camera);
      cv::Mat grey, output;
      for (int lit = 0; lit < (a.lighting ? 2 : 1); ++lit) {
        const std::vector<HeldFrame> held = makeHeldFrames(p, loaded, lit != 0);
        for (size_t j = 0; j < held.size(); ++j) {
          if (held[j].occluded_view.channels() == 3)
            cv::cvtColor(held[j].occluded_view, grey, cv::COLOR_BGR2GRAY);
          else
            held[j].occluded_view.copyTo(grey);
          const Clock::time_point start = Clock::now();
          const TrackingResult r = relocalizer.relocalize(grey, view, cv::Mat());
          const double ms = std::chrono::duration<double, std::milli>(Clock::now() - start).count();
          count(tallies[lit][0], "relocalizer", p, j, held[j], r, r.ok, ms, a);
          const Relocalizer::Times& stages = relocalizer.lastTimes();
          tallies[lit][0].features_ms.push_back(stages.features);
          tallies[lit][0].retrieval_ms.push_back(stages.retrieval);
          tallies[lit][0].first_pose_ms.push_back(stages.first_pose);
          tallies[lit][0].guided_ms.push_back(stages.guided);

          pipeline.reset();  // no prior: the next frame relocalizes
          ImageFrame frame;
          frame.image = held[j].occluded;
          frame.sequence = j;
          const DiminishFrameResult f = pipeline.process(frame, output);
          const double pipeline_ms = f.times.tracking + f.times.relocalization;
          TrackingResult refined = f.tracking;
          if (f.pose) refined.pose = *f.pose;
          count(tallies[lit][1], "pipeline", p, j, held[j], refined, f.pose.has_value(), pipeline_ms, a);
        }
      }
    }
    for (int lit = 0; lit < (a.lighting ? 2 : 1); ++lit) {
      const std::string column = spec.name + (lit ? " +light (simulated)" : "");
      printRow(column, "relocalizer", tallies[lit][0]);
      printRow(column, "pipeline", tallies[lit][1]);
    }
    const Tally& t = tallies[0][0];
    std::fprintf(stderr, "bench reloc: %s: relocalizer build %.0f ms per block; per attempt (median ms): features %.1f, "
                 "retrieval %.1f, first pose %.1f, guided search %.1f\n", spec.name.c_str(),
                 spec.held_out.empty() ? 0.0 : build_ms / double(spec.held_out.size()), percentile(t.features_ms, 0.5),
                 percentile(t.retrieval_ms, 0.5), percentile(t.first_pose_ms, 0.5), percentile(t.guided_ms, 0.5));
  }
  if (failed) exitCode() = 1;
}

}  // namespace

void addBenchRelocCommand(CLI::App& bench) {
  auto a = std::make_shared<RelocArgs>();
  CLI::App* cmd = bench.add_subcommand("reloc", "Relocalization from scratch of every held-out frame of the eval sequences");
  cmd->add_option("--sequence-file", a->sequence_files, "A sequence file (docs/eval.md); repeatable. Default: config/eval/*.toml")
      ->check(CLI::ExistingFile);
  cmd->add_option("--sequence", a->sequences, "Only the built-in sequences of these names; repeatable");
  cmd->add_option("--max-width", a->max_width, "Downscale frames wider than this")->capture_default_str();
  cmd->add_option("--max-deg", a->max_deg, "Rotation error of a right pose")->capture_default_str();
  cmd->add_option("--max-depth-fraction", a->max_depth_fraction, "Centre error of a right pose, of the median scene depth")
      ->capture_default_str();
  cmd->add_flag("!--no-lighting", a->lighting, "Skip the simulated lighting change");
  cmd->add_flag("--frames", a->log_frames, "Log every attempt to stderr");
  cmd->callback([a] {
    try {
      runReloc(*a);
    } catch (const std::exception& e) {
      std::cerr << "diminish: bench reloc: " << e.what() << "\n";
      exitCode() = 1;
    }
  });
}

}  // namespace diminish::tool
