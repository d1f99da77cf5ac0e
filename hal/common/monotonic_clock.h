// CLOCK_MONOTONIC in nanoseconds: the clock of kernel event timestamps (V4L2 buffers, GPIO edges),
// for dating what arrives without one.
#pragma once

#include <cstdint>
#include <ctime>

namespace diminish::hal {

inline int64_t monotonicNowNs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return int64_t(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

}  // namespace diminish::hal
