#include "algo/render/gl_objects.h"

#include <algorithm>
#include <cstdio>
#include <stdexcept>

namespace diminish::gl {

void deleteTexture(GLuint id) { glDeleteTextures(1, &id); }
void deleteBuffer(GLuint id) { glDeleteBuffers(1, &id); }
void deleteFramebuffer(GLuint id) { glDeleteFramebuffers(1, &id); }
void deleteRenderbuffer(GLuint id) { glDeleteRenderbuffers(1, &id); }
void deleteVertexArray(GLuint id) { glDeleteVertexArrays(1, &id); }
void deleteProgram(GLuint id) { glDeleteProgram(id); }

Texture newTexture() {
  GLuint id = 0;
  glGenTextures(1, &id);
  return Texture(id);
}
Buffer newBuffer() {
  GLuint id = 0;
  glGenBuffers(1, &id);
  return Buffer(id);
}
Framebuffer newFramebuffer() {
  GLuint id = 0;
  glGenFramebuffers(1, &id);
  return Framebuffer(id);
}
Renderbuffer newRenderbuffer() {
  GLuint id = 0;
  glGenRenderbuffers(1, &id);
  return Renderbuffer(id);
}
VertexArray newVertexArray() {
  GLuint id = 0;
  glGenVertexArrays(1, &id);
  return VertexArray(id);
}

namespace {

std::string shaderLog(GLuint shader) {
  GLint length = 0;
  glGetShaderiv(shader, GL_INFO_LOG_LENGTH, &length);
  std::string log(std::max(length, 1), '\0');
  glGetShaderInfoLog(shader, length, nullptr, log.data());
  return log.c_str();
}

GLuint compile(std::string_view name, GLenum stage, const std::string& source) {
  const GLuint shader = glCreateShader(stage);
  const char* text = source.c_str();
  glShaderSource(shader, 1, &text, nullptr);
  glCompileShader(shader);
  GLint ok = 0;
  glGetShaderiv(shader, GL_COMPILE_STATUS, &ok);
  if (!ok) {
    const std::string log = shaderLog(shader);
    glDeleteShader(shader);
    throw std::runtime_error("GL shader '" + std::string(name) + "' (" +
                             (stage == GL_VERTEX_SHADER ? "vertex" : "fragment") + ") does not compile: " + log);
  }
  return shader;
}

}  // namespace

Program buildProgram(std::string_view name, const std::string& vertex_source, const std::string& fragment_source) {
  const GLuint vs = compile(name, GL_VERTEX_SHADER, vertex_source);
  GLuint fs = 0;
  try {
    fs = compile(name, GL_FRAGMENT_SHADER, fragment_source);
  } catch (...) {
    glDeleteShader(vs);
    throw;
  }
  Program program(glCreateProgram());
  glAttachShader(program.get(), vs);
  glAttachShader(program.get(), fs);
  glLinkProgram(program.get());
  glDeleteShader(vs);
  glDeleteShader(fs);
  GLint ok = 0;
  glGetProgramiv(program.get(), GL_LINK_STATUS, &ok);
  if (!ok) {
    GLint length = 0;
    glGetProgramiv(program.get(), GL_INFO_LOG_LENGTH, &length);
    std::string log(std::max(length, 1), '\0');
    glGetProgramInfoLog(program.get(), length, nullptr, log.data());
    throw std::runtime_error("GL program '" + std::string(name) + "' does not link: " + log.c_str());
  }
  return program;
}

void check(std::string_view what) {
  const GLenum error = glGetError();
  if (error == GL_NO_ERROR) return;
  char code[16];
  std::snprintf(code, sizeof code, "0x%04x", error);
  throw std::runtime_error("GL error " + std::string(code) + " in " + std::string(what));
}

void checkFramebuffer(std::string_view what) {
  const GLenum status = glCheckFramebufferStatus(GL_DRAW_FRAMEBUFFER);
  if (status == GL_FRAMEBUFFER_COMPLETE) return;
  char code[16];
  std::snprintf(code, sizeof code, "0x%04x", status);
  throw std::runtime_error("GL framebuffer for " + std::string(what) + " is incomplete (status " + code + ")");
}

Capabilities Capabilities::query() {
  Capabilities c;
  const auto* version = reinterpret_cast<const char*>(glGetString(GL_VERSION));
  if (!version) throw std::runtime_error("no current OpenGL ES context (glGetString(GL_VERSION) is null)");
  if (std::sscanf(version, "OpenGL ES %d.%d", &c.gles_major, &c.gles_minor) != 2 || c.gles_major < 3)
    throw std::runtime_error(std::string("the renderer needs OpenGL ES 3.0 or later; the context is '") + version + "'");
  GLint count = 0;
  glGetIntegerv(GL_NUM_EXTENSIONS, &count);
  for (GLint i = 0; i < count; ++i)
    if (const auto* e = reinterpret_cast<const char*>(glGetStringi(GL_EXTENSIONS, i))) c.extensions.push_back(e);
  c.colour_buffer_float = c.has("GL_EXT_color_buffer_float");
  c.colour_buffer_half_float = c.has("GL_EXT_color_buffer_half_float");
  glGetIntegerv(GL_MAX_ARRAY_TEXTURE_LAYERS, &c.max_array_layers);
  glGetIntegerv(GL_MAX_TEXTURE_SIZE, &c.max_texture_size);
  glGetIntegerv(GL_MAX_VARYING_VECTORS, &c.max_varying_vectors);
  return c;
}

bool Capabilities::has(std::string_view extension) const {
  return std::find(extensions.begin(), extensions.end(), extension) != extensions.end();
}

}  // namespace diminish::gl
