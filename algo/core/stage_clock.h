// Per-stage timings of a frame path (the `times` / `stage_ms` that the benches print).
#pragma once

#include <chrono>

namespace diminish {

// Milliseconds from `mark` to now; `mark` moves to now, so consecutive calls time consecutive stages.
inline double msSince(std::chrono::steady_clock::time_point& mark) {
  const auto now = std::chrono::steady_clock::now();
  const double ms = std::chrono::duration<double, std::milli>(now - mark).count();
  mark = now;
  return ms;
}

}  // namespace diminish
