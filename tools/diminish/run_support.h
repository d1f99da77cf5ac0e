// What `diminish capture`, `run`, `eval` and `bench run` share: a GPU context from [gpu], an
// in-memory capture from a source, and the side-by-side picture (the option mapping and
// whole-model writes live in config/option_mapping.h, shared with the daemon).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "algo/capture/capture_session.h"
#include "algo/diminish/diminish_pipeline.h"
#include "algo/render/ibr_renderer.h"
#include "config/option_mapping.h"
#include "config/settings.h"
#include "hal/camera/camera_source.h"
#include "hal/gpu/gpu_context.h"

namespace diminish::tool {

// renderSettingsFrom, diminishOptionsFrom and writeWholeModel come from config/option_mapping.h
// (shared with the daemon).

// The one GL context of the process, from [gpu]; throws std::runtime_error naming what was tried.
std::unique_ptr<hal::GpuContext> makeGpuContext();

struct CapturedModel {
  TexturedModel model;
  std::vector<TrackedPose> trajectory;  // the capture's own pose of every tracked frame
  size_t frames = 0;                    // frames fed
  std::string message;                  // the capture summary
};
// Pre-observation of every frame `source` plays (paper 3.1-3.3), in memory, with bundle
// adjustment as configured. Throws std::runtime_error when it never bootstraps.
CapturedModel captureFromSource(hal::CameraSource& source, const CameraIntrinsics& intrinsics,
                                const CaptureOptions& options);

// Panels (BGR or grey, resized to the first one's height) side by side with a label on each.
void sideBySide(const std::vector<const cv::Mat*>& panels, const std::vector<std::string>& labels, cv::Mat& out);

// "x,y[,z...]" into numbers; throws std::invalid_argument naming `what` when the count differs.
std::vector<double> parseNumbers(const std::string& text, size_t count, const std::string& what);

}  // namespace diminish::tool
