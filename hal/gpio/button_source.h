// Buttons (and a status LED) as the daemon sees them: named press events delivered through a
// file descriptor its event loop polls, never by polling the lines. Backends: gpiod (libgpiod 1.6,
// or v2 when the build finds it) and a scripted source for tests. No libgpiod type appears here.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "algo/core/result.h"

namespace diminish::hal {

enum class PressKind { Short, Long };

struct ButtonEvent {
  std::string button;        // the name given in config ("a", "b", ...)
  PressKind kind = PressKind::Short;
  int64_t pressed_at_ns = 0;  // kernel timestamp of the (debounced) press edge, CLOCK_MONOTONIC
  int64_t duration_ns = 0;    // how long it was held
};

class ButtonSource {
 public:
  virtual ~ButtonSource() = default;
  // Readable (POLLIN) when events or timers are pending; call readEvents() then.
  virtual int fd() const = 0;
  // Appends every completed press to `events` (clears nothing). A failure on a device error, saying
  // what; the source stays usable where it can, and events read before the error are appended.
  virtual Result<void> readEvents(std::vector<ButtonEvent>& events) = 0;
  // The optional status LED; a no-op when none is configured. A failure when the line cannot be set.
  virtual Result<void> setIndicator(bool on) = 0;
};

}  // namespace diminish::hal
