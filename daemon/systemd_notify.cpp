#include "daemon/systemd_notify.h"

#include "generated/diminishd_build.h"
#if DIMINISHD_HAVE_SYSTEMD
#include <systemd/sd-daemon.h>
#endif

namespace diminish::daemon {

void notifySystemd(const std::string& message) {
#if DIMINISHD_HAVE_SYSTEMD
  sd_notify(0, message.c_str());
#endif
}

int watchdogPeriodMs() {
#if DIMINISHD_HAVE_SYSTEMD
  uint64_t usec = 0;
  if (sd_watchdog_enabled(0, &usec) > 0 && usec > 0) return int(usec / 2000);
#endif
  return 0;
}

int activatedSocket() {
#if DIMINISHD_HAVE_SYSTEMD
  if (sd_listen_fds(1) >= 1 && sd_is_socket_unix(SD_LISTEN_FDS_START, SOCK_STREAM, 1, nullptr, 0) > 0)
    return SD_LISTEN_FDS_START;
#endif
  return -1;
}

}  // namespace diminish::daemon
