// The V4L2 capture backend: mmap streaming, format/size/rate negotiation, a camera chosen by a
// stable identity, freshest-frame delivery, stall restart and an unplug/reopen loop. No V4L2
// type appears here (they stay in v4l2_source.cpp).
#pragma once

#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "algo/core/result.h"
#include "hal/camera/camera_source.h"
#include "hal/camera/live_camera_options.h"

namespace diminish::hal {

// Which device a "v4l2:..." spec names. Resolved again at every (re)open, so a camera that comes
// back under another /dev/videoN is found again when it is named by card or bus.
struct V4l2Selector {
  enum class Kind {
    Path,  // "/dev/video0", "/dev/v4l/by-id/usb-...-video-index0", "/dev/v4l/by-path/..."
    Card,  // "card=vivid" : the first capture node whose card name matches exactly
    Bus,   // "bus=usb-0000:00:14.0-1" or "bus=platform:vivid-000"
    Any,   // "" : the first capture node
  };
  Kind kind = Kind::Any;
  std::string value;
};
// `text` is what follows "v4l2:". A bare name that is not a path is taken as a card name.
Result<V4l2Selector> parseV4l2Selector(std::string_view text);
std::string describe(const V4l2Selector& selector);

// Timing of the recovery behaviour (the defaults suit a daemon; tests shorten them).
struct V4l2Recovery {
  int stall_restart_ms = 2000;  // no frame for this long: STREAMOFF + STREAMON (logged once)
  int reopen_interval_ms = 1000;  // while the camera is missing, try to reopen this often
  int buffer_count = 4;
};

// Opens the camera now; a device that is missing (or not yet a capture device, as a loopback
// before its writer streams) still gives a source, whose read() reports NoCamera until it
// appears. Fails for a malformed spec or a requested pixel format the device does not offer.
Result<std::unique_ptr<CameraSource>> openV4l2Source(std::string_view spec, const LiveCameraOptions& options,
                                                     const V4l2Recovery& recovery = {});

// The capture nodes present now, for `--list` views: path, card, bus, and the formats offered.
struct V4l2DeviceInfo {
  std::string path, card, bus, driver;
  std::vector<std::string> formats;  // "YUYV 640x480", ...
};
std::vector<V4l2DeviceInfo> listV4l2Devices();

}  // namespace diminish::hal
