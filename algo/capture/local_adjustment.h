// The capture's local bundle adjustment at a new keyframe, on a worker thread (issue 19: keyframe
// insertion off the frame path). start() copies what the adjustment reads (the keyframes' poses
// and intrinsics, the vertices, the observations), so the frame path may go on tracking and adding
// to the model while it runs; takeUp() writes the adjusted poses and vertices back. The caller
// decides when to take it up by its frame count, not by when the worker is done, so that a capture
// gives the same model on every run whatever the machine's load.
#pragma once

#include <cstddef>
#include <vector>

#include "algo/capture/bundle_adjustment.h"
#include "algo/core/background_job.h"
#include "algo/model/textured_model.h"

namespace diminish {

class LocalAdjustmentJob {
 public:
  explicit LocalAdjustmentJob(const BundleOptions& options);

  // Starts an adjustment of a copy of `model` (no images) and `observations`. Waits first for a
  // run not yet taken up (the caller takes each up before starting the next).
  void start(const TexturedModel& model, const std::vector<Observation>& observations);
  bool started() const { return started_; }
  // Whether the worker is still at it (no wait).
  bool running() { return job_.running(); }
  // Waits for the run to end, then writes the adjusted poses of the keyframes and positions of
  // the vertices that existed at start() into `model` (vertices and keyframes added since stay as
  // they are; nothing but the adjustment may have moved the others). False, with `model`
  // untouched, when the adjustment did not run or failed. Call only when started().
  bool takeUp(TexturedModel& model);
  // The last run's report (after takeUp).
  const BundleReport& report() const { return report_; }

 private:
  BundleOptions options_;
  TexturedModel copy_;
  std::vector<Observation> observations_;
  BundleReport report_;
  bool started_ = false;
  BackgroundJob job_;  // last: its thread starts once the rest exists
};

}  // namespace diminish
