// The one interface every camera backend implements: replayed files and datasets now, V4L2 and
// libcamera devices later. No vendor type appears here.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "algo/core/camera_intrinsics.h"
#include "algo/core/image_frame.h"
#include "algo/core/pose.h"

namespace diminish::hal {

// What a read() produced. Device conditions are typed, never thrown.
enum class ReadStatus {
  Frame,        // `frame` holds a new image
  EndOfStream,  // a replay reached its last frame (and is not looping)
  Timeout,      // nothing arrived within the timeout; the source is still usable
  Skipped,      // one frame could not be read (a corrupt file) and was passed over; the source goes
                // on with the next; `CameraSource::lastError()` says which frame and why
  NoCamera,     // the device is absent or was unplugged; a reopen loop may bring it back
  Error,        // an unrecoverable problem; `CameraSource::lastError()` says what
};
const char* toString(ReadStatus status);

struct SourceInfo {
  std::string backend;    // "image-dir", "video", "middlebury", "v4l2", ...
  std::string identity;   // stable camera identity, or the path a replay reads from
  std::optional<CameraIntrinsics> intrinsics;  // known calibration, if the source carries one
  double nominal_fps = 0;                      // 0 when unknown
  std::optional<int64_t> frame_count;          // replay length after start/end selection
  // Live sources: the device node and negotiated stream, "/dev/video0 YUYV 640x480 @30"; empty for replays.
  std::string stream;
};

// Exposure, gain, white balance and focus: read, set and locked. Capture and diminish lock them
// (auto-exposure drifting during a capture breaks the blending and the colour ratios) and restore
// the saved state when the mode ends.
enum class CameraControl { Exposure, Gain, WhiteBalance, Focus };
const char* toString(CameraControl control);

struct ControlState {
  bool supported = false;  // the device has the control (or its auto mode)
  bool automatic = false;  // the device adjusts it itself
  double value = 0;        // exposure in microseconds, gain as a factor, white balance in kelvin,
                           // focus in the device's own units (dioptres for libcamera)
};

class CameraSource {
 public:
  virtual ~CameraSource() = default;
  virtual const SourceInfo& info() const = 0;
  // Waits at most `timeout` for the next frame. Reuses `frame.image`'s buffer when it can.
  virtual ReadStatus read(ImageFrame& frame, std::chrono::milliseconds timeout) = 0;
  // Ground-truth camera pose of the frame with this source index, when the dataset has one.
  virtual std::optional<WorldToCamera> groundTruthPose(int64_t source_index) const { return std::nullopt; }
  virtual std::string lastError() const { return {}; }

  // Controls. A replay has none: every control reads as unsupported and setting one fails.
  virtual ControlState control(CameraControl which) const { return {}; }
  // Fixes the control at `value` (auto off); false with lastError() when the device lacks it.
  virtual bool setControl(CameraControl which, double value) { return false; }
  // Locks every supported control at its current value (auto off), remembering the prior state;
  // returns the controls the device lacks, by name, so the caller can report them.
  virtual std::vector<std::string> lockControls() { return {"exposure", "gain", "white-balance", "focus"}; }
  // Restores what lockControls() saved.
  virtual void unlockControls() {}
};

}  // namespace diminish::hal
