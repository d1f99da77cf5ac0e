// KMS kiosk output: legacy modesetting (SetCrtc once, then PageFlip with flip events) on a DRM
// card, drawing with GLES into an EGL window surface on a GBM surface. The EGL display and context
// come from hal/gpu's GpuContext (GBM platform on the same card), so the setup code is shared.
#include "output/kms/open_kms_sink.h"

#include <EGL/egl.h>
#include <EGL/eglext.h>
#include <GLES3/gl3.h>
#include <fcntl.h>
#include <gbm.h>
#include <poll.h>
#include <sys/mman.h>
#include <unistd.h>
#include <xf86drm.h>
#include <xf86drmMode.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "gpu/gpu_context.h"

namespace diminish::hal {
namespace {

std::string errnoText(int e = errno) { return std::strerror(e); }

std::string connectorName(const drmModeConnector* c) {
  const char* type = drmModeGetConnectorTypeName(c->connector_type);
  return std::string(type ? type : "Unknown") + "-" + std::to_string(c->connector_type_id);
}

std::string cardPath(const std::string& card) { return card.rfind("/dev/", 0) == 0 ? card : "/dev/dri/" + card; }

std::vector<std::string> cardPaths() {
  std::vector<std::string> cards;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator("/dev/dri", ec))
    if (entry.path().filename().string().rfind("card", 0) == 0) cards.push_back(entry.path().string());
  std::sort(cards.begin(), cards.end());
  return cards;
}

// What a probe of one card chose: connector, CRTC and mode.
struct Route {
  std::string card;
  uint32_t connector_id = 0, crtc_id = 0;
  std::string connector_name;
  drmModeModeInfo mode{};
};

// Finds a CRTC the connector can drive: the one it drives now, else the first its encoders allow.
uint32_t crtcFor(int fd, const drmModeRes* res, const drmModeConnector* connector) {
  if (connector->encoder_id)
    if (drmModeEncoder* e = drmModeGetEncoder(fd, connector->encoder_id)) {
      const uint32_t crtc = e->crtc_id;
      drmModeFreeEncoder(e);
      if (crtc) return crtc;
    }
  for (int i = 0; i < connector->count_encoders; ++i) {
    drmModeEncoder* e = drmModeGetEncoder(fd, connector->encoders[i]);
    if (!e) continue;
    const uint32_t possible = e->possible_crtcs;
    drmModeFreeEncoder(e);
    for (int c = 0; c < res->count_crtcs; ++c)
      if (possible & (1u << c)) return res->crtcs[c];
  }
  return 0;
}

// Picks connector, CRTC and mode on one card. False with `why` (what the card offers instead).
bool probeCard(const std::string& path, const KmsSinkOptions& options, Route& route, std::string& why) {
  const int fd = open(path.c_str(), O_RDWR | O_CLOEXEC);
  if (fd < 0) {
    why = "cannot open " + path + ": " + errnoText();
    return false;
  }
  drmModeRes* res = drmModeGetResources(fd);
  if (!res) {
    why = path + " has no modesetting resources (not a display controller)";
    close(fd);
    return false;
  }
  std::string seen;
  bool found = false;
  for (int i = 0; i < res->count_connectors && !found; ++i) {
    drmModeConnector* c = drmModeGetConnector(fd, res->connectors[i]);
    if (!c) continue;
    const std::string name = connectorName(c);
    const bool connected = c->connection == DRM_MODE_CONNECTED && c->count_modes > 0;
    seen += (seen.empty() ? "" : ", ") + name + (connected ? " (connected)" : " (not connected)");
    if ((options.connector.empty() && connected) || name == options.connector) {
      if (!connected) {
        why = path + ": connector " + name + " has no display connected";
      } else {
        const drmModeModeInfo* chosen = nullptr;
        std::string modes;
        for (int m = 0; m < c->count_modes; ++m) {
          const drmModeModeInfo& mode = c->modes[m];
          const std::string size = std::to_string(mode.hdisplay) + "x" + std::to_string(mode.vdisplay);
          if ((" " + modes + " ").find(" " + size + " ") == std::string::npos) modes += (modes.empty() ? "" : " ") + size;
          const bool size_ok = options.width == 0 || (mode.hdisplay == options.width && mode.vdisplay == options.height);
          if (!size_ok) continue;
          // Preferred first; for a requested size, the first (highest-rate) mode of that size.
          if (!chosen || (options.width == 0 && (mode.type & DRM_MODE_TYPE_PREFERRED) && !(chosen->type & DRM_MODE_TYPE_PREFERRED)))
            chosen = &mode;
        }
        if (!chosen) {
          why = path + ": connector " + name + " offers no " + std::to_string(options.width) + "x" +
                std::to_string(options.height) + " mode (it offers " + modes + ")";
        } else if (const uint32_t crtc = crtcFor(fd, res, c); !crtc) {
          why = path + ": no CRTC can drive connector " + name;
        } else {
          route = {path, c->connector_id, crtc, name, *chosen};
          found = true;
        }
      }
      drmModeFreeConnector(c);
      if (!found) break;
      continue;
    }
    drmModeFreeConnector(c);
  }
  drmModeFreeResources(res);
  close(fd);
  if (!found && why.empty())
    why = path + ": " + (options.connector.empty() ? "no connected connector" : "no connector " + options.connector) +
          " (connectors: " + (seen.empty() ? "none" : seen) + ")";
  return found;
}

constexpr const char* kVertexShader = R"(#version 300 es
out vec2 uv;
void main() {
  vec2 corner = vec2(float(gl_VertexID & 1), float(gl_VertexID >> 1));  // strip: (0,0) (1,0) (0,1) (1,1)
  uv = vec2(corner.x, 1.0 - corner.y);  // image row 0 at the top of the screen
  gl_Position = vec4(corner * 2.0 - 1.0, 0.0, 1.0);
})";

