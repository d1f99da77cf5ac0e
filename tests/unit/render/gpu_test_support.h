// The one GPU context of a test process. Without any working EGL display the test exits 77,
// which CTest reports as SKIP (SKIP_RETURN_CODE), never as a pass.
#pragma once

#include <cstdio>
#include <cstdlib>

#include "hal/gpu/gpu_context.h"

namespace diminish::test {

inline hal::GpuContext& gpuContext() {
  static Result<std::unique_ptr<hal::GpuContext>> created = hal::GpuContext::create();
  if (!created) {
    std::fprintf(stderr, "SKIP: %s\n", created.error().c_str());
    std::exit(77);
  }
  return **created;
}

}  // namespace diminish::test
