#include "tests/unit/support/counting_allocator.h"

#include <execinfo.h>
#include <link.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>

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
  pid_t thread;
};
Site g_sites[kMaxSites];
std::atomic<size_t> g_site_count{0};
size_t g_site_capacity = 0;
std::atomic<bool> g_recording{false};  // on every thread, as the counting is
thread_local bool t_in_backtrace = false;

// The GL driver's code: the executable segments of its libraries, found when classifying starts.
constexpr int kMaxDriverRanges = 32;
struct AddressRange {
  uintptr_t begin, end;
};
AddressRange g_driver_ranges[kMaxDriverRanges];
int g_driver_range_count = 0;
std::atomic<bool> g_classifying{false};
std::atomic<uint64_t> g_driver{0};

bool isDriverLibrary(const char* name) {
  for (const char* part : {"_dri.so", "libgallium", "libglapi", "libEGL_mesa"})
    if (std::strstr(name, part)) return true;
  return false;
}

int addDriverRanges(dl_phdr_info* info, size_t, void*) {
  if (!info->dlpi_name || !isDriverLibrary(info->dlpi_name)) return 0;
  for (int i = 0; i < info->dlpi_phnum && g_driver_range_count < kMaxDriverRanges; ++i) {
    const ElfW(Phdr)& segment = info->dlpi_phdr[i];
    if (segment.p_type != PT_LOAD || !(segment.p_flags & PF_X)) continue;
    const uintptr_t begin = info->dlpi_addr + segment.p_vaddr;
    g_driver_ranges[g_driver_range_count++] = {begin, begin + segment.p_memsz};
  }
  return 0;
}

bool madeInTheDriver() {
  void* frames[kDepth];
  const int depth = backtrace(frames, kDepth);
  for (int f = 0; f < depth; ++f) {
    const auto address = reinterpret_cast<uintptr_t>(frames[f]);
    for (int r = 0; r < g_driver_range_count; ++r)
      if (address >= g_driver_ranges[r].begin && address < g_driver_ranges[r].end) return true;
  }
  return false;
}

void count() {
  g_all.fetch_add(1, std::memory_order_relaxed);
  ++t_mine;
  if (g_classifying.load(std::memory_order_relaxed) && !t_in_backtrace) {
    t_in_backtrace = true;
    if (madeInTheDriver()) g_driver.fetch_add(1, std::memory_order_relaxed);
    t_in_backtrace = false;
  }
  if (g_recording.load(std::memory_order_relaxed) && !t_in_backtrace) {
    const size_t slot = g_site_count.fetch_add(1);
    if (slot >= g_site_capacity) return;
    t_in_backtrace = true;  // backtrace() may allocate the first time it runs on a thread
    Site& s = g_sites[slot];
    s.depth = backtrace(s.frames, kDepth);
    s.thread = gettid();
    t_in_backtrace = false;
  }
}

}  // namespace

AllocationCounts allocationCounts() { return {g_all.load(), t_mine - t_base, g_driver.load()}; }

void resetAllocationCounts() {
  g_all.store(0);
  g_driver.store(0);
  t_base = t_mine;
}

void startClassifyingDriverAllocations() {
  void* warm[2];
  backtrace(warm, 2);  // loads libgcc's unwinder now, not inside a counted allocation
  g_driver_range_count = 0;
  dl_iterate_phdr(addDriverRanges, nullptr);
  g_classifying = true;
}

void stopClassifyingDriverAllocations() { g_classifying = false; }

void startRecordingAllocationSites(size_t capacity) {
  void* warm[2];
  backtrace(warm, 2);  // loads libgcc's unwinder now, not inside a counted allocation
  g_site_count = 0;
  g_site_capacity = capacity < kMaxSites ? capacity : kMaxSites;
  g_recording = true;
}

size_t stopRecordingAndPrintAllocationSites() {
  g_recording = false;
  const size_t recorded = std::min(g_site_count.load(), g_site_capacity);
  for (size_t i = 0; i < recorded; ++i) {
    std::fprintf(stderr, "--- allocation %zu (thread %d):\n", i + 1, int(g_sites[i].thread));
    std::fflush(stderr);
    backtrace_symbols_fd(g_sites[i].frames, g_sites[i].depth, STDERR_FILENO);
  }
  return recorded;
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