constexpr const char* kFragmentShader = R"(#version 300 es
precision mediump float;
in vec2 uv;
uniform sampler2D image;
uniform bool grey;
out vec4 colour;
void main() {
  vec3 texel = texture(image, uv).rgb;
  colour = vec4(grey ? texel.rrr : texel.bgr, 1.0);  // uploaded as BGR bytes
})";

GLuint compile(GLenum type, const char* source, std::string& why) {
  const GLuint shader = glCreateShader(type);
  glShaderSource(shader, 1, &source, nullptr);
  glCompileShader(shader);
  GLint ok = 0;
  glGetShaderiv(shader, GL_COMPILE_STATUS, &ok);
  if (!ok) {
    char log[1024] = {};
    glGetShaderInfoLog(shader, sizeof log, nullptr, log);
    why = std::string("shader compilation failed: ") + log;
    glDeleteShader(shader);
    return 0;
  }
  return shader;
}

// A framebuffer id per GBM buffer object, made on first use and removed with the bo.
uint32_t framebufferFor(gbm_bo* bo, std::string& why) {
  if (auto* id = static_cast<uint32_t*>(gbm_bo_get_user_data(bo))) return *id;
  const int fd = gbm_device_get_fd(gbm_bo_get_device(bo));
  const uint32_t handles[4] = {gbm_bo_get_handle(bo).u32}, pitches[4] = {gbm_bo_get_stride(bo)}, offsets[4] = {};
  uint32_t id = 0;
  // The primary plane may not take the alpha variant: scan it out as XRGB (alpha is 1 anyway).
  uint32_t format = gbm_bo_get_format(bo);
  if (format == GBM_FORMAT_ARGB8888) format = GBM_FORMAT_XRGB8888;
  if (drmModeAddFB2(fd, gbm_bo_get_width(bo), gbm_bo_get_height(bo), format, handles, pitches, offsets, &id, 0) != 0) {
    why = "drmModeAddFB2 failed: " + errnoText();
    return 0;
  }
  gbm_bo_set_user_data(bo, new uint32_t(id), [](gbm_bo* b, void* data) {
    auto* fb = static_cast<uint32_t*>(data);
    drmModeRmFB(gbm_device_get_fd(gbm_bo_get_device(b)), *fb);
    delete fb;
  });
  return id;
}

