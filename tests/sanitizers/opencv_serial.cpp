// Linked into the ThreadSanitizer build's programs only (CMakeLists.txt, DIMINISH_SANITIZE=thread).
// OpenCV runs its parallel loops on TBB's worker threads, and TBB is not built with TSan: the join
// at the end of a loop is invisible to it, so whatever a worker wrote (ORB's keypoints, a Mat it
// allocated) looks raced when the caller frees it. Here OpenCV runs those loops on the calling
// thread instead; the program's own threads (engine, loader, worker) stay concurrent and checked.
#include <opencv2/core/utility.hpp>

namespace {
const struct OpenCvLoopsOnTheCallingThread {
  OpenCvLoopsOnTheCallingThread() { cv::setNumThreads(0); }
} serial;
}  // namespace
