#include "hal/gpu/gpu_context.h"

#include <EGL/egl.h>
#include <EGL/eglext.h>
#include <GLES3/gl3.h>
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <mutex>
#include <sstream>
#include <thread>

#include "generated/build_config.h"

#if DIMINISH_HAVE_KMS
#include <gbm.h>
#endif

namespace diminish::hal {

std::string_view gpuPlatformName(GpuPlatform platform) {
  switch (platform) {
    case GpuPlatform::Auto: return "auto";
    case GpuPlatform::Gbm: return "gbm";
    case GpuPlatform::Device: return "device";
    case GpuPlatform::Surfaceless: return "surfaceless";
  }
  return "?";
}

std::optional<GpuPlatform> gpuPlatformFromName(std::string_view name) {
  for (GpuPlatform p : {GpuPlatform::Auto, GpuPlatform::Gbm, GpuPlatform::Device, GpuPlatform::Surfaceless})
    if (gpuPlatformName(p) == name) return p;
  return std::nullopt;
}

namespace {

const char* eglErrorName(EGLint error) {
  switch (error) {
    case EGL_SUCCESS: return "EGL_SUCCESS";
    case EGL_NOT_INITIALIZED: return "EGL_NOT_INITIALIZED";
    case EGL_BAD_ACCESS: return "EGL_BAD_ACCESS";
    case EGL_BAD_ALLOC: return "EGL_BAD_ALLOC";
    case EGL_BAD_ATTRIBUTE: return "EGL_BAD_ATTRIBUTE";
    case EGL_BAD_CONFIG: return "EGL_BAD_CONFIG";
    case EGL_BAD_CONTEXT: return "EGL_BAD_CONTEXT";
    case EGL_BAD_CURRENT_SURFACE: return "EGL_BAD_CURRENT_SURFACE";
    case EGL_BAD_DISPLAY: return "EGL_BAD_DISPLAY";
    case EGL_BAD_MATCH: return "EGL_BAD_MATCH";
    case EGL_BAD_NATIVE_PIXMAP: return "EGL_BAD_NATIVE_PIXMAP";
    case EGL_BAD_NATIVE_WINDOW: return "EGL_BAD_NATIVE_WINDOW";
    case EGL_BAD_PARAMETER: return "EGL_BAD_PARAMETER";
    case EGL_BAD_SURFACE: return "EGL_BAD_SURFACE";
    case EGL_CONTEXT_LOST: return "EGL_CONTEXT_LOST";
    default: return "unknown EGL error";
  }
}

std::string eglFailure(const char* call) { return std::string(call) + " failed (" + eglErrorName(eglGetError()) + ")"; }

bool hasWord(const char* list, std::string_view word) {
  if (!list) return false;
  std::string_view all(list);
  size_t pos = 0;
  while ((pos = all.find(word, pos)) != std::string_view::npos) {
    const bool starts = pos == 0 || all[pos - 1] == ' ';
    const bool ends = pos + word.size() == all.size() || all[pos + word.size()] == ' ';
    if (starts && ends) return true;
    pos += word.size();
  }
  return false;
}

// EGL displays are per process and eglTerminate ends them for every user: count our users so
// that two contexts on one display (a test, a tool with a worker) do not pull it from each other.
std::mutex display_users_mutex;
std::map<EGLDisplay, int> display_users;

bool acquireDisplay(EGLDisplay display, std::string& why) {
  std::lock_guard lock(display_users_mutex);
  int& users = display_users[display];
  if (users == 0) {
    EGLint major = 0, minor = 0;
    if (!eglInitialize(display, &major, &minor)) {
      why = eglFailure("eglInitialize");
      display_users.erase(display);
      return false;
    }
  }
  ++users;
  return true;
}

void releaseDisplay(EGLDisplay display) {
  std::lock_guard lock(display_users_mutex);
  auto it = display_users.find(display);
  if (it == display_users.end()) return;
  if (--it->second == 0) {
    eglTerminate(display);
    display_users.erase(it);
  }
}

}  // namespace

struct GpuContext::Impl {
  GpuContextInfo info;
  EGLDisplay display = EGL_NO_DISPLAY;
  EGLContext context = EGL_NO_CONTEXT;
  EGLConfig config = nullptr;
  std::string display_extensions;
  std::string client_extensions;
  int drm_fd = -1;
  void* gbm = nullptr;  // gbm_device*
  std::atomic<std::thread::id> owner{};

