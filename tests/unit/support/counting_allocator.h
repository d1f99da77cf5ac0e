// Counts every heap allocation of the process (malloc, calloc, realloc, the aligned ones, and so
// operator new, which goes through malloc), for the tests that the frame path allocates nothing.
// Linking counting_allocator.cpp into a test executable replaces glibc's malloc family for the
// whole process (OpenCV's, Mesa's and the C++ runtime's allocations included) with counting
// wrappers around glibc's own. Not for sanitizer builds, which replace malloc themselves.
#pragma once

#include <cstddef>
#include <cstdint>

namespace diminish::test {

struct AllocationCounts {
  uint64_t all_threads = 0;   // every allocation in the process
  uint64_t this_thread = 0;   // those made on the thread that asks
};

// From the last resetAllocationCounts() (or the start of the process).
AllocationCounts allocationCounts();
void resetAllocationCounts();

// While recording, the return addresses of up to `capacity` allocations made on this thread
// are kept (no allocation of its own), for saying where an allocation came from.
void startRecordingAllocationSites(size_t capacity);
// Stops recording; prints the call stacks of the recorded allocations (symbolised by
// backtrace_symbols_fd, to stderr) and returns how many were recorded.
size_t stopRecordingAndPrintAllocationSites();

}  // namespace diminish::test