class KmsSink final : public FrameSink {
 public:
  ~KmsSink() override {
    if (gpu_) {
      waitForFlip(1000);
      if (saved_crtc_) {
        drmModeSetCrtc(fd(), saved_crtc_->crtc_id, saved_crtc_->buffer_id, saved_crtc_->x, saved_crtc_->y,
                       &route_.connector_id, 1, saved_crtc_->mode_valid ? &saved_crtc_->mode : nullptr);
        drmModeFreeCrtc(saved_crtc_);
      }
      if (makeCurrent()) {
        glDeleteTextures(1, &texture_);
        glDeleteProgram(program_);
        glDeleteVertexArrays(1, &vertex_array_);
        restoreCurrent();
      }
      if (on_screen_) gbm_surface_release_buffer(gbm_surface_, on_screen_);
      if (egl_surface_ != EGL_NO_SURFACE) eglDestroySurface(display(), egl_surface_);
      if (gbm_surface_) gbm_surface_destroy(gbm_surface_);
    }
  }

  bool open(const KmsSinkOptions& options, std::string& error) {
    // Choose the route on a probe fd first, so that a card without a display is skipped cheaply.
    std::string tried;
    const std::vector<std::string> cards = options.card.empty() ? cardPaths() : std::vector{cardPath(options.card)};
    if (cards.empty()) {
      error = "KMS output: no DRM card under /dev/dri (no display driver loaded?)";
      return false;
    }
    bool routed = false;
    for (const std::string& card : cards) {
      std::string why;
      if ((routed = probeCard(card, options, route_, why))) break;
      tried += (tried.empty() ? "" : "; ") + why;
    }
    if (!routed) {
      error = "KMS output: " + tried;
      return false;
    }
    GpuContextOptions gpu_options;
    gpu_options.platform = GpuPlatform::Gbm;
    gpu_options.drm_node = route_.card;
    auto created = GpuContext::create(gpu_options);
    if (!created.context) {
      error = "KMS output on " + route_.card + ": " + created.error;
      return false;
    }
    gpu_ = std::move(created.context);
    if (!drmIsMaster(fd()) && drmSetMaster(fd()) != 0) {
      error = "KMS output: cannot become DRM master on " + route_.card + " (" + errnoText() +
              "): another program holds the display (a desktop session, a display manager, Xorg/Wayland, or "
              "another diminish). Stop it, or run on a virtual terminal where nothing else draws";
      return false;
    }
    saved_crtc_ = drmModeGetCrtc(fd(), route_.crtc_id);
    const int w = route_.mode.hdisplay, h = route_.mode.vdisplay;
    gbm_surface_ = gbm_surface_create(static_cast<gbm_device*>(gpu_->gbmDevice()), w, h, GBM_FORMAT_XRGB8888,
                                      GBM_BO_USE_SCANOUT | GBM_BO_USE_RENDERING);
    if (!gbm_surface_) {
      error = "KMS output: gbm_surface_create " + std::to_string(w) + "x" + std::to_string(h) + " failed";
      return false;
    }
    egl_surface_ = eglCreateWindowSurface(display(), static_cast<EGLConfig>(gpu_->eglConfig()),
                                          reinterpret_cast<EGLNativeWindowType>(gbm_surface_), nullptr);
    if (egl_surface_ == EGL_NO_SURFACE) {
      error = "KMS output: eglCreateWindowSurface on GBM failed (EGL error 0x" + hex(eglGetError()) + ")";
      return false;
    }
    gpu_->release();  // write() makes it current with the window surface on whichever thread calls it
    if (!makeCurrent()) {
      error = "KMS output: eglMakeCurrent with the window surface failed";
      return false;
    }
    const bool ok = createProgram(error);
    restoreCurrent();
    describe_ = "kms:" + std::filesystem::path(route_.card).filename().string() + "/" + route_.connector_name + " " +
                std::to_string(w) + "x" + std::to_string(h) + "@" + std::to_string(route_.mode.vrefresh);
    return ok;
  }

