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
  uint64_t gl_driver = 0;     // of all_threads, those made inside the GL driver (while classifying)
};

// From the last resetAllocationCounts() (or the start of the process).
AllocationCounts allocationCounts();
void resetAllocationCounts();

// While classifying, each allocation's call stack is taken and the allocation counted as the GL
// driver's when a frame of it lies in the driver's libraries (Mesa's *_dri.so, libgallium,
// libglapi, libEGL_mesa): what the driver does inside a draw call is the driver's, not the frame
// path's, and differs from one GPU's driver to the next. Slower (a backtrace per allocation).
void startClassifyingDriverAllocations();
void stopClassifyingDriverAllocations();

// While recording, the return addresses of up to `capacity` allocations, made on any thread,
// are kept (no allocation of its own), for saying where an allocation came from. A stack being
// written when recording stops may print incomplete; stop when the other threads are idle.
void startRecordingAllocationSites(size_t capacity);
// Stops recording; prints the call stacks of the recorded allocations (symbolised by
// backtrace_symbols_fd, to stderr) and returns how many were recorded.
size_t stopRecordingAndPrintAllocationSites();

}  // namespace diminish::test
