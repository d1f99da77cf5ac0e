// The daemon's options whose values other layers parse (an output spec, a calibration pattern, a
// frame range): checked when the configuration loads, so a bad one is reported with its file:line
// at start instead of surfacing later as a degraded condition or a log line at a button press.
#pragma once

#include <vector>

#include "config/settings.h"

namespace diminish::daemon {

std::vector<OptionCheck> daemonOptionChecks();

}  // namespace diminish::daemon
