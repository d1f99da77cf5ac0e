// What a KMS output draws: each frame letterboxed (centred, aspect kept, black around) with GLES
// into an EGL window surface on the output's GBM surface, on the GPU context's display. No EGL or
// GL type here.
#pragma once

#include <memory>

#include <opencv2/core.hpp>

#include "algo/core/result.h"
#include "hal/gpu/gpu_context.h"

namespace diminish::hal {

class KmsDrawing {
 public:
  // An EGL window surface on `native_window` (a gbm_surface*) of width x height, and the shader
  // program and texture. Releases `gpu` from this thread: each frame makes it current with the
  // window surface on whichever thread draws, and puts back what was current there before.
  static Result<std::unique_ptr<KmsDrawing>> create(GpuContext& gpu, void* native_window, int width, int height);
  ~KmsDrawing();  // the GL objects, then the EGL surface
  KmsDrawing(const KmsDrawing&) = delete;
  KmsDrawing& operator=(const KmsDrawing&) = delete;

  // Draws `image` (CV_8UC3 BGR or CV_8UC1) and swaps it into the window surface (eglSwapBuffers).
  Result<void> drawAndSwap(const cv::Mat& image);

  struct Impl;

 private:
  explicit KmsDrawing(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace diminish::hal
