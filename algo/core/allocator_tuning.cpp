#include "algo/core/allocator_tuning.h"

#include <malloc.h>

namespace diminish {

bool keepLargeAllocationsInHeap() {
  // 32 MiB: glibc's largest mmap threshold on 64-bit, above any one working image at 1280x720
  // (a float image of it is 3.7 MB). Setting it also stops glibc adjusting it on its own.
  constexpr int kMmapThreshold = 32 << 20;
  // The heap's free top is returned to the system only past 256 MiB: the transient peak of a
  // relocalization is well under that, so it is reused rather than unmapped and faulted in again.
  constexpr int kTrimThreshold = 256 << 20;
  const bool mmap_ok = mallopt(M_MMAP_THRESHOLD, kMmapThreshold) == 1;
  const bool trim_ok = mallopt(M_TRIM_THRESHOLD, kTrimThreshold) == 1;
  return mmap_ok && trim_ok;
}

bool returnFreedHeapToSystem() {
  // 0: keep no padding at the top; glibc also releases whole free pages inside every arena.
  return malloc_trim(0) == 1;
}

}  // namespace diminish
