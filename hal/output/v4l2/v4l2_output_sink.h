// Result frames into a V4L2 output device (v4l2loopback, or vivid's output) for other programs:
// the format is set from the first frame (VIDIOC_S_FMT on the output queue) and each frame is
// converted once and written with write(). No V4L2 type appears here.
#pragma once

#include <memory>
#include <string>

#include "hal/common/pixel_conversion.h"
#include "hal/output/frame_sink.h"

namespace diminish::hal {

struct V4l2OutputOptions {
  std::string device;                        // "/dev/video10"
  PixelFormat format = PixelFormat::YUYV;    // what readers get; YUYV is what most programs take
  double fps = 30;                           // announced to readers (VIDIOC_S_PARM), 0: leave as is
};

// A failure when the device cannot be opened or is not an output device.
Result<std::unique_ptr<FrameSink>> openV4l2OutputSink(const V4l2OutputOptions& options);

}  // namespace diminish::hal