  bool write(const ImageFrame& frame) override {
    const cv::Mat& image = frame.image;
    if (image.empty() || (image.type() != CV_8UC3 && image.type() != CV_8UC1)) {
      error_ = "KMS output: frames must be CV_8UC3 BGR or CV_8UC1";
      return false;
    }
    if (!waitForFlip(1000)) return false;
    if (!makeCurrent()) {
      error_ = "KMS output: eglMakeCurrent failed (EGL error 0x" + hex(eglGetError()) + ")";
      return false;
    }
    draw(image);
    const bool swapped = eglSwapBuffers(display(), egl_surface_);
    restoreCurrent();
    if (!swapped) {
      error_ = "KMS output: eglSwapBuffers failed (EGL error 0x" + hex(eglGetError()) + ")";
      return false;
    }
    gbm_bo* bo = gbm_surface_lock_front_buffer(gbm_surface_);
    if (!bo) {
      error_ = "KMS output: gbm_surface_lock_front_buffer failed";
      return false;
    }
    const uint32_t fb = framebufferFor(bo, error_);
    if (!fb) {
      gbm_surface_release_buffer(gbm_surface_, bo);
      return false;
    }
    if (!on_screen_) {
      // First frame: set the mode. Later ones flip, paced by the display.
      if (drmModeSetCrtc(fd(), route_.crtc_id, fb, 0, 0, &route_.connector_id, 1, &route_.mode) != 0) {
        const int e = errno;
        error_ = "KMS output: setting mode " + std::string(route_.mode.name) + " on " + route_.connector_name +
                 " failed: " + errnoText(e) + (e == EACCES || e == EPERM ? " (DRM master lost to another program?)" : "");
        gbm_surface_release_buffer(gbm_surface_, bo);
        return false;
      }
      on_screen_ = bo;
      return true;
    }
    if (drmModePageFlip(fd(), route_.crtc_id, fb, DRM_MODE_PAGE_FLIP_EVENT, this) != 0) {
      const int e = errno;
      error_ = "KMS output: page flip failed: " + errnoText(e) +
               (e == EACCES || e == EPERM ? " (DRM master lost to another program?)" : "");
      gbm_surface_release_buffer(gbm_surface_, bo);
      return false;
    }
    pending_ = bo;
    return true;
  }

  std::string describe() const override { return describe_; }
  std::string lastError() const override { return error_; }

  std::optional<cv::Mat> readBack(std::string& error);

 private:
  static std::string hex(unsigned v) {
    char text[16];
    std::snprintf(text, sizeof text, "%x", v);
    return text;
  }
  int fd() const { return gpu_->drmFd(); }
  EGLDisplay display() const { return static_cast<EGLDisplay>(gpu_->eglDisplay()); }

