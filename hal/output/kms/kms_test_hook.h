// For tests only; the product never calls this. What tests/hil/kms_writeback.cpp needs to read a
// KMS output's scan-out back through the card's writeback connector: the sink's DRM fd, CRTC and
// connector. It lives here, not in the test tree, because that state is private to the sink.
#pragma once

#include <cstdint>
#include <string>

#include "algo/core/result.h"
#include "generated/build_config.h"
#include "hal/output/frame_sink.h"

namespace diminish::hal {

struct KmsScanoutForTests {
  std::string card;  // "/dev/dri/card0"
  int drm_fd = -1;   // the sink's own: borrowed, not to be closed
  uint32_t crtc_id = 0, connector_id = 0;
  int width = 0, height = 0;  // the mode's
};

// Waits for a queued page flip first, so that what is scanned out is the last frame written. A
// failure when `sink` is not a KMS output (or KMS is not built) or has shown nothing yet.
#if DIMINISH_HAVE_KMS
Result<KmsScanoutForTests> kmsScanoutForTests(FrameSink& sink);
#else
inline Result<KmsScanoutForTests> kmsScanoutForTests(FrameSink&) { return Failure{"KMS output not built"}; }
#endif

}  // namespace diminish::hal
