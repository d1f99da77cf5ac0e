// KMS kiosk output: legacy modesetting (SetCrtc once, then PageFlip with flip events) on a DRM
// card, drawing with GLES into an EGL window surface on a GBM surface. The EGL display and context
// come from hal/gpu's GpuContext (GBM platform on the same card), so the setup code is shared.
// The parts: kms_device (route, DRM master, CRTC), kms_flip (buffers and flips), kms_drawing (GLES).
#include "hal/output/kms/open_kms_sink.h"

#include "hal/gpu/gpu_context.h"
#include "hal/output/kms/kms_device.h"
#include "hal/output/kms/kms_drawing.h"
#include "hal/output/kms/kms_flip.h"
#include "hal/output/kms/kms_test_hook.h"

namespace diminish::hal {
namespace {

class KmsSink final : public FrameSink {
 public:
  ~KmsSink() override {
    // The display gets its CRTC back before our buffers go; the shown buffer goes back to GBM
    // before the EGL surface, which goes before the GBM surface (and the context last).
    if (flips_) flips_->waitForFlip(1000);
    if (device_) device_->restoreCrtc();
    if (flips_) flips_->releaseShown();
    drawing_.reset();
    flips_.reset();
    device_.reset();
  }

  Result<void> open(const KmsSinkOptions& options) {
    auto device = KmsDevice::choose(options);
    if (!device) return Failure{device.error()};
    device_ = std::move(*device);
    GpuContextOptions gpu_options;
    gpu_options.platform = GpuPlatform::Gbm;
    gpu_options.drm_node = device_->card();
    auto gpu = GpuContext::create(gpu_options);
    if (!gpu) return Failure{"KMS output on " + device_->card() + ": " + gpu.error()};
    gpu_ = std::move(*gpu);
    if (Result<void> master = device_->takeOver(gpu_->drmFd()); !master) return master;
    auto flips = KmsFlipChain::create(*device_, gpu_->gbmDevice());
    if (!flips) return Failure{flips.error()};
    flips_ = std::move(*flips);
    auto drawing = KmsDrawing::create(*gpu_, flips_->nativeWindow(), device_->width(), device_->height());
    if (!drawing) return Failure{drawing.error()};
    drawing_ = std::move(*drawing);
    return {};
  }

  Result<void> write(const ImageFrame& frame) override {
    const cv::Mat& image = frame.image;
    if (image.empty() || (image.type() != CV_8UC3 && image.type() != CV_8UC1))
      return Failure{"KMS output: frames must be CV_8UC3 BGR or CV_8UC1"};
    if (Result<void> flipped = flips_->waitForFlip(1000); !flipped) return flipped;
    if (Result<void> drawn = drawing_->drawAndSwap(image); !drawn) return drawn;
    return flips_->present();
  }

  std::string describe() const override { return device_ ? device_->describe() : "kms"; }

  Result<KmsScanoutForTests> scanoutForTests() {
    if (!flips_->showing()) return Failure{"KMS read-back: nothing shown yet"};
    if (Result<void> flipped = flips_->waitForFlip(1000); !flipped) return Failure{flipped.error()};
    KmsScanoutForTests s;
    s.card = device_->card();
    s.drm_fd = device_->fd();
    s.crtc_id = device_->crtcId();
    s.connector_id = device_->connectorId();
    s.width = device_->width();
    s.height = device_->height();
    return s;
  }

 private:
  // Declared in the order they are made; the destructor above takes them down in its own order.
  std::unique_ptr<KmsDevice> device_;
  std::unique_ptr<GpuContext> gpu_;
  std::unique_ptr<KmsFlipChain> flips_;
  std::unique_ptr<KmsDrawing> drawing_;
};

}  // namespace

Result<std::unique_ptr<FrameSink>> openKmsSink(const KmsSinkOptions& options) {
  auto sink = std::make_unique<KmsSink>();
  if (Result<void> opened = sink->open(options); !opened) return Failure{opened.error()};
  return std::unique_ptr<FrameSink>(std::move(sink));
}

Result<KmsScanoutForTests> kmsScanoutForTests(FrameSink& sink) {
  auto* kms = dynamic_cast<KmsSink*>(&sink);
  if (!kms) return Failure{"KMS read-back: not a KMS output (" + sink.describe() + ")"};
  return kms->scanoutForTests();
}

}  // namespace diminish::hal
