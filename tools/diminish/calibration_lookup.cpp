#include "tools/diminish/calibration_lookup.h"

#include <stdexcept>

#include "tools/diminish/commands.h"

namespace diminish::tool {

std::string CameraChoice::stateDir() const { return state_dir.empty() ? settings().store.state_dir : state_dir; }

void addCameraOptions(CLI::App* cmd, CameraChoice& choice) {
  cmd->add_option("--camera", choice.identity,
                  "The camera's identity, for its stored calibration (default: the source's own: a device's identity, "
                  "or the path of a recording)");
  cmd->add_option("--state-dir", choice.state_dir, "State directory holding calibrations/ (default: [store] state_dir)");
}

ResolvedCamera resolveCamera(const hal::SourceInfo& info, cv::Size size, const CameraChoice& choice) {
  ResolvedCamera r;
  r.identity = choice.identityOf(info);
  if (info.intrinsics) {
    r.intrinsics = *info.intrinsics;
    if (const std::string why = r.intrinsics.validationError(); !why.empty())
      throw std::runtime_error("camera intrinsics are invalid: " + why);
    return r;
  }
  const calib::CalibrationStore store(choice.stateDir());
  calib::CaptureMode mode;
  mode.width = size.width;
  mode.height = size.height;
  const Result<calib::ResolvedIntrinsics> found = [&] {
    try {
      return calib::findStoredIntrinsics(store, r.identity, mode);
    } catch (const calib::CalibrationStoreError& e) {  // a stored file that cannot be read
      throw std::runtime_error(std::string("stored calibration: ") + e.what());
    }
  }();
  if (!found)
    throw std::runtime_error("no camera intrinsics: give --intrinsics or calibrate the camera (the source carries none; " +
                             found.error() + "; --camera ID names the camera a recording came from)");
  r.intrinsics = found->intrinsics;
  r.calibration_id = found->calibration_id;
  r.origin = found->origin;
  return r;
}

}  // namespace diminish::tool
