#pragma once
// Process-wide malloc settings for the frame loop and relocalization, set once at start-up by each
// program's main() before any thread exists.
//
// Why: OpenCV allocates its working images (a SIFT pyramid: ~30 buffers of 0.3-1.2 MB at 640x480)
// on every call and frees them after. glibc serves blocks that large with a fresh mmap and returns
// them with munmap, so every relocalization faulted its pyramid's pages in anew: SIFT took 109 ms
// inside the daemon and the tools against 40 ms with the pages kept (bench reloc, templeRing,
// docs/diminish.md). A fixed mmap threshold and a high trim threshold keep freed blocks in the
// heap for the next call; memory is held at its high-water mark instead of going back and forth.
// Every thread shares the main arena (M_ARENA_MAX 1), so that returnFreedHeapToSystem() below
// reaches all free memory: a per-thread arena's free top is out of malloc_trim's reach, and the
// soak's RSS stepped up by what a capture or a relocalization had left there (docs/reliability.md).
#include <cstddef>

namespace diminish {

// Returns false if glibc refused a setting (the program runs on, only slower).
bool keepLargeAllocationsInHeap();

// Hands the heap's free pages back to the system (malloc_trim): for a long-running program after
// one-off work (building, saving or loading a model, writing a snapshot), never on the frame path.
// Why: with freed blocks kept, each such job leaves its peak in the heap, and how the threads'
// arenas fragment differs from job to job; in the 60-minute soak one capture raised the daemon's
// RSS by 9 MiB for good (docs/reliability.md). After a trim only the live memory stays resident;
// the next relocalization faults its pyramid in once and then reuses it as before.
// Returns true if some memory was returned.
bool returnFreedHeapToSystem();

// What the heap holds (glibc's mallinfo2, summed over every arena): bytes in live blocks (mmapped
// ones included) and bytes free inside the arenas (resident or already handed back by a trim).
// Why: RSS alone cannot tell a leak (live bytes grow) from freed memory that stays resident; the
// daemon's status reports both (docs/protocol.md) and the soak samples them.
// Not for the frame path: it walks every arena's bins under their locks.
struct HeapUsage {
  size_t in_use_bytes = 0;
  size_t free_bytes = 0;
};
HeapUsage heapUsage();

// This process's resident set (/proc/self/statm), 0 when it cannot be read.
size_t residentBytes();

}  // namespace diminish
