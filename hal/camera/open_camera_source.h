// Any camera from a spec string: "v4l2:/dev/v4l/by-id/...", "v4l2:card=NAME" or "v4l2:bus=INFO",
// "libcamera:ID" (or "libcamera:" for the first camera), else a replay spec (open_replay_source.h).
#pragma once

#include <memory>
#include <string>

#include "hal/camera/camera_source.h"
#include "hal/camera/live_camera_options.h"
#include "hal/camera/replay/open_replay_source.h"

namespace diminish::hal {

// True for the specs of live devices (v4l2:..., libcamera:...); anything else is a replay.
bool isLiveCameraSpec(const std::string& spec);

Result<std::unique_ptr<CameraSource>> openCameraSource(const std::string& spec, const LiveCameraOptions& live,
                                                       const ReplaySourceOptions& replay);

}  // namespace diminish::hal
