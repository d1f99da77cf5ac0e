// How `diminish capture`, `run` and `calibrate` name the camera and find its calibration: the
// --camera and --state-dir options, and the intrinsics a source's frames are seen through (the
// source's own, else the stored calibration of its camera and mode, algo/calib/calibration_store.h).
#pragma once

#include <string>

#include <CLI/CLI.hpp>
#include <opencv2/core.hpp>

#include "algo/calib/calibration_store.h"
#include "hal/camera/camera_source.h"

namespace diminish::tool {

struct CameraChoice {
  std::string identity;   // --camera: the camera's identity; empty = the source's own
  std::string state_dir;  // --state-dir: empty = [store] state_dir

  std::string identityOf(const hal::SourceInfo& info) const { return identity.empty() ? info.identity : identity; }
  std::string stateDir() const;
};

// Adds --camera and --state-dir to `cmd`, documented for `what` ("the recording", ...).
void addCameraOptions(CLI::App* cmd, CameraChoice& choice);

struct ResolvedCamera {
  CameraIntrinsics intrinsics;
  std::string identity;        // what the model records as its camera
  std::string calibration_id;  // the stored calibration used; empty when the source had its own
  std::string origin;          // where the intrinsics came from, for the user
};

// The intrinsics of frames of `frame_size` from a source: the ones it carries (when given, e.g.
// --intrinsics, a dataset's calibration), else the stored calibration of the camera (exact mode,
// or another resolution of the same aspect rescaled). Throws std::runtime_error saying what to do.
ResolvedCamera resolveCamera(const hal::SourceInfo& info, cv::Size frame_size, const CameraChoice& choice);

}  // namespace diminish::tool