  ~Impl() {
    if (context != EGL_NO_CONTEXT) {
      if (owner.load() == std::this_thread::get_id() && eglGetCurrentContext() == context)
        eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
      eglDestroyContext(display, context);
    }
    if (display != EGL_NO_DISPLAY) releaseDisplay(display);
#if DIMINISH_HAVE_KMS
    if (gbm) gbm_device_destroy(static_cast<gbm_device*>(gbm));
#endif
    if (drm_fd >= 0) close(drm_fd);
  }
};

namespace {

using PlatformDisplayFn = EGLDisplay (*)(EGLenum, void*, const EGLint*);

PlatformDisplayFn platformDisplayFunction() {
  return reinterpret_cast<PlatformDisplayFn>(eglGetProcAddress("eglGetPlatformDisplayEXT"));
}

// Picks a config that renders OpenGL ES 3. On GBM it prefers a window-capable XRGB8888 one, the
// format the kiosk's scan-out surface will use; elsewhere any (we render into FBOs only).
bool chooseConfig(GpuContext::Impl& impl, bool want_window, std::string& why) {
  const EGLint attributes[] = {EGL_RENDERABLE_TYPE, EGL_OPENGL_ES3_BIT, EGL_SURFACE_TYPE,
                               want_window ? EGL_WINDOW_BIT : 0, EGL_NONE};
  EGLint count = 0;
  if (!eglChooseConfig(impl.display, attributes, nullptr, 0, &count) || count == 0) {
    if (want_window) return chooseConfig(impl, false, why);
    why = "no EGL config renders OpenGL ES 3";
    return false;
  }
  std::vector<EGLConfig> configs(count);
  eglChooseConfig(impl.display, attributes, configs.data(), count, &count);
  impl.config = configs[0];
#if DIMINISH_HAVE_KMS
  if (want_window) {
    for (EGLConfig c : configs) {
      EGLint visual = 0;
      if (eglGetConfigAttrib(impl.display, c, EGL_NATIVE_VISUAL_ID, &visual) && visual == GBM_FORMAT_XRGB8888) {
        impl.config = c;
        break;
      }
    }
  }
#endif
  return true;
}

// Initialises `display`, creates an ES 3 context and makes it current. On failure everything
// acquired here is released and `why` says what failed.
bool finishContext(GpuContext::Impl& impl, EGLDisplay display, bool want_window, std::string& why) {
  if (display == EGL_NO_DISPLAY) {
    why = eglFailure("eglGetPlatformDisplayEXT");
    return false;
  }
  if (!acquireDisplay(display, why)) return false;
  impl.display = display;
  if (const char* ext = eglQueryString(display, EGL_EXTENSIONS)) impl.display_extensions = ext;
  if (!hasWord(impl.display_extensions.c_str(), "EGL_KHR_surfaceless_context")) {
    why = "the display lacks EGL_KHR_surfaceless_context (needed to render without a window)";
    return false;
  }
  if (!eglBindAPI(EGL_OPENGL_ES_API)) {
    why = eglFailure("eglBindAPI(EGL_OPENGL_ES_API)");
    return false;
  }
  if (!chooseConfig(impl, want_window, why)) return false;
  const EGLint context_attributes[] = {EGL_CONTEXT_MAJOR_VERSION, 3, EGL_CONTEXT_MINOR_VERSION, 0, EGL_NONE};
  impl.context = eglCreateContext(display, impl.config, EGL_NO_CONTEXT, context_attributes);
  if (impl.context == EGL_NO_CONTEXT) {
    why = eglFailure("eglCreateContext(OpenGL ES 3.0)");
    return false;
  }
  if (!eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, impl.context)) {
    why = eglFailure("eglMakeCurrent");
    return false;
  }
  impl.owner = std::this_thread::get_id();
  if (const char* v = eglQueryString(display, EGL_VERSION)) impl.info.egl_version = v;
  if (const char* v = eglQueryString(display, EGL_VENDOR)) impl.info.egl_vendor = v;
  const auto text = [](GLenum name) {
    const auto* s = reinterpret_cast<const char*>(glGetString(name));
    return std::string(s ? s : "");
  };
  impl.info.gl_vendor = text(GL_VENDOR);
  impl.info.gl_renderer = text(GL_RENDERER);
  impl.info.gl_version = text(GL_VERSION);
  if (std::sscanf(impl.info.gl_version.c_str(), "OpenGL ES %d.%d", &impl.info.gles_major, &impl.info.gles_minor) != 2 ||
      impl.info.gles_major < 3) {
    why = "the context is not OpenGL ES 3 (GL_VERSION '" + impl.info.gl_version + "')";
    return false;
  }
  GLint count = 0;
  glGetIntegerv(GL_NUM_EXTENSIONS, &count);
  for (GLint i = 0; i < count; ++i)
    if (const auto* e = reinterpret_cast<const char*>(glGetStringi(GL_EXTENSIONS, i))) impl.info.gl_extensions.push_back(e);
  return true;
}

// Releases what a failed attempt acquired (context, display), so the next one starts clean.
void undoAttempt(GpuContext::Impl& impl) {
  if (impl.context != EGL_NO_CONTEXT) {
    if (impl.owner.load() == std::this_thread::get_id())
      eglMakeCurrent(impl.display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
    eglDestroyContext(impl.display, impl.context);
    impl.context = EGL_NO_CONTEXT;
  }
  impl.owner = std::thread::id{};
  if (impl.display != EGL_NO_DISPLAY) releaseDisplay(impl.display);
  impl.display = EGL_NO_DISPLAY;
  impl.display_extensions.clear();
  impl.info = {};
}

std::vector<std::string> drmNodes(const std::string& requested) {
  if (!requested.empty()) return {requested};
  std::vector<std::string> render, card;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator("/dev/dri", ec)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind("renderD", 0) == 0) render.push_back(entry.path().string());
    if (name.rfind("card", 0) == 0) card.push_back(entry.path().string());
  }
  std::sort(render.begin(), render.end());
  std::sort(card.begin(), card.end());
  render.insert(render.end(), card.begin(), card.end());
  return render;
}

