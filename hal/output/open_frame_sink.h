// An output from a spec string: "null", "file:out.avi" or "file:dir/" (an image sequence),
// "v4l2-out:/dev/videoN", "kms" or "kms:card0[:connector[:WxH]]".
#pragma once

#include <memory>
#include <string>

#include "output/frame_sink.h"

namespace diminish::hal {

// Null and an error message that names the problem when the spec is malformed, the device
// cannot be opened, or the build lacks the backend.
std::unique_ptr<FrameSink> openFrameSink(const std::string& spec, std::string& error);

}  // namespace diminish::hal
