#include "hal/output/kms/kms_drawing.h"

#include <EGL/egl.h>
#include <EGL/eglext.h>
#include <GLES3/gl3.h>

#include <algorithm>
#include <cstdio>
#include <string>

namespace diminish::hal {

namespace {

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

std::string hex(unsigned v) {
  char text[16];
  std::snprintf(text, sizeof text, "%x", v);
  return text;
}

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

}  // namespace

struct KmsDrawing::Impl {
  GpuContext* gpu = nullptr;
  int width = 0, height = 0;
  EGLSurface surface = EGL_NO_SURFACE;
  GLuint program = 0, texture = 0, vertex_array = 0;
  GLint grey_uniform = -1;
  int texture_width = 0, texture_height = 0;
  bool texture_grey = false;
  EGLDisplay previous_display = EGL_NO_DISPLAY;
  EGLContext previous_context = EGL_NO_CONTEXT;
  EGLSurface previous_draw = EGL_NO_SURFACE, previous_read = EGL_NO_SURFACE;

  EGLDisplay display() const { return static_cast<EGLDisplay>(gpu->eglDisplay()); }

  // Makes our context current with the window surface, remembering what was current (the
  // renderer's context, typically) so restoreCurrent() can put it back.
  bool makeCurrent() {
    previous_display = eglGetCurrentDisplay();
    previous_context = eglGetCurrentContext();
    previous_draw = eglGetCurrentSurface(EGL_DRAW);
    previous_read = eglGetCurrentSurface(EGL_READ);
    return eglMakeCurrent(display(), surface, surface, static_cast<EGLContext>(gpu->eglContext()));
  }
  void restoreCurrent() {
    if (previous_context != EGL_NO_CONTEXT) eglMakeCurrent(previous_display, previous_draw, previous_read, previous_context);
    else eglMakeCurrent(display(), EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
  }

  Result<void> createProgram() {
    std::string why;
    const GLuint vs = compile(GL_VERTEX_SHADER, kVertexShader, why);
    const GLuint fs = vs ? compile(GL_FRAGMENT_SHADER, kFragmentShader, why) : 0;
    if (!fs) {
      if (vs) glDeleteShader(vs);
      return Failure{"KMS output: " + why};
    }
    program = glCreateProgram();
    glAttachShader(program, vs);
    glAttachShader(program, fs);
    glLinkProgram(program);
    glDeleteShader(vs);
    glDeleteShader(fs);
    GLint linked = 0;
    glGetProgramiv(program, GL_LINK_STATUS, &linked);
    if (!linked) return Failure{"KMS output: shader program does not link"};
    grey_uniform = glGetUniformLocation(program, "grey");
    glGenVertexArrays(1, &vertex_array);
    glGenTextures(1, &texture);
    glBindTexture(GL_TEXTURE_2D, texture);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
    if (const GLenum e = glGetError(); e != GL_NO_ERROR) return Failure{"KMS output: GL error 0x" + hex(e) + " setting up"};
    return {};
  }

  // Uploads the image (re-specifying the texture only when its size or type changes) and draws it
  // letterboxed: centred, aspect kept, black around.
  void draw(const cv::Mat& image) {
    const bool grey = image.channels() == 1;
    glBindTexture(GL_TEXTURE_2D, texture);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
    glPixelStorei(GL_UNPACK_ROW_LENGTH, int(image.step[0] / image.elemSize()));
    const GLenum format = grey ? GL_RED : GL_RGB;
    if (image.cols != texture_width || image.rows != texture_height || grey != texture_grey) {
      glTexImage2D(GL_TEXTURE_2D, 0, grey ? GL_R8 : GL_RGB8, image.cols, image.rows, 0, format, GL_UNSIGNED_BYTE, image.data);
      texture_width = image.cols;
      texture_height = image.rows;
      texture_grey = grey;
    } else {
      glTexSubImage2D(GL_TEXTURE_2D, 0, 0, 0, image.cols, image.rows, format, GL_UNSIGNED_BYTE, image.data);
    }
    glPixelStorei(GL_UNPACK_ROW_LENGTH, 0);
    const int W = width, H = height;
    glViewport(0, 0, W, H);
    glClearColor(0, 0, 0, 1);
    glClear(GL_COLOR_BUFFER_BIT);
    // Same-size frames fill the screen exactly, pixel for pixel.
    const double scale = std::min(double(W) / image.cols, double(H) / image.rows);
    const int w = int(image.cols * scale + 0.5), h = int(image.rows * scale + 0.5);
    glViewport((W - w) / 2, (H - h) / 2, w, h);
    glUseProgram(program);
    glUniform1i(grey_uniform, grey ? 1 : 0);
    glBindVertexArray(vertex_array);
    glDrawArrays(GL_TRIANGLE_STRIP, 0, 4);
  }
};

Result<std::unique_ptr<KmsDrawing>> KmsDrawing::create(GpuContext& gpu, void* native_window, int width, int height) {
  auto impl = std::make_unique<Impl>();
  impl->gpu = &gpu;
  impl->width = width;
  impl->height = height;
  impl->surface = eglCreateWindowSurface(impl->display(), static_cast<EGLConfig>(gpu.eglConfig()),
                                         reinterpret_cast<EGLNativeWindowType>(native_window), nullptr);
  std::unique_ptr<KmsDrawing> drawing(new KmsDrawing(std::move(impl)));
  Impl& d = *drawing->impl_;
  if (d.surface == EGL_NO_SURFACE)
    return Failure{"KMS output: eglCreateWindowSurface on GBM failed (EGL error 0x" + hex(eglGetError()) + ")"};
  gpu.release();  // drawAndSwap() makes it current with the window surface on whichever thread calls it
  if (!d.makeCurrent()) return Failure{"KMS output: eglMakeCurrent with the window surface failed"};
  Result<void> program = d.createProgram();
  d.restoreCurrent();
  if (!program) return Failure{program.error()};
  return drawing;
}

KmsDrawing::KmsDrawing(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

KmsDrawing::~KmsDrawing() {
  Impl& d = *impl_;
  if (d.makeCurrent()) {
    glDeleteTextures(1, &d.texture);
    glDeleteProgram(d.program);
    glDeleteVertexArrays(1, &d.vertex_array);
    d.restoreCurrent();
  }
  if (d.surface != EGL_NO_SURFACE) eglDestroySurface(d.display(), d.surface);
}

Result<void> KmsDrawing::drawAndSwap(const cv::Mat& image) {
  Impl& d = *impl_;
  if (!d.makeCurrent()) return Failure{"KMS output: eglMakeCurrent failed (EGL error 0x" + hex(eglGetError()) + ")"};
  d.draw(image);
  const bool swapped = eglSwapBuffers(d.display(), d.surface);
  d.restoreCurrent();
  if (!swapped) return Failure{"KMS output: eglSwapBuffers failed (EGL error 0x" + hex(eglGetError()) + ")"};
  return {};
}

}  // namespace diminish::hal
