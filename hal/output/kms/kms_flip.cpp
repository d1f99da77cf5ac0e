#include "hal/output/kms/kms_flip.h"

#include <gbm.h>
#include <poll.h>
#include <xf86drm.h>
#include <xf86drmMode.h>

#include <cerrno>
#include <string>

#include "hal/common/errno_text.h"

namespace diminish::hal {

struct KmsFlipChain::Impl {
  KmsDevice* device = nullptr;
  gbm_surface* surface = nullptr;
  gbm_bo* on_screen = nullptr;  // scanned out now
  gbm_bo* pending = nullptr;    // queued by the last page flip
};

namespace {

// A framebuffer id per GBM buffer object, made on first use and removed with the bo.
uint32_t framebufferFor(gbm_bo* bo, std::string& why) {
  if (auto* id = static_cast<uint32_t*>(gbm_bo_get_user_data(bo))) return *id;
  const int fd = gbm_device_get_fd(gbm_bo_get_device(bo));
  const uint32_t handles[4] = {gbm_bo_get_handle(bo).u32}, pitches[4] = {gbm_bo_get_stride(bo)}, offsets[4] = {};
  uint32_t id = 0;
  // The primary plane may not take the alpha variant: scan it out as XRGB (alpha is 1 anyway).
  uint32_t format = gbm_bo_get_format(bo);
  if (format == GBM_FORMAT_ARGB8888) format = GBM_FORMAT_XRGB8888;
  if (drmModeAddFB2(fd, gbm_bo_get_width(bo), gbm_bo_get_height(bo), format, handles, pitches, offsets, &id, 0) != 0) {
    why = "drmModeAddFB2 failed: " + errnoText();
    return 0;
  }
  gbm_bo_set_user_data(bo, new uint32_t(id), [](gbm_bo* b, void* data) {
    auto* fb = static_cast<uint32_t*>(data);
    drmModeRmFB(gbm_device_get_fd(gbm_bo_get_device(b)), *fb);
    delete fb;
  });
  return id;
}

}  // namespace

Result<std::unique_ptr<KmsFlipChain>> KmsFlipChain::create(KmsDevice& device, void* gbm) {
  auto impl = std::make_unique<Impl>();
  impl->device = &device;
  const int w = device.width(), h = device.height();
  impl->surface = gbm_surface_create(static_cast<gbm_device*>(gbm), w, h, GBM_FORMAT_XRGB8888,
                                     GBM_BO_USE_SCANOUT | GBM_BO_USE_RENDERING);
  if (!impl->surface)
    return Failure{"KMS output: gbm_surface_create " + std::to_string(w) + "x" + std::to_string(h) + " failed"};
  return std::unique_ptr<KmsFlipChain>(new KmsFlipChain(std::move(impl)));
}

KmsFlipChain::KmsFlipChain(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

KmsFlipChain::~KmsFlipChain() {
  releaseShown();
  if (impl_->surface) gbm_surface_destroy(impl_->surface);
}

void* KmsFlipChain::nativeWindow() const { return impl_->surface; }

bool KmsFlipChain::showing() const { return impl_->on_screen || impl_->pending; }

void KmsFlipChain::releaseShown() {
  if (impl_->on_screen) gbm_surface_release_buffer(impl_->surface, impl_->on_screen);
  impl_->on_screen = nullptr;
}

Result<void> KmsFlipChain::waitForFlip(int timeout_ms) {
  const int fd = impl_->device->fd();
  while (impl_->pending) {
    pollfd p{fd, POLLIN, 0};
    const int r = poll(&p, 1, timeout_ms);
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) return Failure{"KMS output: no page-flip event within " + std::to_string(timeout_ms) + " ms"};
    drmEventContext events{};
    events.version = 2;
    events.page_flip_handler = [](int, unsigned, unsigned, unsigned, void* data) {
      auto* chain = static_cast<Impl*>(data);
      if (chain->on_screen) gbm_surface_release_buffer(chain->surface, chain->on_screen);
      chain->on_screen = chain->pending;
      chain->pending = nullptr;
    };
    drmHandleEvent(fd, &events);
  }
  return {};
}

Result<void> KmsFlipChain::present() {
  gbm_bo* bo = gbm_surface_lock_front_buffer(impl_->surface);
  if (!bo) return Failure{"KMS output: gbm_surface_lock_front_buffer failed"};
  std::string why;
  const uint32_t fb = framebufferFor(bo, why);
  if (!fb) {
    gbm_surface_release_buffer(impl_->surface, bo);
    return Failure{why};
  }
  KmsDevice& device = *impl_->device;
  if (!impl_->on_screen) {
    // First frame: set the mode. Later ones flip, paced by the display.
    if (Result<void> set = device.setMode(fb); !set) {
      gbm_surface_release_buffer(impl_->surface, bo);
      return set;
    }
    impl_->on_screen = bo;
    return {};
  }
  if (drmModePageFlip(device.fd(), device.crtcId(), fb, DRM_MODE_PAGE_FLIP_EVENT, impl_.get()) != 0) {
    const int e = errno;
    gbm_surface_release_buffer(impl_->surface, bo);
    return Failure{"KMS output: page flip failed: " + errnoText(e) +
                   (e == EACCES || e == EPERM ? " (DRM master lost to another program?)" : "")};
  }
  impl_->pending = bo;
  return {};
}

}  // namespace diminish::hal
