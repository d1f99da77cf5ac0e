// Where result frames go: KMS scan-out, a V4L2 output device (v4l2loopback), a video or image
// sequence, or nowhere. One interface; vendor types stay inside each backend.
#pragma once

#include <string>

#include "algo/core/image_frame.h"
#include "algo/core/result.h"

namespace diminish::hal {

class FrameSink {
 public:
  virtual ~FrameSink() = default;
  // Shows or writes one frame (CV_8UC3 BGR or CV_8UC1). May block for pacing (KMS flips).
  // A failure says what went wrong; later calls may succeed (a reconnected device).
  virtual Result<void> write(const ImageFrame& frame) = 0;
  virtual std::string describe() const = 0;  // "kms:card0/Virtual-1 1024x768", "v4l2-out:/dev/video3", ...
};

}  // namespace diminish::hal
