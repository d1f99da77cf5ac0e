// The buffers a KMS output scans out: a GBM surface (the EGL window the drawing goes into), a DRM
// framebuffer per GBM buffer, the first frame shown with a modeset and later ones with page flips
// paced by the display's flip events. No libdrm or GBM type here.
#pragma once

#include <memory>

#include "algo/core/result.h"
#include "hal/output/kms/kms_device.h"

namespace diminish::hal {

class KmsFlipChain {
 public:
  // A scan-out surface of the device's mode size on `gbm` (the gbm_device* on device.fd()).
  static Result<std::unique_ptr<KmsFlipChain>> create(KmsDevice& device, void* gbm);
  ~KmsFlipChain();  // releases the shown buffer (see releaseShown) and the GBM surface
  KmsFlipChain(const KmsFlipChain&) = delete;
  KmsFlipChain& operator=(const KmsFlipChain&) = delete;

  // The gbm_surface*, to make the EGL window surface on.
  void* nativeWindow() const;
  // Waits (at most `timeout_ms`) for the queued flip's event; the buffer it replaced goes back to
  // the GBM surface. Succeeds at once when no flip is queued.
  Result<void> waitForFlip(int timeout_ms);
  // Shows what the last eglSwapBuffers put in the surface: a modeset for the first frame, a page
  // flip later. Call waitForFlip() first: one flip is queued at a time.
  Result<void> present();
  // Whether a frame is on screen or queued.
  bool showing() const;
  // Gives the shown buffer back to GBM: before the EGL surface is destroyed, which must come
  // before the GBM surface is (Mesa releases through the EGL surface).
  void releaseShown();

  struct Impl;

 private:
  explicit KmsFlipChain(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace diminish::hal
