// The libcamera backend's entry point (its implementation keeps every libcamera type inside
// hal/camera/libcamera/*.cpp). Builds without libcamera get inline stubs that say so.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "algo/core/result.h"
#include "generated/build_config.h"
#include "hal/camera/camera_source.h"
#include "hal/camera/live_camera_options.h"

namespace diminish::hal {

#if DIMINISH_HAVE_LIBCAMERA
// `camera_id` as `cam -l` lists it; empty: the first camera. The source captures one stream
// (Viewfinder role) at the size nearest `options`, BGR when the pipeline offers it (no
// conversion), else YUYV/UYVY/NV12/RGB/grey converted once. Frames wrap the mapped buffer when no
// conversion is needed; releasing the frame requeues its request. A removed camera reads as
// NoCamera, and read() then tries to reopen it (once a second) until it is back.
Result<std::unique_ptr<CameraSource>> openLibcameraSource(const std::string& camera_id,
                                                          const LiveCameraOptions& options);
// The ids of the cameras libcamera sees now (for `--list-cameras` and the HIL test).
Result<std::vector<std::string>> listLibcameraCameras();
#else
inline Result<std::unique_ptr<CameraSource>> openLibcameraSource(const std::string&, const LiveCameraOptions&) {
  return Failure{"libcamera backend not built (configure with DIMINISH_WITH_LIBCAMERA=ON and libcamera-dev)"};
}
inline Result<std::vector<std::string>> listLibcameraCameras() {
  return Failure{"libcamera backend not built (configure with DIMINISH_WITH_LIBCAMERA=ON and libcamera-dev)"};
}
#endif

}  // namespace diminish::hal
