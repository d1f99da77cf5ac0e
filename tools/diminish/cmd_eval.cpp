// diminish eval: the diminished-reality quality benchmark (docs/diminish.md, "Quality"), on the
// sequences described by sequence files (docs/eval.md; the built-in ones are config/eval/*.toml).
//
// There is no real object-present / object-absent pair, so for each sequence and each of its
// held-out blocks:
//  - pre-observe on the rest (the live capture of a video range, the offline build of posed
//    stills) and hold the block out;
//  - paste a textured 3D box, standing at a fixed place in the scene, into the held-out frames
//    with poses from an independent source (a reference trajectory, a dataset's calibration),
//    never with the system's estimate: the reference frame is mapped into the model's by a
//    similarity fitted on the capture frames only;
//  - optionally light the held-out frames differently (simulated, and reported as such): a
//    per-channel gain ramp and a moving point light whose effect follows the scene's geometry;
//  - run the pipeline on the occluded frames with tracking on, and score PSNR and SSIM inside the
//    box's mask and its bounding box against the untouched frames, pooled over the blocks; beside
//    it, on the same frames and masks: OpenCV inpainting (Telea, Navier-Stokes), the nearest single
//    keyframe, the pipeline without photometric registration, and the IBR drawn at the reference
//    poses (what registration without error would paste).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "algo/diminish/compositor.h"
#include "algo/eval/dr_metrics.h"
#include "algo/eval/occluder.h"
#include "algo/render/ibr_renderer.h"
#include "tools/diminish/commands.h"
#include "tools/diminish/eval_sequence.h"
#include "tools/diminish/run_support.h"

