#include "algo/core/allocator_tuning.h"

#include <malloc.h>
#include <unistd.h>

#include <fstream>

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
  // One arena for every thread: a thread's own arena keeps its free top resident (malloc_trim
  // shrinks only the main arena's top, and free() only past the trim threshold above), so what a
  // worker freed could never be handed back. The frame path's few allocations a frame mostly come
  // from each thread's cache (tcache) without the arena's lock.
  const bool arena_ok = mallopt(M_ARENA_MAX, 1) == 1;
  return mmap_ok && trim_ok && arena_ok;
}

bool returnFreedHeapToSystem() {
  // 0: keep no padding at the top; glibc also releases whole free pages inside every arena.
  return malloc_trim(0) == 1;
}

HeapUsage heapUsage() {
  const struct mallinfo2 info = mallinfo2();
  HeapUsage usage;
  usage.in_use_bytes = info.uordblks + info.hblkhd;
  usage.free_bytes = info.fordblks;
  return usage;
}

size_t residentBytes() {
  std::ifstream statm("/proc/self/statm");
  size_t size_pages = 0, resident_pages = 0;
  if (!(statm >> size_pages >> resident_pages)) return 0;
  return resident_pages * static_cast<size_t>(sysconf(_SC_PAGESIZE));
}

}  // namespace diminish