  // Makes our context current with the window surface, remembering what was current (the
  // renderer's context, typically) so restoreCurrent() can put it back.
  bool makeCurrent() {
    previous_display_ = eglGetCurrentDisplay();
    previous_context_ = eglGetCurrentContext();
    previous_draw_ = eglGetCurrentSurface(EGL_DRAW);
    previous_read_ = eglGetCurrentSurface(EGL_READ);
    return eglMakeCurrent(display(), egl_surface_, egl_surface_, static_cast<EGLContext>(gpu_->eglContext()));
  }
  void restoreCurrent() {
    if (previous_context_ != EGL_NO_CONTEXT) eglMakeCurrent(previous_display_, previous_draw_, previous_read_, previous_context_);
    else eglMakeCurrent(display(), EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
  }

  bool createProgram(std::string& error) {
    std::string why;
    const GLuint vs = compile(GL_VERTEX_SHADER, kVertexShader, why);
    const GLuint fs = vs ? compile(GL_FRAGMENT_SHADER, kFragmentShader, why) : 0;
    if (!fs) {
      if (vs) glDeleteShader(vs);
      error = "KMS output: " + why;
      return false;
    }
    program_ = glCreateProgram();
    glAttachShader(program_, vs);
    glAttachShader(program_, fs);
    glLinkProgram(program_);
    glDeleteShader(vs);
    glDeleteShader(fs);
    GLint linked = 0;
    glGetProgramiv(program_, GL_LINK_STATUS, &linked);
    if (!linked) {
      error = "KMS output: shader program does not link";
      return false;
    }
    grey_uniform_ = glGetUniformLocation(program_, "grey");
    glGenVertexArrays(1, &vertex_array_);
    glGenTextures(1, &texture_);
    glBindTexture(GL_TEXTURE_2D, texture_);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
    return glGetError() == GL_NO_ERROR;
  }

  // Uploads the image (re-specifying the texture only when its size or type changes) and draws it
  // letterboxed: centred, aspect kept, black around.
  void draw(const cv::Mat& image) {
    const bool grey = image.channels() == 1;
    glBindTexture(GL_TEXTURE_2D, texture_);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
    glPixelStorei(GL_UNPACK_ROW_LENGTH, int(image.step[0] / image.elemSize()));
    const GLenum format = grey ? GL_RED : GL_RGB;
    if (image.cols != texture_width_ || image.rows != texture_height_ || grey != texture_grey_) {
      glTexImage2D(GL_TEXTURE_2D, 0, grey ? GL_R8 : GL_RGB8, image.cols, image.rows, 0, format, GL_UNSIGNED_BYTE, image.data);
      texture_width_ = image.cols;
      texture_height_ = image.rows;
      texture_grey_ = grey;
    } else {
      glTexSubImage2D(GL_TEXTURE_2D, 0, 0, 0, image.cols, image.rows, format, GL_UNSIGNED_BYTE, image.data);
    }
    glPixelStorei(GL_UNPACK_ROW_LENGTH, 0);
    const int W = route_.mode.hdisplay, H = route_.mode.vdisplay;
    glViewport(0, 0, W, H);
    glClearColor(0, 0, 0, 1);
    glClear(GL_COLOR_BUFFER_BIT);
    // Same-size frames fill the screen exactly, pixel for pixel.
    const double scale = std::min(double(W) / image.cols, double(H) / image.rows);
    const int w = int(image.cols * scale + 0.5), h = int(image.rows * scale + 0.5);
    glViewport((W - w) / 2, (H - h) / 2, w, h);
    glUseProgram(program_);
    glUniform1i(grey_uniform_, grey ? 1 : 0);
    glBindVertexArray(vertex_array_);
    glDrawArrays(GL_TRIANGLE_STRIP, 0, 4);
  }

  // Waits for the queued flip's event; the buffer it replaced goes back to the GBM surface.
  bool waitForFlip(int timeout_ms) {
    while (pending_) {
      pollfd p{fd(), POLLIN, 0};
      const int r = poll(&p, 1, timeout_ms);
      if (r < 0 && errno == EINTR) continue;
      if (r <= 0) {
        error_ = "KMS output: no page-flip event within " + std::to_string(timeout_ms) + " ms";
        return false;
      }
      drmEventContext events{};
      events.version = 2;
      events.page_flip_handler = [](int, unsigned, unsigned, unsigned, void* data) {
        auto* sink = static_cast<KmsSink*>(data);
        if (sink->on_screen_) gbm_surface_release_buffer(sink->gbm_surface_, sink->on_screen_);
        sink->on_screen_ = sink->pending_;
        sink->pending_ = nullptr;
      };
      drmHandleEvent(fd(), &events);
    }
    return true;
  }

  std::unique_ptr<GpuContext> gpu_;
  Route route_;
  drmModeCrtc* saved_crtc_ = nullptr;
  gbm_surface* gbm_surface_ = nullptr;
  EGLSurface egl_surface_ = EGL_NO_SURFACE;
  gbm_bo* on_screen_ = nullptr;  // scanned out now
  gbm_bo* pending_ = nullptr;    // queued by the last page flip
  GLuint program_ = 0, texture_ = 0, vertex_array_ = 0;
  GLint grey_uniform_ = -1;
  int texture_width_ = 0, texture_height_ = 0;
  bool texture_grey_ = false;
  EGLDisplay previous_display_ = EGL_NO_DISPLAY;
  EGLContext previous_context_ = EGL_NO_CONTEXT;
  EGLSurface previous_draw_ = EGL_NO_SURFACE, previous_read_ = EGL_NO_SURFACE;
  std::string describe_, error_;
};

// A property id of a KMS object by name, 0 when it has none.
uint32_t propertyId(int fd, uint32_t object, uint32_t type, const char* name) {
  drmModeObjectProperties* props = drmModeObjectGetProperties(fd, object, type);
  if (!props) return 0;
  uint32_t id = 0;
  for (uint32_t i = 0; i < props->count_props && !id; ++i)
    if (drmModePropertyRes* p = drmModeGetProperty(fd, props->props[i])) {
      if (std::strcmp(p->name, name) == 0) id = p->prop_id;
      drmModeFreeProperty(p);
    }
  drmModeFreeObjectProperties(props);
  return id;
}

// Writeback: attach the card's writeback connector to our CRTC with a dumb XRGB8888 buffer in one
// atomic commit, wait for its out-fence, and read the buffer. Test-only; allocates freely.
std::optional<cv::Mat> KmsSink::readBack(std::string& error) {
  if (!on_screen_ && !pending_) {
    error = "KMS read-back: nothing shown yet";
    return std::nullopt;
  }
  if (!waitForFlip(1000)) {
    error = error_;
    return std::nullopt;
  }
  if (drmSetClientCap(fd(), DRM_CLIENT_CAP_ATOMIC, 1) != 0 || drmSetClientCap(fd(), DRM_CLIENT_CAP_WRITEBACK_CONNECTORS, 1) != 0) {
    error = "KMS read-back: the card has no atomic / writeback support";
    return std::nullopt;
  }
  uint32_t writeback = 0;
  if (drmModeRes* res = drmModeGetResources(fd())) {
    for (int i = 0; i < res->count_connectors && !writeback; ++i)
      if (drmModeConnector* c = drmModeGetConnector(fd(), res->connectors[i])) {
        if (c->connector_type == DRM_MODE_CONNECTOR_WRITEBACK) writeback = c->connector_id;
        drmModeFreeConnector(c);
      }
    drmModeFreeResources(res);
  }
  if (!writeback) {
    error = "KMS read-back: " + route_.card + " has no writeback connector";
    return std::nullopt;
  }
  const uint32_t w = route_.mode.hdisplay, h = route_.mode.vdisplay;
  uint32_t handle = 0, pitch = 0;
  uint64_t size = 0, offset = 0;
  if (drmModeCreateDumbBuffer(fd(), w, h, 32, 0, &handle, &pitch, &size) != 0) {
    error = "KMS read-back: cannot create a dumb buffer: " + errnoText();
    return std::nullopt;
  }
  std::optional<cv::Mat> result;
  uint32_t fb = 0;
  const uint32_t handles[4] = {handle}, pitches[4] = {pitch}, offsets[4] = {};
  int fence = -1;
  drmModeAtomicReq* req = drmModeAtomicAlloc();
  const uint32_t crtc_prop = propertyId(fd(), writeback, DRM_MODE_OBJECT_CONNECTOR, "CRTC_ID");
  const uint32_t fb_prop = propertyId(fd(), writeback, DRM_MODE_OBJECT_CONNECTOR, "WRITEBACK_FB_ID");
  const uint32_t fence_prop = propertyId(fd(), writeback, DRM_MODE_OBJECT_CONNECTOR, "WRITEBACK_OUT_FENCE_PTR");
  if (drmModeAddFB2(fd(), w, h, GBM_FORMAT_XRGB8888, handles, pitches, offsets, &fb, 0) != 0) {
    error = "KMS read-back: drmModeAddFB2 failed: " + errnoText();
  } else if (!crtc_prop || !fb_prop || !fence_prop) {
    error = "KMS read-back: the writeback connector lacks CRTC_ID / WRITEBACK_FB_ID / WRITEBACK_OUT_FENCE_PTR";
  } else {
    // Clone the scanout into the writeback connector. Drivers whose encoders cannot clone (vkms in
    // Linux 6.1) refuse that: then the writeback connector stands in for the display's connector
    // for this one commit, the CRTC and its plane unchanged, and the display comes back after.
    const uint32_t display_crtc_prop = propertyId(fd(), route_.connector_id, DRM_MODE_OBJECT_CONNECTOR, "CRTC_ID");
    bool swapped = false;
    int commit = -1;
    for (const bool swap : {false, true}) {
      drmModeAtomicSetCursor(req, 0);
      drmModeAtomicAddProperty(req, writeback, crtc_prop, route_.crtc_id);
      drmModeAtomicAddProperty(req, writeback, fb_prop, fb);
      drmModeAtomicAddProperty(req, writeback, fence_prop, uint64_t(reinterpret_cast<uintptr_t>(&fence)));
      if (swap) drmModeAtomicAddProperty(req, route_.connector_id, display_crtc_prop, 0);
      if ((commit = drmModeAtomicCommit(fd(), req, DRM_MODE_ATOMIC_ALLOW_MODESET, nullptr)) == 0) {
        swapped = swap;
        break;
      }
      if (errno != EINVAL || !display_crtc_prop) break;
    }
    if (commit != 0) {
      error = "KMS read-back: atomic commit with the writeback connector failed: " + errnoText();
    } else {
      pollfd p{fence, POLLIN, 0};
      if (fence < 0 || poll(&p, 1, 5000) != 1) {
        error = "KMS read-back: the writeback fence did not signal within 5 s";
      } else if (drmModeMapDumbBuffer(fd(), handle, &offset) != 0) {
        error = "KMS read-back: cannot map the dumb buffer: " + errnoText();
      } else if (void* map = mmap(nullptr, size, PROT_READ, MAP_SHARED, fd(), off_t(offset)); map == MAP_FAILED) {
        error = "KMS read-back: mmap failed: " + errnoText();
      } else {
        const cv::Mat xrgb(int(h), int(w), CV_8UC4, map, pitch);
        cv::Mat bgr;
        cv::cvtColor(xrgb, bgr, cv::COLOR_BGRA2BGR);  // XRGB8888 little-endian is B,G,R,X in memory
        result = bgr;
        munmap(map, size);
      }
    }
    // Detach the writeback connector again (and give the display its CRTC back) so later flips are plain.
    drmModeAtomicSetCursor(req, 0);
    drmModeAtomicAddProperty(req, writeback, crtc_prop, 0);
    drmModeAtomicAddProperty(req, writeback, fb_prop, 0);
    if (swapped) drmModeAtomicAddProperty(req, route_.connector_id, display_crtc_prop, route_.crtc_id);
    if (drmModeAtomicCommit(fd(), req, DRM_MODE_ATOMIC_ALLOW_MODESET, nullptr) != 0 && swapped && result) {
      error = "KMS read-back: giving the display its CRTC back failed: " + errnoText();
      result.reset();
    }
  }
  if (fence >= 0) close(fence);
  drmModeAtomicFree(req);
  if (fb) drmModeRmFB(fd(), fb);
  drmModeDestroyDumbBuffer(fd(), handle);
  return result;
}

}  // namespace

std::unique_ptr<FrameSink> openKmsSink(const KmsSinkOptions& options, std::string& error) {
  auto sink = std::make_unique<KmsSink>();
  if (!sink->open(options, error)) return nullptr;
  return sink;
}

std::optional<cv::Mat> readBackKmsScanout(FrameSink& sink, std::string& error) {
  auto* kms = dynamic_cast<KmsSink*>(&sink);
  if (!kms) {
    error = "KMS read-back: not a KMS output (" + sink.describe() + ")";
    return std::nullopt;
  }
  return kms->readBack(error);
}

}  // namespace diminish::hal
