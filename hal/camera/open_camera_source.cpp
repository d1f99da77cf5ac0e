#include "hal/camera/open_camera_source.h"

#include "generated/build_config.h"
#include "hal/camera/libcamera/open_libcamera_source.h"
#if DIMINISH_HAVE_V4L2
#include "hal/camera/v4l2/v4l2_source.h"
#endif

namespace diminish::hal {

bool isLiveCameraSpec(const std::string& spec) { return spec.starts_with("v4l2:") || spec.starts_with("libcamera:"); }

Result<std::unique_ptr<CameraSource>> openCameraSource(const std::string& spec, const LiveCameraOptions& live,
                                                       const ReplaySourceOptions& replay) {
  if (spec.starts_with("v4l2:")) {
#if DIMINISH_HAVE_V4L2
    return openV4l2Source(std::string_view(spec).substr(5), live);
#else
    return Failure{"V4L2 backend not built (configure with DIMINISH_WITH_V4L2=ON)"};
#endif
  }
  if (spec.starts_with("libcamera:")) return openLibcameraSource(spec.substr(10), live);
  auto source = openReplaySource(spec, replay);
  if (!source) return Failure{source.error()};
  return std::unique_ptr<CameraSource>(std::move(*source));
}

}  // namespace diminish::hal