namespace diminish::tool {

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// One method's results over the blocks of a column (scores pooled over all its frames).
struct MethodTally {
  eval::RestorationScorer scorer;
  size_t lost = 0, diminished = 0, relocalizations = 0, frames = 0;
  bool pipeline = false;
  std::vector<double> ms;
  double medianMs() const {
    std::vector<double> v = ms;
    if (v.empty()) return 0;
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  }
};

// Per frame, for --frames: the registration's state and its pose error against the reference
// (rotation in degrees, camera centre in model units).
void logFrame(const char* method, const PreparedBlock& p, size_t j, const DiminishFrameResult& f) {
  const TrackingResult& t = f.tracking;
  std::fprintf(stderr, "eval: %s: %-16s frame %lld: %-12s%s corners %d tracked %d inliers %d rms %.2f", p.name.c_str(), method,
               (long long)p.held[j], toString(f.state), f.relocalized ? (t.confirmed ? " relocalized" : " relocalized (unconfirmed)") : f.tracked_matches ? " by matches" : "", t.corners, t.tracked, t.inliers,
               t.rms_px);
  if (f.pose) {
    const WorldToCamera& r = p.held_poses[j];
    std::fprintf(stderr, "; error %.2f deg, %.4g units", rotationAngleBetween(f.pose->rotation, r.rotation) * 180 / M_PI,
                 (f.pose->cameraCentre() - r.cameraCentre()).norm());
  }
  if (f.residual.textured > 0) std::fprintf(stderr, "; ring structure change %.2f", f.residual.structure_change);
  if (!t.ok && t.failure[0]) std::fprintf(stderr, "; failure: %s", t.failure);
  std::fprintf(stderr, "\n");
}

void runPipeline(const PreparedBlock& p, const std::vector<HeldFrame>& held, const DiminishOptions& options,
                 const RenderSettings& render, const char* method, bool log_frames, MethodTally& tally) {
  DiminishPipeline pipeline(p.model, p.camera, options, render);
  pipeline.setRois({eval::boundingCylinder(p.box, 0.15)});
  tally.pipeline = true;
  cv::Mat output;
  for (size_t j = 0; j < held.size(); ++j) {
    ImageFrame frame;
    frame.image = held[j].occluded;
    frame.source_index = p.held[j];
    frame.sequence = j;
    const DiminishFrameResult f = pipeline.process(frame, output);
    if (log_frames) logFrame(method, p, j, f);
    if (!f.pose) ++tally.lost;
    if (f.diminished) ++tally.diminished;
    if (f.relocalized) ++tally.relocalizations;
    ++tally.frames;
    tally.ms.push_back(f.times.total);
    tally.scorer.add(output, held[j].truth, held[j].mask);
  }
}

// The IBR drawn at the reference poses (mapped into the model's frame: exactly for posed stills,
// built in the reference frame; through the fitted similarity for video), at full size and
// without colour correction: what registration without error would paste. It separates what
// the rendering costs from what the registration costs.
void ibrAtReferencePoses(const PreparedBlock& p, const std::vector<HeldFrame>& held, const DiminishOptions& options,
                         const RenderSettings& render, MethodTally& tally) {
  const CameraIntrinsics view = p.camera.withoutDistortion();
  IbrRenderer renderer;
  renderer.setModel(*p.model);
  renderer.setSettings(render);
  RoiCompositor compositor;
  compositor.setBlurRadius(options.blur_radius);
  IbrFrame ibr;
  cv::Mat live, output;
  for (size_t j = 0; j < held.size(); ++j) {
    renderer.prefetch(p.held_poses[j], view);
    renderer.render(p.held_poses[j], view, ibr);
    compositor.buildMask({eval::boundingCylinder(p.box, 0.15)}, p.held_poses[j], view);
    if (held[j].occluded_view.channels() == 1)
      cv::cvtColor(held[j].occluded_view, live, cv::COLOR_GRAY2BGR);
    else
      held[j].occluded_view.copyTo(live);
    compositor.composite(live, ibr.colour, output);
    tally.scorer.add(output, held[j].truth, held[j].mask);
    ++tally.frames;
  }
}

void runInpainting(const std::vector<HeldFrame>& held, eval::InpaintMethod method, MethodTally& tally) {
  cv::Mat grown, out;
  const cv::Mat kernel = cv::getStructuringElement(cv::MORPH_ELLIPSE, {7, 7});
  for (const HeldFrame& h : held) {
    cv::dilate(h.mask, grown, kernel);  // covers the box's resampled edge
    eval::inpaintBaseline(h.occluded_view, grown, method, out);
    tally.scorer.add(out, h.truth, h.mask);
    ++tally.frames;
  }
}

struct EvalArgs {
  std::vector<std::string> sequences, sequence_files;
  std::string json_out, images;
  int max_width = 1280;
  bool lighting = true;
  bool log_frames = false;
};

const char* const kIbrAtReference = "IBR at reference poses";

void runEval(const EvalArgs& a) {
  const std::vector<SequenceFile> sequences = selectSequences(a.sequence_files, a.sequences);
  const Settings& config = settings();
  const auto gpu = makeGpuContext();
  const DiminishOptions options = offlineDiminishOptionsFrom(config);
  const RenderSettings render = renderSettingsFrom(config.render);

  const std::vector<std::string> methods{"diminish", "no photometric", "nearest keyframe", kIbrAtReference, "Telea", "Navier-Stokes"};
  json table = json::object();
  std::vector<std::pair<std::string, std::map<std::string, MethodTally>>> columns;
  std::vector<std::pair<std::string, std::string>> skipped;
  // Every sequence is read and checked before any work, so that a bad file writes nothing.
  std::vector<LoadedSequence> loaded_sequences;
  for (const SequenceFile& spec : sequences) {
    std::fprintf(stderr, "eval: %s: loading %s\n", spec.name.c_str(), spec.file.c_str());
    loaded_sequences.push_back(loadSequence(spec, a.max_width));
  }
  for (const LoadedSequence& loaded : loaded_sequences) {
    const SequenceFile& spec = loaded.spec;
    const size_t first_column = columns.size();
    for (int lit = 0; lit < (a.lighting ? 2 : 1); ++lit)
      columns.emplace_back(spec.name + (lit ? " +light (simulated)" : ""), std::map<std::string, MethodTally>{});
    std::vector<std::string> notes;
    bool failed = false;
    for (const FrameBlock& block : spec.held_out) {
      PreparedBlock prepared;
      try {
        prepared = prepareBlock(loaded, block, config);
      } catch (const std::exception& e) {
        std::fprintf(stderr, "eval: %s skipped: %s\n", spec.name.c_str(), e.what());
        table[spec.name] = {{"skipped", e.what()}};
        skipped.emplace_back(spec.name, e.what());
        failed = true;
        break;
      }
      std::fprintf(stderr, "eval: %s: %s; %zu keyframes, %zu vertices; box %.3g x %.3g x %.3g (model units)\n",
                   prepared.name.c_str(), prepared.model_note.c_str(), prepared.model->keyframes.size(),
                   prepared.model->vertices.size(), prepared.box.width, prepared.box.depth, prepared.box.height);
      notes.push_back(block.text() + ": " + prepared.model_note);
      for (int lit = 0; lit < (a.lighting ? 2 : 1); ++lit) {
        const auto held = makeHeldFrames(prepared, loaded, lit != 0);
        std::map<std::string, MethodTally>& results = columns[first_column + size_t(lit)].second;
        runPipeline(prepared, held, options, render, "diminish", a.log_frames, results["diminish"]);
        DiminishOptions plain = options;
        plain.photometric_registration = false;
        runPipeline(prepared, held, plain, render, "no photometric", a.log_frames, results["no photometric"]);
        RenderSettings nearest = render;
        nearest.k = 1;
        runPipeline(prepared, held, plain, nearest, "nearest keyframe", a.log_frames, results["nearest keyframe"]);
        ibrAtReferencePoses(prepared, held, options, render, results[kIbrAtReference]);
        runInpainting(held, eval::InpaintMethod::Telea, results["Telea"]);
        runInpainting(held, eval::InpaintMethod::NavierStokes, results["Navier-Stokes"]);
        if (!a.images.empty() && block.begin == spec.held_out.front().begin) {
          fs::create_directories(a.images);
          // One picture per column: input, diminished, untouched, for the middle frame of the first block.
          DiminishPipeline pipeline(prepared.model, prepared.camera, options, render);
          pipeline.setRois({eval::boundingCylinder(prepared.box, 0.15)});
          cv::Mat output, picture;
          for (size_t j = 0; j <= held.size() / 2; ++j) {
            ImageFrame frame;
            frame.image = held[j].occluded;
            frame.sequence = j;
            pipeline.process(frame, output);
          }
          const HeldFrame& h = held[held.size() / 2];
          sideBySide({&h.occluded_view, &output, &h.truth}, {"input", "diminished", "untouched"}, picture);
          std::string file = columns[first_column + size_t(lit)].first;
          std::replace_if(file.begin(), file.end(), [](char c) { return !std::isalnum(static_cast<unsigned char>(c)); }, '_');
          cv::imwrite((fs::path(a.images) / (file + ".png")).string(), picture);
        }
      }
    }
    if (failed) {
      columns.resize(first_column);
      continue;
    }
    for (size_t c = first_column; c < columns.size(); ++c) {
      json& entry = table[columns[c].first];
      entry["sequence_file"] = spec.file.string();
      entry["held_out"] = json::array();
      for (const FrameBlock& b : spec.held_out) entry["held_out"].push_back(b.text());
      entry["models"] = notes;
      entry["frames"] = columns[c].second.at("diminish").frames;
      for (const auto& [m, r] : columns[c].second) {
        const eval::RestorationScore score = r.scorer.result();
        entry["methods"][m] = {{"psnr_mask_db", score.psnr_mask}, {"ssim_mask", score.ssim_mask}, {"psnr_box_db", score.psnr_box},
                               {"ssim_box", score.ssim_box},      {"mask_pixels", score.mask_pixels}};
        if (r.pipeline) {
          entry["methods"][m]["frames_lost"] = r.lost;
          entry["methods"][m]["frames_diminished"] = r.diminished;
          entry["methods"][m]["relocalizations"] = r.relocalizations;
          entry["methods"][m]["median_frame_ms"] = r.medianMs();
        }
      }
    }
  }

  // The table: methods down, sequences across; PSNR / SSIM inside the mask.
  std::printf("## diminish eval\n\nMasked PSNR (dB) / SSIM inside the pasted box against the untouched frames, pooled over the\n"
              "held-out blocks; in brackets, over the box's bounding box. Lighting marked (simulated) is a simulated\n"
              "change applied to the held-out frames.\n\n");
  std::printf("| method |");
  for (const auto& c : columns) std::printf(" %s |", c.first.c_str());
  std::printf("\n|---|");
  for (size_t i = 0; i < columns.size(); ++i) std::printf("---|");
  std::printf("\n");
  for (const std::string& m : methods) {
    std::printf("| %s |", m.c_str());
    for (const auto& c : columns) {
      const MethodTally& r = c.second.at(m);
      const eval::RestorationScore score = r.scorer.result();
      std::printf(" %.2f / %.3f (%.2f)", score.psnr_mask, score.ssim_mask, score.psnr_box);
      if (r.pipeline && r.lost) std::printf(", lost %zu", r.lost);
      std::printf(" |");
    }
    std::printf("\n");
  }
  std::printf("\nTargets: no frame lost; diminish >= (IBR at reference poses) - 1 dB; diminish >= Telea + 6 dB\n"
              "wherever the IBR at the reference poses is; photometric registration >= +3 dB over none under the\n"
              "lighting change.\n\n");
  for (const auto& [column, r] : columns) {
    const double d = r.at("diminish").scorer.result().psnr_mask;
    const double telea = r.at("Telea").scorer.result().psnr_mask;
    const double reference = r.at(kIbrAtReference).scorer.result().psnr_mask;
    const bool lit = column.find("+light") != std::string::npos;
    std::printf("%s: vs Telea %+.2f dB, vs nearest keyframe %+.2f dB, vs IBR at reference poses %+.2f dB", column.c_str(), d - telea,
                d - r.at("nearest keyframe").scorer.result().psnr_mask, d - reference);
    bool met = r.at("diminish").lost == 0 && d >= reference - 1 && (reference < telea + 6 || d >= telea + 6);
    if (lit) {
      const double gain = d - r.at("no photometric").scorer.result().psnr_mask;
      std::printf(", photometric gain %+.2f dB", gain);
      met = met && gain >= 3;
    }
    std::printf(", lost %zu of %zu: %s\n", r.at("diminish").lost, r.at("diminish").frames, met ? "met" : "MISSED");
  }
  for (const auto& [name, why] : skipped) std::printf("%s: skipped: %s\n", name.c_str(), why.c_str());
  if (!a.json_out.empty()) {
    std::ofstream(a.json_out) << table.dump(2) << "\n";
    std::printf("\nwrote %s\n", a.json_out.c_str());
  }
  if (!skipped.empty()) exitCode() = 1;
}

}  // namespace

