// What a live camera backend (V4L2, libcamera) is asked for when it opens a device.
#pragma once

#include <string>

namespace diminish::hal {

struct LiveCameraOptions {
  int width = 640, height = 480;  // requested; the nearest the device offers is taken
  double fps = 30;
  std::string pixel_format;       // empty: the best the device offers (YUYV, MJPEG, NV12, ...)
};

}  // namespace diminish::hal