bool tryGbm(GpuContext::Impl& impl, const GpuContextOptions& options, std::string& why) {
#if DIMINISH_HAVE_KMS
  if (!hasWord(impl.client_extensions.c_str(), "EGL_KHR_platform_gbm") &&
      !hasWord(impl.client_extensions.c_str(), "EGL_MESA_platform_gbm")) {
    why = "EGL has no GBM platform (EGL_KHR_platform_gbm)";
    return false;
  }
  const std::vector<std::string> nodes = drmNodes(options.drm_node);
  if (nodes.empty()) {
    why = "no DRM node under /dev/dri";
    return false;
  }
  std::string all;
  for (const std::string& node : nodes) {
    std::string node_why;
    const int fd = open(node.c_str(), O_RDWR | O_CLOEXEC);
    if (fd < 0) {
      node_why = std::string("cannot open: ") + std::strerror(errno);
    } else if (gbm_device* device = gbm_create_device(fd); !device) {
      node_why = "gbm_create_device failed";
      close(fd);
    } else {
      impl.drm_fd = fd;
      impl.gbm = device;
      if (finishContext(impl, platformDisplayFunction()(EGL_PLATFORM_GBM_KHR, device, nullptr), true, node_why)) {
        impl.info.device = node;
        return true;
      }
      undoAttempt(impl);
      gbm_device_destroy(device);
      close(fd);
      impl.gbm = nullptr;
      impl.drm_fd = -1;
    }
    all += (all.empty() ? "" : "; ") + node + ": " + node_why;
  }
  why = all;
  return false;
#else
  why = "built without KMS/GBM support (DIMINISH_WITH_KMS=OFF)";
  return false;
#endif
}

bool tryDevices(GpuContext::Impl& impl, std::string& why) {
  if (!hasWord(impl.client_extensions.c_str(), "EGL_EXT_platform_device") ||
      !hasWord(impl.client_extensions.c_str(), "EGL_EXT_device_enumeration")) {
    why = "EGL lacks EGL_EXT_platform_device / EGL_EXT_device_enumeration";
    return false;
  }
  const auto query_devices = reinterpret_cast<PFNEGLQUERYDEVICESEXTPROC>(eglGetProcAddress("eglQueryDevicesEXT"));
  const auto query_string = reinterpret_cast<PFNEGLQUERYDEVICESTRINGEXTPROC>(eglGetProcAddress("eglQueryDeviceStringEXT"));
  EGLint count = 0;
  if (!query_devices || !query_devices(0, nullptr, &count) || count == 0) {
    why = "no EGL device found";
    return false;
  }
  std::vector<EGLDeviceEXT> devices(count);
  query_devices(count, devices.data(), &count);
  std::string all;
  for (EGLint i = 0; i < count; ++i) {
    std::string name = "EGL device " + std::to_string(i);
    if (query_string) {
      const char* extensions = query_string(devices[i], EGL_EXTENSIONS);
      const char* file = hasWord(extensions, "EGL_EXT_device_drm") ? query_string(devices[i], EGL_DRM_DEVICE_FILE_EXT) : nullptr;
      if (file) name += " (" + std::string(file) + ")";
      else if (hasWord(extensions, "EGL_MESA_device_software")) name += " (software)";
    }
    std::string device_why;
    if (finishContext(impl, platformDisplayFunction()(EGL_PLATFORM_DEVICE_EXT, devices[i], nullptr), false, device_why)) {
      impl.info.device = name;
      return true;
    }
    undoAttempt(impl);
    all += (all.empty() ? "" : "; ") + name + ": " + device_why;
  }
  why = all;
  return false;
}

