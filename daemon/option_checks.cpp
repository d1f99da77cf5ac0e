#include "daemon/option_checks.h"

#include "algo/calib/calibration_pattern.h"
#include "algo/core/frame_range.h"
#include "hal/output/open_frame_sink.h"

namespace diminish::daemon {

std::vector<OptionCheck> daemonOptionChecks() {
  const auto errorOf = [](const auto& result) { return result ? std::string() : result.error(); };
  return {
      {"daemon.output", [=](const std::string& v) { return errorOf(hal::parseOutputSpec(v)); }},
      {"daemon.calibration_pattern", [=](const std::string& v) { return errorOf(calib::parsePatternSpec(v)); }},
      {"daemon.replay_range", [=](const std::string& v) { return errorOf(parseFrameRange(v)); }},
  };
}

}  // namespace diminish::daemon
