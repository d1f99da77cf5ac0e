// Legacy modesetting: the route (connector, CRTC, mode) is chosen on a probe fd per card; the
// GPU context then opens the chosen card, and this sets the mode and restores the CRTC on its fd.
#include "hal/output/kms/kms_device.h"

#include <fcntl.h>
#include <unistd.h>
#include <xf86drm.h>
#include <xf86drmMode.h>

#include <algorithm>
#include <cerrno>
#include <filesystem>
#include <vector>

#include "hal/common/errno_text.h"

namespace diminish::hal {

// What a probe of one card chose, and what the CRTC showed before we took it.
struct KmsDevice::Impl {
  std::string card;
  uint32_t connector_id = 0, crtc_id = 0;
  std::string connector_name;
  drmModeModeInfo mode{};
  int fd = -1;
  drmModeCrtc* saved_crtc = nullptr;
};

namespace {

std::string connectorName(const drmModeConnector* c) {
  const char* type = drmModeGetConnectorTypeName(c->connector_type);
  return std::string(type ? type : "Unknown") + "-" + std::to_string(c->connector_type_id);
}

std::string cardPath(const std::string& card) { return card.rfind("/dev/", 0) == 0 ? card : "/dev/dri/" + card; }

std::vector<std::string> cardPaths() {
  std::vector<std::string> cards;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator("/dev/dri", ec))
    if (entry.path().filename().string().rfind("card", 0) == 0) cards.push_back(entry.path().string());
  std::sort(cards.begin(), cards.end());
  return cards;
}

// Finds a CRTC the connector can drive: the one it drives now, else the first its encoders allow.
uint32_t crtcFor(int fd, const drmModeRes* res, const drmModeConnector* connector) {
  if (connector->encoder_id)
    if (drmModeEncoder* e = drmModeGetEncoder(fd, connector->encoder_id)) {
      const uint32_t crtc = e->crtc_id;
      drmModeFreeEncoder(e);
      if (crtc) return crtc;
    }
  for (int i = 0; i < connector->count_encoders; ++i) {
    drmModeEncoder* e = drmModeGetEncoder(fd, connector->encoders[i]);
    if (!e) continue;
    const uint32_t possible = e->possible_crtcs;
    drmModeFreeEncoder(e);
    for (int c = 0; c < res->count_crtcs; ++c)
      if (possible & (1u << c)) return res->crtcs[c];
  }
  return 0;
}

// Picks connector, CRTC and mode on one card. False with `why` (what the card offers instead).
bool probeCard(const std::string& path, const KmsSinkOptions& options, KmsDevice::Impl& route, std::string& why) {
  const int fd = open(path.c_str(), O_RDWR | O_CLOEXEC);
  if (fd < 0) {
    why = "cannot open " + path + ": " + errnoText();
    return false;
  }
  drmModeRes* res = drmModeGetResources(fd);
  if (!res) {
    why = path + " has no modesetting resources (not a display controller)";
    close(fd);
    return false;
  }
  std::string seen;
  bool found = false;
  for (int i = 0; i < res->count_connectors && !found; ++i) {
    drmModeConnector* c = drmModeGetConnector(fd, res->connectors[i]);
    if (!c) continue;
    const std::string name = connectorName(c);
    const bool connected = c->connection == DRM_MODE_CONNECTED && c->count_modes > 0;
    seen += (seen.empty() ? "" : ", ") + name + (connected ? " (connected)" : " (not connected)");
    if ((options.connector.empty() && connected) || name == options.connector) {
      if (!connected) {
        why = path + ": connector " + name + " has no display connected";
      } else {
        const drmModeModeInfo* chosen = nullptr;
        std::string modes;
        for (int m = 0; m < c->count_modes; ++m) {
          const drmModeModeInfo& mode = c->modes[m];
          const std::string size = std::to_string(mode.hdisplay) + "x" + std::to_string(mode.vdisplay);
          if ((" " + modes + " ").find(" " + size + " ") == std::string::npos) modes += (modes.empty() ? "" : " ") + size;
          const bool size_ok = options.width == 0 || (mode.hdisplay == options.width && mode.vdisplay == options.height);
          if (!size_ok) continue;
          // Preferred first; for a requested size, the first (highest-rate) mode of that size.
          if (!chosen || (options.width == 0 && (mode.type & DRM_MODE_TYPE_PREFERRED) && !(chosen->type & DRM_MODE_TYPE_PREFERRED)))
            chosen = &mode;
        }
        if (!chosen) {
          why = path + ": connector " + name + " offers no " + std::to_string(options.width) + "x" +
                std::to_string(options.height) + " mode (it offers " + modes + ")";
        } else if (const uint32_t crtc = crtcFor(fd, res, c); !crtc) {
          why = path + ": no CRTC can drive connector " + name;
        } else {
          route.card = path;
          route.connector_id = c->connector_id;
          route.crtc_id = crtc;
          route.connector_name = name;
          route.mode = *chosen;
          found = true;
        }
      }
      drmModeFreeConnector(c);
      if (!found) break;
      continue;
    }
    drmModeFreeConnector(c);
  }
  drmModeFreeResources(res);
  close(fd);
  if (!found && why.empty())
    why = path + ": " + (options.connector.empty() ? "no connected connector" : "no connector " + options.connector) +
          " (connectors: " + (seen.empty() ? "none" : seen) + ")";
  return found;
}

}  // namespace

