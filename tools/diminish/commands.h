// Each subcommand of `diminish` lives in its own cmd_*.cpp and registers itself here.
#pragma once

#include <CLI/CLI.hpp>

#include "config/settings.h"

namespace diminish::tool {

// The process exit status a subcommand's callback sets (0 = success).
int& exitCode();
// The effective settings: --config FILE (default: none, built-in defaults) and --set overrides.
// Throws SettingsError, which main() reports.
const Settings& settings();

// Top-level subcommands, called from main().
void addCaptureCommand(CLI::App& app);  // cmd_capture.cpp: build a T-3DM from a recorded sequence
void addModelCommand(CLI::App& app);    // cmd_model.cpp: model info|verify|export|recover
void addReplayCommand(CLI::App& app);   // cmd_replay.cpp: replay a source through the pipeline
void addSynthCommand(CLI::App& app);    // cmd_synth.cpp: render a synthetic sequence
void addConfigCommand(CLI::App& app);   // cmd_config.cpp: config --print
void addRunCommand(CLI::App& app);      // cmd_run.cpp: the diminish loop on a recorded sequence
void addEvalCommand(CLI::App& app);     // cmd_eval.cpp: diminished-reality quality with pasted occluders
void addBenchCommand(CLI::App& app);    // cmd_bench.cpp: the `bench` group (codec, capture, render, run)
void addRecordCommand(CLI::App& app);   // cmd_record.cpp: record a source to an image sequence
void addReplayToV4l2Command(CLI::App& app);  // cmd_replay_to_v4l2.cpp: feed a sequence into v4l2loopback
void addCalibrateCommand(CLI::App& app);  // cmd_calibrate.cpp: camera calibration from views of a board

// `bench` members, called from addBenchCommand().
void addBenchCaptureCommand(CLI::App& bench);  // cmd_bench_capture.cpp: `bench capture`
void addBenchRenderCommand(CLI::App& bench);   // cmd_bench_render.cpp: `bench render`
void addBenchRunCommand(CLI::App& bench);      // cmd_bench_run.cpp: `bench run`
void addBenchRelocCommand(CLI::App& bench);    // cmd_bench_reloc.cpp: `bench reloc`

}  // namespace diminish::tool
