// The KMS kiosk output's entry point (GBM + EGL on a DRM card; every DRM type stays inside
// hal/output/kms/*.cpp). Builds without libdrm/gbm get an inline stub that says so.
#pragma once

#include <memory>
#include <string>

#include "algo/core/result.h"
#include "generated/build_config.h"
#include "hal/output/frame_sink.h"

namespace diminish::hal {

// Parsed from "kms[:CARD[:CONNECTOR[:WxH]]]"; empty fields mean "choose": the first card with a
// connected connector, that connector's preferred mode.
struct KmsSinkOptions {
  std::string card;       // "card0" or "/dev/dri/card0"
  std::string connector;  // "HDMI-A-1", "Virtual-1"
  int width = 0, height = 0;
};

// "kms", "kms:card0", "kms::HDMI-A-1", "kms:card0:Virtual-1:640x480", "kms:::800x600". A failure
// on anything else. Built with or without KMS (a spec is checked before the backend).
Result<KmsSinkOptions> parseKmsSpec(const std::string& spec);

#if DIMINISH_HAVE_KMS
// Opens the card, becomes DRM master (a clear error when another program holds the display),
// picks connector, CRTC and mode, and makes an EGL window surface on GBM. write() draws the frame
// letterboxed with GLES and queues a page flip; it waits (at most 1 s) only for the previous flip,
// so frames are paced by the display's flip events. The destructor restores the CRTC it found.
Result<std::unique_ptr<FrameSink>> openKmsSink(const KmsSinkOptions& options);
#else
inline Result<std::unique_ptr<FrameSink>> openKmsSink(const KmsSinkOptions&) {
  return Failure{"KMS output not built (configure with DIMINISH_WITH_KMS=ON, libdrm-dev and libgbm-dev)"};
}
#endif

}  // namespace diminish::hal