Result<std::unique_ptr<KmsDevice>> KmsDevice::choose(const KmsSinkOptions& options) {
  const std::vector<std::string> cards = options.card.empty() ? cardPaths() : std::vector{cardPath(options.card)};
  if (cards.empty()) return Failure{"KMS output: no DRM card under /dev/dri (no display driver loaded?)"};
  std::string tried;
  auto impl = std::make_unique<Impl>();
  for (const std::string& card : cards) {
    std::string why;
    if (probeCard(card, options, *impl, why)) return std::unique_ptr<KmsDevice>(new KmsDevice(std::move(impl)));
    tried += (tried.empty() ? "" : "; ") + why;
  }
  return Failure{"KMS output: " + tried};
}

KmsDevice::KmsDevice(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

KmsDevice::~KmsDevice() { restoreCrtc(); }

Result<void> KmsDevice::takeOver(int fd) {
  impl_->fd = fd;
  if (!drmIsMaster(fd) && drmSetMaster(fd) != 0)
    return Failure{"KMS output: cannot become DRM master on " + impl_->card + " (" + errnoText() +
                   "): another program holds the display (a desktop session, a display manager, Xorg/Wayland, or "
                   "another diminish). Stop it, or run on a virtual terminal where nothing else draws"};
  impl_->saved_crtc = drmModeGetCrtc(fd, impl_->crtc_id);
  return {};
}

Result<void> KmsDevice::setMode(uint32_t framebuffer) {
  if (drmModeSetCrtc(impl_->fd, impl_->crtc_id, framebuffer, 0, 0, &impl_->connector_id, 1, &impl_->mode) != 0) {
    const int e = errno;
    return Failure{"KMS output: setting mode " + std::string(impl_->mode.name) + " on " + impl_->connector_name +
                   " failed: " + errnoText(e) + (e == EACCES || e == EPERM ? " (DRM master lost to another program?)" : "")};
  }
  return {};
}

void KmsDevice::restoreCrtc() {
  drmModeCrtc* saved = impl_->saved_crtc;
  if (!saved) return;
  drmModeSetCrtc(impl_->fd, saved->crtc_id, saved->buffer_id, saved->x, saved->y, &impl_->connector_id, 1,
                 saved->mode_valid ? &saved->mode : nullptr);
  drmModeFreeCrtc(saved);
  impl_->saved_crtc = nullptr;
}

int KmsDevice::fd() const { return impl_->fd; }
const std::string& KmsDevice::card() const { return impl_->card; }
const std::string& KmsDevice::connectorName() const { return impl_->connector_name; }
uint32_t KmsDevice::connectorId() const { return impl_->connector_id; }
uint32_t KmsDevice::crtcId() const { return impl_->crtc_id; }
int KmsDevice::width() const { return impl_->mode.hdisplay; }
int KmsDevice::height() const { return impl_->mode.vdisplay; }

std::string KmsDevice::describe() const {
  return "kms:" + std::filesystem::path(impl_->card).filename().string() + "/" + impl_->connector_name + " " +
         std::to_string(width()) + "x" + std::to_string(height()) + "@" + std::to_string(impl_->mode.vrefresh);
}

}  // namespace diminish::hal
