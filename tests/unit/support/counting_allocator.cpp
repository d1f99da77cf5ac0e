#include "tests/unit/support/counting_allocator.h"

#include <execinfo.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstdlib>

// glibc's own allocator, which these wrappers forward to.
extern "C" {
void* __libc_malloc(size_t);
void* __libc_calloc(size_t, size_t);
void* __libc_realloc(void*, size_t);
void* __libc_memalign(size_t, size_t);
void __libc_free(void*);
}

namespace diminish::test {
namespace {

std::atomic<uint64_t> g_all{0};
thread_local uint64_t t_mine = 0;
thread_local uint64_t t_base = 0;  // t_mine at the last reset, on the thread that reset

// Recording: fixed storage, so that recording allocates nothing.
constexpr int kDepth = 24;
constexpr size_t kMaxSites = 4096;
struct Site {
  void* frames[kDepth];
  int depth;
};
Site g_sites[kMaxSites];
size_t g_site_count = 0, g_site_capacity = 0;
thread_local bool t_recording = false, t_in_backtrace = false;

void count() {
  g_all.fetch_add(1, std::memory_order_relaxed);
  ++t_mine;
  if (t_recording && !t_in_backtrace && g_site_count < g_site_capacity) {
    t_in_backtrace = true;  // backtrace() may allocate the first time it runs
    Site& s = g_sites[g_site_count++];
    s.depth = backtrace(s.frames, kDepth);
    t_in_backtrace = false;
  }
}

}  // namespace

AllocationCounts allocationCounts() { return {g_all.load(), t_mine - t_base}; }

void resetAllocationCounts() {
  g_all.store(0);
  t_base = t_mine;
}

void startRecordingAllocationSites(size_t capacity) {
  void* warm[2];
  backtrace(warm, 2);  // loads libgcc's unwinder now, not inside a counted allocation
  g_site_count = 0;
  g_site_capacity = capacity < kMaxSites ? capacity : kMaxSites;
  t_recording = true;
}

size_t stopRecordingAndPrintAllocationSites() {
  t_recording = false;
  for (size_t i = 0; i < g_site_count; ++i) {
    std::fprintf(stderr, "--- allocation %zu:\n", i + 1);
    std::fflush(stderr);
    backtrace_symbols_fd(g_sites[i].frames, g_sites[i].depth, STDERR_FILENO);
  }
  return g_site_count;
}

}  // namespace diminish::test

extern "C" {

void* malloc(size_t size) {
  diminish::test::count();
  return __libc_malloc(size);
}
void* calloc(size_t n, size_t size) {
  diminish::test::count();
  return __libc_calloc(n, size);
}
void* realloc(void* p, size_t size) {
  diminish::test::count();
  return __libc_realloc(p, size);
}
void* memalign(size_t alignment, size_t size) {
  diminish::test::count();
  return __libc_memalign(alignment, size);
}
void* aligned_alloc(size_t alignment, size_t size) {
  diminish::test::count();
  return __libc_memalign(alignment, size);
}
int posix_memalign(void** out, size_t alignment, size_t size) {
  diminish::test::count();
  void* p = __libc_memalign(alignment, size);
  if (!p) return ENOMEM;
  *out = p;
  return 0;
}
void free(void* p) { __libc_free(p); }

}  // extern "C"
