// Heap allocations on the frame path in the steady state (issue 19 asks for none): the whole
// diminish loop (undistort, tracking by synthesis, the IBR render and its read-back, mask,
// composite, colour ratios in the background) on the real ViSP cube video, counted by a malloc
// that counts (tests/unit/support/counting_allocator.h) over 100 tracked frames after a warm-up.
// The frames go back and forth over 56..79 so that the camera keeps moving and tracking never
// stops. Allocations made inside the GL driver (llvmpipe's draw calls) are counted apart.
//
// Outside the driver the frame path allocates nothing (docs/performance.md lists each step that
// took it there). Run with ALLOC_SITES=1 for the call stacks of one frame's, on every thread.
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <optional>
#include <vector>

#include <gtest/gtest.h>

#include "algo/diminish/diminish_pipeline.h"
#include "algo/diminish/roi.h"
#include "config/option_mapping.h"
#include "config/settings.h"
#include "tests/unit/diminish/test_tracking_data.h"
#include "tests/unit/render/gpu_test_support.h"
#include "tests/unit/support/counting_allocator.h"

using namespace diminish;
using namespace diminish::test;

namespace {

constexpr int kCaptureEnd = 56;
// Over the 100 measured frames, all threads (the run is deterministic to a few): 178,249 at
// first; 40,420 after the LK shares and the LM refinement of our own; 25,097 with our EPnP +
// RANSAC (pnp_ransac.h) on the frame path; 20,201 with the stale-model check's box filters our own;
// 16,607 with the masks' square dilations and erosions our own (square_morphology.h); 12,998 with
// the Harris corners' 3x3 sums on kept buffers and their non-maximum test without a dilated copy;
// 12,233 with the ROI alpha's blur our own (BoxFilter::meanReplicate). From here the driver's
// (about 3,100) are counted apart: 9,201 outside it; 2,800 with Harris's Sobel products, the LK
// pyramid, the sub-pixel refinement and the undistortion's remap our own; 0 with LK our own.
constexpr uint64_t kMaxAllocations = 0;
constexpr uint64_t kMaxDriverAllocations = 5'000;

// 56, 57, ..., 79, 78, ..., 57, 56, 57, ...: the index of the n-th frame fed.
size_t pingPong(size_t n, size_t count) {
  const size_t period = 2 * (count - 1);
  const size_t p = n % period;
  return p < count ? p : period - p;
}

}  // namespace

TEST(FramePath, AllocationsOverAHundredTrackedFramesStayWithinTheirBound) {
  const CubeVideo video = loadCubeVideo();
  if (!video.why_not.empty()) GTEST_SKIP() << video.why_not;
  if (const Result<void> current = gpuContext().makeCurrent(); !current) GTEST_SKIP() << current.error();
  const auto model = std::make_shared<const TexturedModel>(captureCubeFrames(video, kCaptureEnd));
  std::vector<cv::Mat> frames(video.frames.begin() + kCaptureEnd, video.frames.end());
  ASSERT_GT(frames.size(), 10u);

  // The configuration the daemon runs with: the defaults.
  const Settings settings = loadSettings("");
  DiminishPipeline pipeline(model, video.intrinsics, diminishOptionsFrom(settings), renderSettingsFrom(settings.render));
  cv::Mat output;
  size_t fed = 0;
  const auto feed = [&] {
    ImageFrame f;
    f.image = frames[pingPong(fed, frames.size())];
    f.sequence = fed;
    f.timestamp_ns = int64_t(fed) * kFrameIntervalNs;
    ++fed;
    return pipeline.process(f, output);
  };
  // Warm-up: relocalize, place the ROI where the cube stands, two passes over the frames (the
  // buffers reach their sizes, the photometric worker and the texture cache settle). The
  // relocalization runs on a worker (background_relocalization) and is waited for, as a camera's
  // next frame would be, rather than racing through the frames while it runs.
  // An image region beside it (an ellipse drawn on the picture) takes the region's raster path too.
  std::optional<Roi> roi, region;
  while (fed < 4 * frames.size() && !roi) {
    const DiminishFrameResult r = feed();
    pipeline.waitRelocalization();
    if (r.pose) roi = pipeline.placeRoi({192, 150}, 35, 90);
    if (r.pose) region = pipeline.placeRegion(ellipseOutline({110, 120}, {30, 24}, 20));
  }
  ASSERT_TRUE(roi) << "no pose, so no ROI, in the warm-up";
  ASSERT_TRUE(region) << "no image region in the warm-up";
  pipeline.setRois({*roi, *region});
  for (size_t i = 0; i < 2 * frames.size(); ++i) feed();

  constexpr size_t kMeasured = 100;
  size_t tracked = 0, diminished = 0;
  uint64_t all_threads = 0, this_thread = 0, in_driver = 0, worst_frame = 0;
  startClassifyingDriverAllocations();
  for (size_t i = 0; i < kMeasured; ++i) {
    resetAllocationCounts();
    const DiminishFrameResult r = feed();
    const AllocationCounts counts = allocationCounts();
    all_threads += counts.all_threads;
    this_thread += counts.this_thread;
    in_driver += counts.gl_driver;
    worst_frame = std::max(worst_frame, counts.all_threads - counts.gl_driver);
    if (r.pose && !r.relocalized) ++tracked;
    if (r.diminished) ++diminished;
  }
  stopClassifyingDriverAllocations();
  const uint64_t ours = all_threads - in_driver;
  std::printf("frame path: %llu allocations over %zu frames outside the GL driver (at most %llu in one frame), "
              "%llu inside it; %llu in all on the calling thread; %zu tracked, %zu diminished\n",
              (unsigned long long)ours, kMeasured, (unsigned long long)worst_frame, (unsigned long long)in_driver,
              (unsigned long long)this_thread, tracked, diminished);
  // Steady state: every measured frame tracked (none relocalized) and diminished.
  EXPECT_EQ(tracked, kMeasured);
  EXPECT_EQ(diminished, kMeasured);
  EXPECT_LE(ours, kMaxAllocations);
  // The driver's are llvmpipe's (its draw module's per-draw vertex storage, about 30 a frame), not
  // the frame path's to remove; bounded so that a change in how the renderer calls GL that makes
  // the driver allocate far more is seen.
  EXPECT_LE(in_driver, kMaxDriverAllocations);
  if (ours > kMaxAllocations || std::getenv("ALLOC_SITES")) {
    // Where they come from: the call stacks of the first few on this thread, in one more frame.
    startRecordingAllocationSites(std::getenv("ALLOC_SITES") ? 4096 : 12);
    feed();
    stopRecordingAndPrintAllocationSites();
  }
}
