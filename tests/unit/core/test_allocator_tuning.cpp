// keepLargeAllocationsInHeap(): a working image of several MB, freed and allocated again (as
// OpenCV does per call), stays in the heap instead of a fresh mmap each time (glibc's default
// for blocks over 128 KiB), and freeing it does not hand the pages back.
#include <cstdlib>
#include <cstring>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <malloc.h>

#include "algo/core/allocator_tuning.h"

using namespace diminish;

// Under AddressSanitizer or ThreadSanitizer malloc is the sanitizer's, which has no mallopt:
// glibc's heap is what this checks, so those builds skip it (and say so).
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define DIMINISH_SANITIZER_MALLOC 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define DIMINISH_SANITIZER_MALLOC 1
#endif
#endif

TEST(AllocatorTuning, LargeBlocksComeFromTheHeapAndStayThere) {
#ifdef DIMINISH_SANITIZER_MALLOC
  GTEST_SKIP() << "a sanitizer's allocator replaces glibc's heap (no mallopt)";
#endif
  ASSERT_TRUE(keepLargeAllocationsInHeap());
  constexpr size_t kBlock = 16u << 20;  // a 1280x720 float pyramid level is ~3.7 MB; over the default threshold
  const struct mallinfo2 before = mallinfo2();
  char* volatile block = static_cast<char*>(std::malloc(kBlock));
  ASSERT_NE(block, nullptr);
  std::memset(block, 1, kBlock);
  const struct mallinfo2 held = mallinfo2();
  EXPECT_EQ(held.hblks, before.hblks) << "the block was mmapped on its own";
  std::free(block);
  const struct mallinfo2 after = mallinfo2();
  // Freed into the heap and kept: the main arena did not shrink back below the block.
  EXPECT_GE(after.arena, kBlock) << "the heap was trimmed";
  EXPECT_GE(after.fordblks, kBlock);
}

// returnFreedHeapToSystem(): a block freed into the heap stays resident (the setting above) until
// the trim, which hands its pages back; what the daemon's worker does after a save or a load.
TEST(AllocatorTuning, TheTrimHandsFreedHeapPagesBack) {
#ifdef DIMINISH_SANITIZER_MALLOC
  GTEST_SKIP() << "a sanitizer's allocator replaces glibc's heap (no malloc_trim)";
#endif
  ASSERT_TRUE(keepLargeAllocationsInHeap());
  constexpr size_t kBlock = 24u << 20;  // under the 32 MiB mmap threshold: from the heap
  char* volatile block = static_cast<char*>(std::malloc(kBlock));
  ASSERT_NE(block, nullptr);
  std::memset(block, 1, kBlock);  // touched: resident
  std::free(block);
  const size_t kept = residentBytes();
  returnFreedHeapToSystem();
  const size_t trimmed = residentBytes();
  ASSERT_GT(kept, trimmed);
  EXPECT_GE(kept - trimmed, kBlock / 2) << "the freed block's pages are still resident after the trim";
}

// heapUsage(): a live block counts as in use (whether the heap or an mmap holds it) and no longer
// once freed; the free bytes it leaves in the heap show as free. What the daemon's status reports.
TEST(AllocatorTuning, HeapUsageCountsLiveAndFreeBytes) {
#ifdef DIMINISH_SANITIZER_MALLOC
  GTEST_SKIP() << "a sanitizer's allocator replaces glibc's heap (mallinfo2 does not see it)";
#endif
  ASSERT_TRUE(keepLargeAllocationsInHeap());
  constexpr size_t kBlock = 8u << 20;
  const HeapUsage before = heapUsage();
  char* volatile block = static_cast<char*>(std::malloc(kBlock));
  ASSERT_NE(block, nullptr);
  std::memset(block, 1, kBlock);
  const HeapUsage held = heapUsage();
  EXPECT_GE(held.in_use_bytes, before.in_use_bytes + kBlock);
  std::free(block);
  const HeapUsage after = heapUsage();
  EXPECT_LT(after.in_use_bytes, held.in_use_bytes - kBlock / 2);
  EXPECT_GE(after.free_bytes, kBlock) << "the freed block is not counted free in the heap";
  EXPECT_GT(residentBytes(), kBlock);
}

// The same for memory another thread allocated and freed (the relocalization worker's SIFT pyramid,
// the capture's keyframes on the frame loop): glibc gives a thread its own arena, whose free top
// the trim never shrinks, and with the high trim threshold nor does free(); so the settings keep
// every thread in the main arena, where the trim reaches all of it. Without M_ARENA_MAX 1 this
// fails: the freed blocks stay resident in the thread's arena (the soak's RSS steps, reliability.md).
TEST(AllocatorTuning, TheTrimHandsBackWhatAnotherThreadFreed) {
#ifdef DIMINISH_SANITIZER_MALLOC
  GTEST_SKIP() << "a sanitizer's allocator replaces glibc's heap (no malloc_trim)";
#endif
  ASSERT_TRUE(keepLargeAllocationsInHeap());
  constexpr size_t kBlock = 1u << 20, kBlocks = 24;  // a pyramid's worth, in blocks under the mmap threshold
  std::thread worker([] {
    std::vector<char*> blocks;
    for (size_t i = 0; i < kBlocks; ++i) {
      blocks.push_back(static_cast<char*>(std::malloc(kBlock)));
      std::memset(blocks.back(), 1, kBlock);
    }
    for (char* b : blocks) std::free(b);
  });
  worker.join();
  const size_t kept = residentBytes();
  returnFreedHeapToSystem();
  const size_t trimmed = residentBytes();
  ASSERT_GE(kept, trimmed);
  EXPECT_GE(kept - trimmed, kBlock * kBlocks / 2) << "what the worker freed is still resident after the trim";
}
