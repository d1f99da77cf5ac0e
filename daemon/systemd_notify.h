// systemd integration, all optional: sd_notify (READY=1, STATUS=, WATCHDOG=1, STOPPING=1) when
// NOTIFY_SOCKET is set, the watchdog interval, and a listening socket passed by socket
// activation. Without libsystemd in the build, each is a no-op.
#pragma once

#include <cstdint>
#include <string>

namespace diminish::daemon {

void notifySystemd(const std::string& message);  // "READY=1\nSTATUS=idle"
// Half the watchdog interval systemd asks for, in milliseconds; 0 when there is no watchdog.
int watchdogPeriodMs();
// The first socket systemd passed (socket activation); -1 when none.
int activatedSocket();

}  // namespace diminish::daemon