void addEvalCommand(CLI::App& app) {
  auto a = std::make_shared<EvalArgs>();
  CLI::App* cmd = app.add_subcommand("eval", "Diminished-reality quality on real sequences with a pasted 3D occluder");
  cmd->add_option("--sequence-file", a->sequence_files, "A sequence file (docs/eval.md); repeatable. Default: config/eval/*.toml")
      ->check(CLI::ExistingFile);
  cmd->add_option("--sequence", a->sequences, "Only the built-in sequences of these names (cube, cube-still, kitti07, templeRing, dino); repeatable");
  cmd->add_option("--json", a->json_out, "Write the table as JSON to this file");
  cmd->add_option("--images", a->images, "Write one side-by-side picture per sequence into this folder");
  cmd->add_option("--max-width", a->max_width, "Downscale frames wider than this (large captures)")->capture_default_str();
  cmd->add_flag("!--no-lighting", a->lighting, "Skip the simulated lighting change");
  cmd->add_flag("--frames", a->log_frames, "Log each held-out frame's registration (state, failure, pose error) to stderr");
  cmd->callback([a] {
    try {
      runEval(*a);
    } catch (const std::exception& e) {
      std::cerr << "diminish: eval: " << e.what() << "\n";
      exitCode() = 1;
    }
  });
}

}  // namespace diminish::tool
