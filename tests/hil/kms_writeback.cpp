// Writeback: attach the card's writeback connector to the sink's CRTC with a dumb XRGB8888 buffer
// in one atomic commit, wait for its out-fence, and read the buffer. Allocates freely.
#include "tests/hil/kms_writeback.h"

#include <drm_fourcc.h>
#include <poll.h>
#include <sys/mman.h>
#include <unistd.h>
#include <xf86drm.h>
#include <xf86drmMode.h>

#include <cerrno>
#include <cstring>
#include <optional>

#include <opencv2/imgproc.hpp>

#include "hal/common/errno_text.h"
#include "hal/output/kms/kms_test_hook.h"

namespace diminish::test {

using hal::errnoText;

namespace {

// A property id of a KMS object by name, 0 when it has none.
uint32_t propertyId(int fd, uint32_t object, uint32_t type, const char* name) {
  drmModeObjectProperties* props = drmModeObjectGetProperties(fd, object, type);
  if (!props) return 0;
  uint32_t id = 0;
  for (uint32_t i = 0; i < props->count_props && !id; ++i)
    if (drmModePropertyRes* p = drmModeGetProperty(fd, props->props[i])) {
      if (std::strcmp(p->name, name) == 0) id = p->prop_id;
      drmModeFreeProperty(p);
    }
  drmModeFreeObjectProperties(props);
  return id;
}

}  // namespace

Result<cv::Mat> readBackKmsScanout(hal::FrameSink& sink) {
  Result<hal::KmsScanoutForTests> scanout = hal::kmsScanoutForTests(sink);
  if (!scanout) return Failure{scanout.error()};
  const int fd = scanout->drm_fd;
  const uint32_t crtc_id = scanout->crtc_id, connector_id = scanout->connector_id;
  if (drmSetClientCap(fd, DRM_CLIENT_CAP_ATOMIC, 1) != 0 || drmSetClientCap(fd, DRM_CLIENT_CAP_WRITEBACK_CONNECTORS, 1) != 0)
    return Failure{"KMS read-back: the card has no atomic / writeback support"};
  uint32_t writeback = 0;
  if (drmModeRes* res = drmModeGetResources(fd)) {
    for (int i = 0; i < res->count_connectors && !writeback; ++i)
      if (drmModeConnector* c = drmModeGetConnector(fd, res->connectors[i])) {
        if (c->connector_type == DRM_MODE_CONNECTOR_WRITEBACK) writeback = c->connector_id;
        drmModeFreeConnector(c);
      }
    drmModeFreeResources(res);
  }
  if (!writeback) return Failure{"KMS read-back: " + scanout->card + " has no writeback connector"};
  const uint32_t w = scanout->width, h = scanout->height;
  uint32_t handle = 0, pitch = 0;
  uint64_t size = 0, offset = 0;
  if (drmModeCreateDumbBuffer(fd, w, h, 32, 0, &handle, &pitch, &size) != 0)
    return Failure{"KMS read-back: cannot create a dumb buffer: " + errnoText()};
  std::optional<cv::Mat> result;
  std::string error;
  uint32_t fb = 0;
  const uint32_t handles[4] = {handle}, pitches[4] = {pitch}, offsets[4] = {};
  int fence = -1;
  drmModeAtomicReq* req = drmModeAtomicAlloc();
  const uint32_t crtc_prop = propertyId(fd, writeback, DRM_MODE_OBJECT_CONNECTOR, "CRTC_ID");
  const uint32_t fb_prop = propertyId(fd, writeback, DRM_MODE_OBJECT_CONNECTOR, "WRITEBACK_FB_ID");
  const uint32_t fence_prop = propertyId(fd, writeback, DRM_MODE_OBJECT_CONNECTOR, "WRITEBACK_OUT_FENCE_PTR");
  if (drmModeAddFB2(fd, w, h, DRM_FORMAT_XRGB8888, handles, pitches, offsets, &fb, 0) != 0) {
    error = "KMS read-back: drmModeAddFB2 failed: " + errnoText();
  } else if (!crtc_prop || !fb_prop || !fence_prop) {
    error = "KMS read-back: the writeback connector lacks CRTC_ID / WRITEBACK_FB_ID / WRITEBACK_OUT_FENCE_PTR";
  } else {
    // Clone the scanout into the writeback connector. Drivers whose encoders cannot clone (vkms in
    // Linux 6.1) refuse that: then the writeback connector stands in for the display's connector
    // for this one commit, the CRTC and its plane unchanged, and the display comes back after.
    const uint32_t display_crtc_prop = propertyId(fd, connector_id, DRM_MODE_OBJECT_CONNECTOR, "CRTC_ID");
    bool swapped = false;
    int commit = -1;
    for (const bool swap : {false, true}) {
      drmModeAtomicSetCursor(req, 0);
      drmModeAtomicAddProperty(req, writeback, crtc_prop, crtc_id);
      drmModeAtomicAddProperty(req, writeback, fb_prop, fb);
      drmModeAtomicAddProperty(req, writeback, fence_prop, uint64_t(reinterpret_cast<uintptr_t>(&fence)));
      if (swap) drmModeAtomicAddProperty(req, connector_id, display_crtc_prop, 0);
      if ((commit = drmModeAtomicCommit(fd, req, DRM_MODE_ATOMIC_ALLOW_MODESET, nullptr)) == 0) {
        swapped = swap;
        break;
      }
      if (errno != EINVAL || !display_crtc_prop) break;
    }
    if (commit != 0) {
      error = "KMS read-back: atomic commit with the writeback connector failed: " + errnoText();
    } else {
      pollfd p{fence, POLLIN, 0};
      if (fence < 0 || poll(&p, 1, 5000) != 1) {
        error = "KMS read-back: the writeback fence did not signal within 5 s";
      } else if (drmModeMapDumbBuffer(fd, handle, &offset) != 0) {
        error = "KMS read-back: cannot map the dumb buffer: " + errnoText();
      } else if (void* map = mmap(nullptr, size, PROT_READ, MAP_SHARED, fd, off_t(offset)); map == MAP_FAILED) {
        error = "KMS read-back: mmap failed: " + errnoText();
      } else {
        const cv::Mat xrgb(int(h), int(w), CV_8UC4, map, pitch);
        cv::Mat bgr;
        cv::cvtColor(xrgb, bgr, cv::COLOR_BGRA2BGR);  // XRGB8888 little-endian is B,G,R,X in memory
        result = bgr;
        munmap(map, size);
      }
    }
    // Detach the writeback connector again (and give the display its CRTC back) so later flips are plain.
    drmModeAtomicSetCursor(req, 0);
    drmModeAtomicAddProperty(req, writeback, crtc_prop, 0);
    drmModeAtomicAddProperty(req, writeback, fb_prop, 0);
    if (swapped) drmModeAtomicAddProperty(req, connector_id, display_crtc_prop, crtc_id);
    if (drmModeAtomicCommit(fd, req, DRM_MODE_ATOMIC_ALLOW_MODESET, nullptr) != 0 && swapped && result) {
      error = "KMS read-back: giving the display its CRTC back failed: " + errnoText();
      result.reset();
    }
  }
  if (fence >= 0) close(fence);
  drmModeAtomicFree(req);
  if (fb) drmModeRmFB(fd, fb);
  drmModeDestroyDumbBuffer(fd, handle);
  if (!result) return Failure{error};
  return *result;
}

}  // namespace diminish::test
