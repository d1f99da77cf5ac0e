// hal/ reports bad files, bad input and device conditions as diminish::Result (algo/core/result.h):
// no exception crosses the hal boundary (readers may throw internally, but catch it themselves).
#pragma once

#include "core/result.h"

namespace diminish::hal {
using diminish::Failure;
using diminish::Result;
}  // namespace diminish::hal
