// An OpenGL ES 3 context through EGL, without a window system: GBM on a DRM node (a board with a
// display, whose kiosk scan-out can then share this display and context), an EGL device
// (EGL_EXT_platform_device), or Mesa's surfaceless platform (headless, llvmpipe in CI).
// EGL types stay inside gpu_context.cpp; users render into their own framebuffer objects.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "algo/core/result.h"

namespace diminish::hal {

enum class GpuPlatform { Auto, Gbm, Device, Surfaceless };

// "auto", "gbm", "device", "surfaceless" (the names the [gpu] settings use).
std::string_view gpuPlatformName(GpuPlatform platform);
std::optional<GpuPlatform> gpuPlatformFromName(std::string_view name);

struct GpuContextOptions {
  // Auto tries GBM, then EGL devices, then surfaceless, and takes the first that gives a context.
  GpuPlatform platform = GpuPlatform::Auto;
  // GBM only: the DRM node to open; empty = the first /dev/dri/renderD*, then /dev/dri/card*.
  std::string drm_node;
};

struct GpuContextInfo {
  GpuPlatform platform = GpuPlatform::Auto;  // the platform that gave the context
  std::string device;                        // DRM node, EGL device description, or "surfaceless"
  std::string egl_version, egl_vendor;
  std::string gl_vendor, gl_renderer, gl_version;  // glGetString
  int gles_major = 0, gles_minor = 0;               // parsed from gl_version
  std::vector<std::string> gl_extensions;
};

// One EGL display + OpenGL ES (>= 3.0) context. It is current on the thread that created it and
// on no other: GL state belongs to one thread. To hand it over, release() on the owning thread,
// then makeCurrent() on the new one. Creating another context makes that one current instead;
// makeCurrent() on the owning thread makes this one current again.
class GpuContext {
 public:
  // A failure names every platform tried and why it failed.
  static Result<std::unique_ptr<GpuContext>> create(const GpuContextOptions& options = {});

  ~GpuContext();
  GpuContext(const GpuContext&) = delete;
  GpuContext& operator=(const GpuContext&) = delete;

  const GpuContextInfo& info() const;
  bool hasGlExtension(std::string_view name) const;
  bool hasEglExtension(std::string_view name) const;  // display or client extension

  // Makes the context current on the calling thread. False (with `why`) when another thread
  // still holds it or EGL refuses.
  Result<void> makeCurrent();
  // Releases it from the calling thread (no-op when this thread does not hold it).
  void release();
  bool isCurrentOnThisThread() const;

  // For other hal/ code (the kiosk scan-out) that creates surfaces on the same display:
  // EGLDisplay, EGLContext, EGLConfig as opaque pointers, and on GBM the DRM file descriptor and
  // the gbm_device* (-1 / null elsewhere).
  void* eglDisplay() const;
  void* eglContext() const;
  void* eglConfig() const;
  int drmFd() const;
  void* gbmDevice() const;

  struct Impl;

 private:
  explicit GpuContext(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace diminish::hal