bool trySurfaceless(GpuContext::Impl& impl, std::string& why) {
  if (!hasWord(impl.client_extensions.c_str(), "EGL_MESA_platform_surfaceless")) {
    why = "EGL lacks EGL_MESA_platform_surfaceless";
    return false;
  }
  if (finishContext(impl, platformDisplayFunction()(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr), false, why)) {
    impl.info.device = "surfaceless";
    return true;
  }
  return false;
}

}  // namespace

Result<std::unique_ptr<GpuContext>> GpuContext::create(const GpuContextOptions& options) {
  auto impl = std::make_unique<Impl>();
  const char* client = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  if (!client || !hasWord(client, "EGL_EXT_platform_base") || !platformDisplayFunction())
    return Failure{"no GPU context: EGL lacks client extensions / EGL_EXT_platform_base (is libEGL installed?)"};
  impl->client_extensions = client;

  std::vector<GpuPlatform> order;
  if (options.platform == GpuPlatform::Auto) order = {GpuPlatform::Gbm, GpuPlatform::Device, GpuPlatform::Surfaceless};
  else order = {options.platform};

  std::string tried;
  for (GpuPlatform platform : order) {
    std::string why;
    bool ok = false;
    switch (platform) {
      case GpuPlatform::Gbm: ok = tryGbm(*impl, options, why); break;
      case GpuPlatform::Device: ok = tryDevices(*impl, why); break;
      case GpuPlatform::Surfaceless: ok = trySurfaceless(*impl, why); break;
      case GpuPlatform::Auto: break;
    }
    if (ok) {
      impl->info.platform = platform;
      return std::unique_ptr<GpuContext>(new GpuContext(std::move(impl)));
    }
    undoAttempt(*impl);  // leave nothing half made before the next platform
    tried += "\n  " + std::string(gpuPlatformName(platform)) + ": " + why;
  }
  return Failure{"no OpenGL ES 3 context through EGL; tried:" + tried};
}

GpuContext::GpuContext(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
GpuContext::~GpuContext() = default;

const GpuContextInfo& GpuContext::info() const { return impl_->info; }

bool GpuContext::hasGlExtension(std::string_view name) const {
  const auto& all = impl_->info.gl_extensions;
  return std::find(all.begin(), all.end(), name) != all.end();
}

bool GpuContext::hasEglExtension(std::string_view name) const {
  return hasWord(impl_->display_extensions.c_str(), name) || hasWord(impl_->client_extensions.c_str(), name);
}

Result<void> GpuContext::makeCurrent() {
  const std::thread::id me = std::this_thread::get_id();
  std::thread::id expected{};
  if (impl_->owner.load() == me) {
    // Ours, but another context may have been made current here since (creating one does).
    if (eglGetCurrentContext() == impl_->context) return {};
    if (eglMakeCurrent(impl_->display, EGL_NO_SURFACE, EGL_NO_SURFACE, impl_->context)) return {};
    return Failure{eglFailure("eglMakeCurrent")};
  }
  if (!impl_->owner.compare_exchange_strong(expected, me)) {
    return Failure{"the GPU context is current on another thread; release() it there first"};
  }
  if (!eglMakeCurrent(impl_->display, EGL_NO_SURFACE, EGL_NO_SURFACE, impl_->context)) {
    impl_->owner = std::thread::id{};
    return Failure{eglFailure("eglMakeCurrent")};
  }
  return {};
}

void GpuContext::release() {
  if (impl_->owner.load() != std::this_thread::get_id()) return;
  if (eglGetCurrentContext() == impl_->context) eglMakeCurrent(impl_->display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
  impl_->owner = std::thread::id{};
}

bool GpuContext::isCurrentOnThisThread() const {
  return impl_->owner.load() == std::this_thread::get_id() && eglGetCurrentContext() == impl_->context;
}

void* GpuContext::eglDisplay() const { return impl_->display; }
void* GpuContext::eglContext() const { return impl_->context; }
void* GpuContext::eglConfig() const { return impl_->config; }
int GpuContext::drmFd() const { return impl_->drm_fd; }
void* GpuContext::gbmDevice() const { return impl_->gbm; }

}  // namespace diminish::hal
