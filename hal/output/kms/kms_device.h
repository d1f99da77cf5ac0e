// The display side of the KMS output: which card, connector, CRTC and mode it uses, DRM master,
// the first modeset, and the CRTC's earlier state put back at the end. No libdrm type here.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "algo/core/result.h"
#include "hal/output/kms/open_kms_sink.h"

namespace diminish::hal {

class KmsDevice {
 public:
  // Probes the named card, or every /dev/dri/card* in order, for the connector and mode `options`
  // ask for (a probe fd each, so a card without a display is skipped cheaply). A failure says what
  // each card offers instead.
  static Result<std::unique_ptr<KmsDevice>> choose(const KmsSinkOptions& options);
  ~KmsDevice();  // restores the CRTC, if restoreCrtc() has not
  KmsDevice(const KmsDevice&) = delete;
  KmsDevice& operator=(const KmsDevice&) = delete;

  // On the fd that will draw and flip (the GPU context's, opened on card()): becomes DRM master
  // and saves what the CRTC shows now. The fd stays the caller's.
  Result<void> takeOver(int fd);
  // Sets the chosen mode with `framebuffer` on the CRTC: the first frame; later ones flip.
  Result<void> setMode(uint32_t framebuffer);
  // Puts back what the CRTC showed before takeOver(); later calls do nothing.
  void restoreCrtc();

  int fd() const;
  const std::string& card() const;  // "/dev/dri/card0"
  const std::string& connectorName() const;
  uint32_t connectorId() const;
  uint32_t crtcId() const;
  int width() const;
  int height() const;
  std::string describe() const;  // "kms:card0/Virtual-1 640x480@60"

  struct Impl;

 private:
  explicit KmsDevice(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace diminish::hal
