#include "algo/render/ibr_renderer.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <climits>
#include <cmath>
#include <cstring>
#include <map>
#include <stdexcept>
#include <unordered_map>

#include <opencv2/imgproc.hpp>

#include "algo/render/gl_objects.h"
#include "algo/render/ibr_shaders.h"
#include "algo/render/keyframe_layer_cache.h"

namespace diminish {

std::string blendModeName(BlendMode mode) { return mode == BlendMode::Fans ? "fans" : "single-pass"; }

namespace {

using Clock = std::chrono::steady_clock;
double msSince(Clock::time_point t) { return std::chrono::duration<double, std::milli>(Clock::now() - t).count(); }

using Rows3x4 = std::array<float, 12>;
using Mat4 = std::array<float, 16>;  // column-major, as glUniformMatrix4fv takes it

// World -> (s z, t z, z) with s = (u + 0.5) / W, t = (v + 0.5) / H: texture coordinates of the
// pixel (u, v) (OpenCV's convention, pixel centres at integers) times depth.
Rows3x4 textureProjection(const WorldToCamera& pose, const CameraIntrinsics& in) {
  Eigen::Matrix3d s = Eigen::Matrix3d::Identity();
  s(0, 0) = 1.0 / in.width, s(0, 2) = 0.5 / in.width;
  s(1, 1) = 1.0 / in.height, s(1, 2) = 0.5 / in.height;
  Eigen::Matrix<double, 3, 4> rt;
  rt << pose.rotation, pose.translation;
  const Eigen::Matrix<double, 3, 4> p = s * in.K() * rt;
  Rows3x4 rows{};
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) rows[r * 4 + c] = static_cast<float>(p(r, c));
  return rows;
}

// Clip coordinates from a texture projection: x = 2s - 1, y = 2t - 1, so that image row 0 lands
// on framebuffer row 0, which glReadPixels returns first: read-back rows are top-down, as the
// CPU side expects, with no flip.
Mat4 clipMatrix(const Rows3x4& q, float near, float far) {
  const float a = (far + near) / (far - near), b = -2.0f * far * near / (far - near);
  float rows[4][4];
  for (int c = 0; c < 4; ++c) {
    rows[0][c] = 2 * q[c] - q[8 + c];
    rows[1][c] = 2 * q[4 + c] - q[8 + c];
    rows[2][c] = a * q[8 + c] + (c == 3 ? b : 0.0f);
    rows[3][c] = q[8 + c];
  }
  Mat4 m{};
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m[c * 4 + r] = rows[r][c];
  return m;
}

struct TriangleVertex {
  float position[3];
  int32_t vertex;
  int32_t fans[3];
  float bary[3];
};

struct FanVertex {
  float position[3];
  int32_t vertex;
  int32_t fan;
  float hat;
};

}  // namespace

struct IbrRenderer::Impl {
  struct ProgramEntry {
    gl::Program program;
    std::unordered_map<const char*, GLint> locations;  // by the literal's address: no allocation
    GLint loc(const char* name) {
      auto it = locations.find(name);
      if (it == locations.end()) it = locations.emplace(name, glGetUniformLocation(program.get(), name)).first;
      return it->second;
    }
  };

  // Model.
  const TexturedModel* model = nullptr;
  std::vector<TriangleFan> own_fans;
  std::shared_ptr<KeyframeImageSource> images;
  std::vector<CameraIntrinsics> keyframe_pinhole;
  std::vector<Rows3x4> keyframe_projection;
  std::vector<WorldToCamera> keyframe_pose;
  std::vector<Eigen::Vector3f> vertices;
  Eigen::Vector3f sphere_centre = Eigen::Vector3f::Zero();
  float sphere_radius = 1;
  float depth_scale = 1;  // larger than any keyframe's depth of any vertex

  // Geometry.
  gl::Buffer triangle_vbo, fan_vbo;
  gl::VertexArray triangle_vao, fan_vao, empty_vao;
  GLsizei triangle_vertices = 0, fan_vertices = 0;

  // The single pass draws the triangles in groups by how many distinct cameras their three fans
  // have (0..3k), each group with the shader built for exactly that many: a shader for the most
  // a triangle can have samples that many for every triangle (its fixed loop unrolls, masked),
  // which cost about 1.7x. Per frame: the counts, the triangles' vertices grouped in an index
  // buffer, each group's first vertex and size.
  std::vector<std::array<int32_t, 3>> triangle_fans;  // the fans (= vertices) of each triangle's corners
  gl::Buffer group_indices;
  std::vector<uint32_t> group_index_data;
  std::vector<uint8_t> triangle_group;
  std::array<int, 3 * kMaxBlendCameras + 2> group_start{}, group_size{};

  // Tables.
  gl::Texture lut, cameras, ratios;
  int lut_rows = 0;
  std::vector<float> lut_data;
  std::vector<float> ratio_data;  // the colour ratios' texels, uploaded by setColourRatios

  // Programs, built on first use, by variant (a number: no allocation per frame).
  std::map<uint64_t, ProgramEntry> programs;

  // View targets.
  bool float_depth = false, half_accumulation = false;
  int view_width = 0, view_height = 0, factor = 1;
  gl::Texture linear_depth, accumulated, resolved_colour, resolved_depth;
  gl::Renderbuffer depth_buffer;
  gl::Framebuffer depth_fbo, accumulate_fbo, direct_fbo, resolve_fbo;
  GLenum depth_read_format = GL_RED;  // RED or RGBA when the driver reads R32F only as RGBA
  std::vector<float> depth_scratch;

  // Keyframe depth maps (visibility).
  gl::Framebuffer visibility_fbo;
  gl::Texture visibility_scratch;
  int visibility_width = 0, visibility_height = 0;
  GLenum visibility_read_format = 0;  // found on first use
  std::vector<float> visibility_map;
  std::vector<uint8_t> occluded;

  // Read-back PBOs: [slot] for colour and depth.
  gl::Buffer pbo_colour[2], pbo_depth[2];
  struct Pending {
    int64_t frame = -1;
    WorldToCamera pose;
    CameraIntrinsics intrinsics;
  } pending[2];
  int64_t frame_count = 0;

  // Settings, results and the keyframe cache (last: destroyed first, its loader stopping before
  // the rest goes).
  gl::Capabilities caps;
  RenderSettings settings;
  RenderStats stats;
  FanCameraTable table;
  std::unique_ptr<FanCameraSelector> selector;
  std::unique_ptr<KeyframeLayerCache> cache;

  ProgramEntry& program(const ibr_shaders::Variant& v) {
    const uint64_t key = static_cast<uint64_t>(v.kind) | uint64_t(v.k) << 4 | uint64_t(v.visibility) << 8 |
                         uint64_t(v.packed_depth) << 9 | uint64_t(v.resolve_depth) << 10 | uint64_t(v.direct) << 11 |
                         uint64_t(v.distinct) << 12;
    auto it = programs.find(key);
    if (it != programs.end()) return it->second;
    ProgramEntry entry;
    const std::string name = "ibr variant " + std::to_string(key);
    entry.program = gl::buildProgram(name, ibr_shaders::vertexSource(v), ibr_shaders::fragmentSource(v));
    glUseProgram(entry.program.get());
    // Fixed texture units.
    const std::pair<const char*, int> units[] = {{"u_lut", 0},          {"u_cameras", 1},      {"u_ratios", 2},
                                                 {"u_images", 3},       {"u_depths", 4},       {"u_accumulated", 5},
                                                 {"u_linear_depth", 6}};
    for (const auto& [name, unit] : units)
      if (GLint l = glGetUniformLocation(entry.program.get(), name); l >= 0) glUniform1i(l, unit);
    gl::check(name);
    return programs.emplace(key, std::move(entry)).first->second;
  }
};

IbrRenderer::IbrRenderer() : impl_(std::make_unique<Impl>()) {
  impl_->caps = gl::Capabilities::query();
  impl_->empty_vao = gl::newVertexArray();
  setSettings(impl_->settings);
}

IbrRenderer::~IbrRenderer() {
  impl_->cache.reset();  // stops the loader before the GL objects go
}

const TexturedModel* IbrRenderer::model() const { return impl_->model; }

bool IbrRenderer::usesFloatTargets() const { return impl_->float_depth; }

void IbrRenderer::setSettings(const RenderSettings& s) {
  Impl& m = *impl_;
  const auto bad = [](const std::string& what) { throw std::invalid_argument("render settings: " + what); };
  if (s.k < 1 || s.k > kMaxBlendCameras) bad("k must be 1.." + std::to_string(kMaxBlendCameras));
  if (!(s.weights.alpha >= 0 && s.weights.beta >= 0 && s.weights.gamma >= 0)) bad("alpha, beta and gamma must be >= 0");
  if (!(s.visibility_tolerance >= 0)) bad("visibility tolerance must be >= 0");
  if (s.visibility_downscale < 1 || s.texture_downscale < 1) bad("downscale factors must be >= 1");
  if (s.readback_downscale != 1 && s.readback_downscale != 2 && s.readback_downscale != 4) bad("readback downscale must be 1, 2 or 4");
  if (s.max_uploads_per_frame < 0) bad("max uploads per frame must be >= 0");
  if (!std::isfinite(s.weights.alpha) || !std::isfinite(s.weights.beta) || !std::isfinite(s.weights.gamma) ||
      !std::isfinite(s.weights.v_min))
    bad("blend weight parameters must be finite");
  const bool texture_change = !m.cache || s.texture_budget_bytes != m.settings.texture_budget_bytes ||
                              s.texture_downscale != m.settings.texture_downscale || s.visibility != m.settings.visibility ||
                              s.nearest_texels != m.settings.nearest_texels ||
                              s.visibility_downscale != m.settings.visibility_downscale ||
                              s.visibility_tolerance != m.settings.visibility_tolerance;
  const bool target_change = s.allow_float_targets != m.settings.allow_float_targets || s.readback_pbo != m.settings.readback_pbo;
  m.settings = s;
  m.float_depth = s.allow_float_targets && m.caps.colour_buffer_float;
  m.half_accumulation = s.allow_float_targets && m.caps.blendableHalfFloat();
  if (target_change) {
    m.view_width = 0;  // rebuilt at the next render
    m.visibility_width = 0;
    m.pending[0].frame = m.pending[1].frame = -1;
  }
  if (m.model && (texture_change || target_change)) {
    m.cache.reset();
    m.selector->clearOcclusion();
    LayerCacheConfig config;
    config.budget_bytes = s.texture_budget_bytes;
    config.downscale = s.texture_downscale;
    config.depth_layers = s.visibility;
    config.depth_downscale = s.visibility_downscale;
    config.nearest = s.nearest_texels;
    m.cache = std::make_unique<KeyframeLayerCache>(m.keyframe_pinhole, m.images, config, m.caps.max_array_layers);
    // Camera table: 3 texels per layer.
    m.cameras = gl::newTexture();
    glBindTexture(GL_TEXTURE_2D, m.cameras.get());
    const int rows = (m.cache->capacity() + ibr_shaders::kCamerasPerRow - 1) / ibr_shaders::kCamerasPerRow;
    glTexStorage2D(GL_TEXTURE_2D, 1, GL_RGBA32F, 3 * ibr_shaders::kCamerasPerRow, rows);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
    if (s.visibility) {
      m.visibility_width = m.cache->depthWidth();
      m.visibility_height = m.cache->depthHeight();
      m.visibility_scratch = gl::newTexture();
      glBindTexture(GL_TEXTURE_2D, m.visibility_scratch.get());
      glTexStorage2D(GL_TEXTURE_2D, 1, m.float_depth ? GL_R32F : GL_RGBA8, m.visibility_width, m.visibility_height);
      glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
      glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
      m.visibility_fbo = gl::newFramebuffer();
      m.visibility_read_format = 0;
      m.visibility_map.resize(static_cast<size_t>(m.visibility_width) * m.visibility_height);
    }
    glBindTexture(GL_TEXTURE_2D, 0);
    gl::check("preparing the keyframe camera table");
  }
}

void IbrRenderer::setModel(const TexturedModel& model, std::shared_ptr<KeyframeImageSource> images) {
  const auto bad = [](const std::string& what) { throw std::invalid_argument("cannot render the model: " + what); };
  const size_t n = model.vertices.size();
  if (n == 0 || model.triangles.empty()) bad("it has no triangles");
  if (model.keyframes.empty()) bad("it has no keyframes");
  for (size_t t = 0; t < model.triangles.size(); ++t)
    for (uint32_t v : model.triangles[t])
      if (v >= n) bad("triangle " + std::to_string(t) + " uses vertex " + std::to_string(v) + " of " + std::to_string(n));
  for (size_t v = 0; v < n; ++v)
    if (!model.vertices[v].allFinite()) bad("vertex " + std::to_string(v) + " is not finite");
  if (!model.colour_ratios.empty() && model.colour_ratios.size() != n)
    bad(std::to_string(model.colour_ratios.size()) + " colour ratios for " + std::to_string(n) + " vertices");
  const std::vector<TriangleFan>* fans = &model.fans;
  std::vector<TriangleFan> built;
  if (model.fans.empty()) {
    built = buildTriangleFans(model.triangles, n);
    fans = &built;
  } else if (model.fans.size() != n) {
    bad(std::to_string(model.fans.size()) + " triangle fans for " + std::to_string(n) + " vertices");
  }
  std::vector<SelectorCamera> cameras;
  std::vector<CameraIntrinsics> pinhole;
  std::vector<Rows3x4> projection;
  std::vector<WorldToCamera> poses;
  for (size_t i = 0; i < model.keyframes.size(); ++i) {
    const Keyframe& kf = model.keyframes[i];
    if (const std::string why = kf.intrinsics.validationError(); !why.empty()) bad("keyframe " + std::to_string(i) + ": " + why);
    if (!kf.pose.isFinite() || !kf.pose.isRigid(1e-4)) bad("keyframe " + std::to_string(i) + " has no rigid pose");
    pinhole.push_back(kf.intrinsics.withoutDistortion());
    cameras.push_back({kf.pose, pinhole.back()});
    projection.push_back(textureProjection(kf.pose, pinhole.back()));
    poses.push_back(kf.pose);
  }
  auto selector = std::make_unique<FanCameraSelector>(model.vertices, *fans, cameras);

  Impl& m = *impl_;
  m.cache.reset();
  m.model = &model;
  m.own_fans = std::move(built);
  if (model.fans.empty()) fans = &m.own_fans;
  m.images = images ? std::move(images) : std::make_shared<ModelKeyframeImages>(model);
  m.keyframe_pinhole = std::move(pinhole);
  m.keyframe_projection = std::move(projection);
  m.keyframe_pose = std::move(poses);
  m.vertices = model.vertices;
  m.selector = std::move(selector);

  Eigen::Vector3f lo = model.vertices[0], hi = model.vertices[0];
  for (const auto& v : model.vertices) lo = lo.cwiseMin(v), hi = hi.cwiseMax(v);
  m.sphere_centre = (lo + hi) / 2;
  m.sphere_radius = 0;
  for (const auto& v : model.vertices) m.sphere_radius = std::max(m.sphere_radius, (v - m.sphere_centre).norm());
  m.sphere_radius = std::max(m.sphere_radius * 1.01f, 1e-6f);
  float far = 0;
  for (const WorldToCamera& pose : m.keyframe_pose)
    far = std::max(far, (pose.cameraCentre().cast<float>() - m.sphere_centre).norm() + m.sphere_radius);
  m.depth_scale = far * 1.01f;

  // Triangle vertices (depth pass, flat pass, single pass) and fan vertices (fan pass), each
  // triangle's corners in the same order in both so that both rasterise to the same depth.
  std::vector<TriangleVertex> tri;
  tri.reserve(model.triangles.size() * 3);
  for (const Triangle& t : model.triangles)
    for (int c = 0; c < 3; ++c) {
      TriangleVertex v{};
      const Eigen::Vector3f& p = model.vertices[t[c]];
      v.position[0] = p.x(), v.position[1] = p.y(), v.position[2] = p.z();
      v.vertex = static_cast<int32_t>(t[c]);
      for (int k = 0; k < 3; ++k) v.fans[k] = static_cast<int32_t>(t[k]);
      v.bary[c] = 1.0f;
      tri.push_back(v);
    }
  std::vector<FanVertex> fan;
  for (size_t f = 0; f < n; ++f)
    for (uint32_t ti : (*fans)[f].triangles) {
      const Triangle& t = model.triangles.at(ti);
      for (int c = 0; c < 3; ++c) {
        FanVertex v{};
        const Eigen::Vector3f& p = model.vertices[t[c]];
        v.position[0] = p.x(), v.position[1] = p.y(), v.position[2] = p.z();
        v.vertex = static_cast<int32_t>(t[c]);
        v.fan = static_cast<int32_t>(f);
        v.hat = t[c] == f ? 1.0f : 0.0f;
        fan.push_back(v);
      }
    }
  m.triangle_vertices = static_cast<GLsizei>(tri.size());
  m.fan_vertices = static_cast<GLsizei>(fan.size());
  m.triangle_fans.clear();
  for (const Triangle& t : model.triangles)
    m.triangle_fans.push_back({static_cast<int32_t>(t[0]), static_cast<int32_t>(t[1]), static_cast<int32_t>(t[2])});
  m.group_index_data.assign(tri.size(), 0);
  m.triangle_group.assign(model.triangles.size(), 0);

  m.triangle_vao = gl::newVertexArray();
  m.triangle_vbo = gl::newBuffer();
  glBindVertexArray(m.triangle_vao.get());
  glBindBuffer(GL_ARRAY_BUFFER, m.triangle_vbo.get());
  glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(tri.size() * sizeof(TriangleVertex)), tri.data(), GL_STATIC_DRAW);
  glEnableVertexAttribArray(0);
  glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, sizeof(TriangleVertex), reinterpret_cast<void*>(offsetof(TriangleVertex, position)));
  glEnableVertexAttribArray(1);
  glVertexAttribIPointer(1, 1, GL_INT, sizeof(TriangleVertex), reinterpret_cast<void*>(offsetof(TriangleVertex, vertex)));
  glEnableVertexAttribArray(2);
  glVertexAttribIPointer(2, 3, GL_INT, sizeof(TriangleVertex), reinterpret_cast<void*>(offsetof(TriangleVertex, fans)));
  glEnableVertexAttribArray(3);
  glVertexAttribPointer(3, 3, GL_FLOAT, GL_FALSE, sizeof(TriangleVertex), reinterpret_cast<void*>(offsetof(TriangleVertex, bary)));
  m.group_indices = gl::newBuffer();
  glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, m.group_indices.get());  // part of the triangle VAO's state
  glBufferData(GL_ELEMENT_ARRAY_BUFFER, static_cast<GLsizeiptr>(tri.size() * sizeof(uint32_t)), nullptr, GL_DYNAMIC_DRAW);

  m.fan_vao = gl::newVertexArray();
  m.fan_vbo = gl::newBuffer();
  glBindVertexArray(m.fan_vao.get());
  glBindBuffer(GL_ARRAY_BUFFER, m.fan_vbo.get());
  glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(fan.size() * sizeof(FanVertex)), fan.data(), GL_STATIC_DRAW);
  glEnableVertexAttribArray(0);
  glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, sizeof(FanVertex), reinterpret_cast<void*>(offsetof(FanVertex, position)));
  glEnableVertexAttribArray(1);
  glVertexAttribIPointer(1, 1, GL_INT, sizeof(FanVertex), reinterpret_cast<void*>(offsetof(FanVertex, vertex)));
  glEnableVertexAttribArray(2);
  glVertexAttribIPointer(2, 1, GL_INT, sizeof(FanVertex), reinterpret_cast<void*>(offsetof(FanVertex, fan)));
  glEnableVertexAttribArray(3);
  glVertexAttribPointer(3, 1, GL_FLOAT, GL_FALSE, sizeof(FanVertex), reinterpret_cast<void*>(offsetof(FanVertex, hat)));
  glBindVertexArray(0);
  glBindBuffer(GL_ARRAY_BUFFER, 0);

  // Lookup table (room for the largest k) and colour ratios.
  m.lut_rows = static_cast<int>((n * kMaxBlendCameras + ibr_shaders::kLutWidth - 1) / ibr_shaders::kLutWidth);
  m.lut = gl::newTexture();
  glBindTexture(GL_TEXTURE_2D, m.lut.get());
  glTexStorage2D(GL_TEXTURE_2D, 1, GL_RG32F, ibr_shaders::kLutWidth, m.lut_rows);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
  m.lut_data.assign(static_cast<size_t>(ibr_shaders::kLutWidth) * m.lut_rows * 2, 0.0f);
  m.ratios = gl::newTexture();
  glBindTexture(GL_TEXTURE_2D, m.ratios.get());
  glTexStorage2D(GL_TEXTURE_2D, 1, GL_RGBA32F, ibr_shaders::kRatioWidth,
                 static_cast<GLsizei>((n + ibr_shaders::kRatioWidth - 1) / ibr_shaders::kRatioWidth));
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
  glBindTexture(GL_TEXTURE_2D, 0);
  gl::check("uploading the model geometry");
  setColourRatios(model.colour_ratios);

  const RenderSettings keep = m.settings;
  m.cache.reset();
  setSettings(keep);  // builds the keyframe cache for this model
}

void IbrRenderer::setColourRatios(const std::vector<ColourRatio>& ratios) {
  Impl& m = *impl_;
  if (!m.model) throw std::logic_error("setColourRatios before setModel");
  const size_t n = m.vertices.size();
  if (!ratios.empty() && ratios.size() != n)
    throw std::invalid_argument(std::to_string(ratios.size()) + " colour ratios for " + std::to_string(n) + " vertices");
  const int rows = static_cast<int>((n + ibr_shaders::kRatioWidth - 1) / ibr_shaders::kRatioWidth);
  std::vector<float>& data = m.ratio_data;  // kept: this runs every frame
  data.assign(static_cast<size_t>(ibr_shaders::kRatioWidth) * rows * 4, 1.0f);
  for (size_t v = 0; v < ratios.size(); ++v)
    for (int c = 0; c < 3; ++c) data[v * 4 + c] = ratios[v][c];
  glBindTexture(GL_TEXTURE_2D, m.ratios.get());
  glPixelStorei(GL_UNPACK_ALIGNMENT, 4);
  glTexSubImage2D(GL_TEXTURE_2D, 0, 0, 0, ibr_shaders::kRatioWidth, rows, GL_RGBA, GL_FLOAT, data.data());
  glBindTexture(GL_TEXTURE_2D, 0);
  gl::check("uploading colour ratios");
}

namespace {

// Near and far planes that hold the model's bounding sphere for a camera at `pose`.
std::pair<float, float> depthRange(const WorldToCamera& pose, const Eigen::Vector3f& centre, float radius, float far_limit) {
  const float z = pose.rotation.row(2).transpose().cast<float>().dot(centre) + static_cast<float>(pose.translation.z());
  float far = far_limit > 0 ? far_limit : (z + radius) * 1.01f;
  if (far <= 0) far = 1;
  const float near = std::max((z - radius) * 0.99f, far * 1e-4f);
  return {near, far};
}

Eigen::Vector4f zRow(const WorldToCamera& pose) {
  return Eigen::Vector4f(static_cast<float>(pose.rotation(2, 0)), static_cast<float>(pose.rotation(2, 1)),
                         static_cast<float>(pose.rotation(2, 2)), static_cast<float>(pose.translation.z()));
}

// Reads the bound read framebuffer's current read buffer as floats: RED/FLOAT when the driver
// offers it, else RGBA/FLOAT through `scratch`; RGBA8-packed depth is read as bytes directly.
void readDepthPixels(int width, int height, bool float_depth, GLenum read_format, float* out, std::vector<float>& scratch) {
  glPixelStorei(GL_PACK_ALIGNMENT, 4);
  if (!float_depth) {
    glReadPixels(0, 0, width, height, GL_RGBA, GL_UNSIGNED_BYTE, out);  // the float's four bytes
  } else if (read_format == GL_RED) {
    glReadPixels(0, 0, width, height, GL_RED, GL_FLOAT, out);
  } else {
    scratch.resize(static_cast<size_t>(width) * height * 4);
    glReadPixels(0, 0, width, height, GL_RGBA, GL_FLOAT, scratch.data());
    for (size_t i = 0; i < static_cast<size_t>(width) * height; ++i) out[i] = scratch[i * 4];
  }
}

GLenum floatReadFormat() {
  GLint format = 0, type = 0;
  glGetIntegerv(GL_IMPLEMENTATION_COLOR_READ_FORMAT, &format);
  glGetIntegerv(GL_IMPLEMENTATION_COLOR_READ_TYPE, &type);
  return format == GL_RED && type == GL_FLOAT ? GL_RED : GL_RGBA;
}

}  // namespace

// Puts the keyframes that just became resident in the camera table and, with the visibility
// test, renders their depth maps and tells the selector which vertices they cannot see.
static void placeNewKeyframes(IbrRenderer::Impl& m, const KeyframeLayerCache& cache, FanCameraSelector& selector,
                              const RenderSettings& settings, const std::vector<int>& keyframes) {
  using ibr_shaders::Kind;
  for (int keyframe : keyframes) {
    const int layer = cache.layerOf(keyframe);
    glBindTexture(GL_TEXTURE_2D, m.cameras.get());
    glTexSubImage2D(GL_TEXTURE_2D, 0, (layer % ibr_shaders::kCamerasPerRow) * 3, layer / ibr_shaders::kCamerasPerRow, 3, 1, GL_RGBA,
                    GL_FLOAT, m.keyframe_projection[keyframe].data());
    glBindTexture(GL_TEXTURE_2D, 0);
    if (!settings.visibility) continue;

    const WorldToCamera& pose = m.keyframe_pose[keyframe];
    const auto [near, far] = depthRange(pose, m.sphere_centre, m.sphere_radius, m.depth_scale);
    const Mat4 clip = clipMatrix(m.keyframe_projection[keyframe], near, far);
    glBindFramebuffer(GL_FRAMEBUFFER, m.visibility_fbo.get());
    glFramebufferTextureLayer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, cache.depthArray(), 0, layer);
    glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_TEXTURE_2D, m.visibility_scratch.get(), 0);
    const GLenum draw[] = {GL_COLOR_ATTACHMENT0};
    glDrawBuffers(1, draw);
    gl::checkFramebuffer("a keyframe depth map");
    glViewport(0, 0, m.visibility_width, m.visibility_height);
    glClearColor(0, 0, 0, 0);
    glClearDepthf(1);
    glDepthMask(GL_TRUE);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
    glEnable(GL_DEPTH_TEST);
    glDepthFunc(GL_LESS);
    glDisable(GL_BLEND);
    auto& program = m.program({Kind::Visibility, 1, false, !m.float_depth, false});
    glUseProgram(program.program.get());
    glUniformMatrix4fv(program.loc("u_view_clip"), 1, GL_FALSE, clip.data());
    const Eigen::Vector4f z = zRow(pose);
    glUniform4f(program.loc("u_view_z"), z[0], z[1], z[2], z[3]);
    glUniform1f(program.loc("u_inv_depth_scale"), 1.0f / m.depth_scale);
    glBindVertexArray(m.triangle_vao.get());
    glDrawArrays(GL_TRIANGLES, 0, m.triangle_vertices);
    glBindVertexArray(0);
    // Which vertices does this keyframe not see? The same map and tolerance as the fragments.
    glReadBuffer(GL_COLOR_ATTACHMENT0);
    if (!m.visibility_read_format) m.visibility_read_format = m.float_depth ? floatReadFormat() : GL_RGBA;
    readDepthPixels(m.visibility_width, m.visibility_height, m.float_depth, m.visibility_read_format, m.visibility_map.data(),
                    m.depth_scratch);
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    gl::check("rendering a keyframe depth map");
    const Rows3x4& q = m.keyframe_projection[keyframe];
    m.occluded.assign(m.vertices.size(), 0);
    for (size_t v = 0; v < m.vertices.size(); ++v) {
      const Eigen::Vector3f& p = m.vertices[v];
      const float zc = q[8] * p.x() + q[9] * p.y() + q[10] * p.z() + q[11];
      if (zc <= 0) continue;
      const float s = (q[0] * p.x() + q[1] * p.y() + q[2] * p.z() + q[3]) / zc;
      const float t = (q[4] * p.x() + q[5] * p.y() + q[6] * p.z() + q[7]) / zc;
      if (s < 0 || t < 0 || s > 1 || t > 1) continue;
      const int x = std::min(static_cast<int>(s * m.visibility_width), m.visibility_width - 1);
      const int y = std::min(static_cast<int>(t * m.visibility_height), m.visibility_height - 1);
      const float d = m.visibility_map[static_cast<size_t>(y) * m.visibility_width + x];
      if (d > 0 && zc > d * (1.0f + settings.visibility_tolerance)) m.occluded[v] = 1;
    }
    selector.setOccludedVertices(keyframe, m.occluded);
  }
}

namespace {

// Copies PBO slot `slot` (a finished read-back) into `out` and frees the slot.
void collectPbo(IbrRenderer::Impl& m, int slot, IbrFrame& out) {
  const int w = m.view_width / m.factor, h = m.view_height / m.factor;
  const size_t pixels = static_cast<size_t>(w) * h;
  out.colour.create(h, w, CV_8UC4);
  out.depth.create(h, w, CV_32F);
  glBindBuffer(GL_PIXEL_PACK_BUFFER, m.pbo_colour[slot].get());
  if (const void* p = glMapBufferRange(GL_PIXEL_PACK_BUFFER, 0, static_cast<GLsizeiptr>(pixels * 4), GL_MAP_READ_BIT)) {
    std::memcpy(out.colour.data, p, pixels * 4);
    glUnmapBuffer(GL_PIXEL_PACK_BUFFER);
  }
  const bool rgba_float = m.float_depth && m.depth_read_format == GL_RGBA;
  glBindBuffer(GL_PIXEL_PACK_BUFFER, m.pbo_depth[slot].get());
  if (const void* p = glMapBufferRange(GL_PIXEL_PACK_BUFFER, 0, static_cast<GLsizeiptr>(pixels * (rgba_float ? 16 : 4)), GL_MAP_READ_BIT)) {
    if (rgba_float) {
      const auto* f = static_cast<const float*>(p);
      float* d = out.depth.ptr<float>();
      for (size_t i = 0; i < pixels; ++i) d[i] = f[i * 4];
    } else {
      std::memcpy(out.depth.data, p, pixels * 4);
    }
    glUnmapBuffer(GL_PIXEL_PACK_BUFFER);
  }
  out.frame = m.pending[slot].frame;
  out.pose = m.pending[slot].pose;
  out.intrinsics = m.pending[slot].intrinsics;
  m.pending[slot].frame = -1;
}

void ensureViewTargets(IbrRenderer::Impl& m, int width, int height, int factor, bool pbo) {
  if (m.view_width == width && m.view_height == height && m.factor == factor) return;
  const auto texture = [](gl::Texture& t, GLenum format, int w, int h) {
    t = gl::newTexture();
    glBindTexture(GL_TEXTURE_2D, t.get());
    glTexStorage2D(GL_TEXTURE_2D, 1, format, w, h);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
  };
  const GLenum depth_format = m.float_depth ? GL_R32F : GL_RGBA8;
  texture(m.linear_depth, depth_format, width, height);
  texture(m.accumulated, m.half_accumulation ? GL_RGBA16F : GL_RGBA8, width, height);
  const int out_w = width / factor, out_h = height / factor;
  texture(m.resolved_colour, GL_RGBA8, out_w, out_h);
  if (factor > 1) texture(m.resolved_depth, depth_format, out_w, out_h);
  else m.resolved_depth.reset();
  glBindTexture(GL_TEXTURE_2D, 0);
  m.depth_buffer = gl::newRenderbuffer();
  glBindRenderbuffer(GL_RENDERBUFFER, m.depth_buffer.get());
  glRenderbufferStorage(GL_RENDERBUFFER, GL_DEPTH_COMPONENT24, width, height);
  glBindRenderbuffer(GL_RENDERBUFFER, 0);

  const auto framebuffer = [](gl::Framebuffer& f, GLuint colour0, GLuint colour1, GLuint depth, const char* what) {
    f = gl::newFramebuffer();
    glBindFramebuffer(GL_FRAMEBUFFER, f.get());
    glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_TEXTURE_2D, colour0, 0);
    if (colour1) glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT1, GL_TEXTURE_2D, colour1, 0);
    if (depth) glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, depth);
    const GLenum both[] = {GL_COLOR_ATTACHMENT0, GL_COLOR_ATTACHMENT1};
    glDrawBuffers(colour1 ? 2 : 1, both);
    gl::checkFramebuffer(what);
  };
  // Pre-pass: z-buffer (and linear depth for the fan passes). Colour passes: the fans accumulate
  // into `accumulated`; the single pass and the flat floor write their final colour and linear
  // depth together, into the read-back target when it is full size (`direct`), else into
  // `accumulated` for the resolve pass to shrink.
  framebuffer(m.depth_fbo, m.linear_depth.get(), 0, m.depth_buffer.get(), "the depth pre-pass");
  framebuffer(m.accumulate_fbo, m.accumulated.get(), m.linear_depth.get(), m.depth_buffer.get(), "the colour pass");
  if (factor == 1) framebuffer(m.direct_fbo, m.resolved_colour.get(), m.linear_depth.get(), m.depth_buffer.get(), "the direct colour pass");
  else m.direct_fbo.reset();
  framebuffer(m.resolve_fbo, m.resolved_colour.get(), factor > 1 ? m.resolved_depth.get() : 0, 0, "the resolve pass");
  // How this driver reads a float colour target.
  m.depth_read_format = GL_RGBA;
  if (m.float_depth) {
    glBindFramebuffer(GL_READ_FRAMEBUFFER, factor > 1 ? m.resolve_fbo.get() : m.depth_fbo.get());
    glReadBuffer(factor > 1 ? GL_COLOR_ATTACHMENT1 : GL_COLOR_ATTACHMENT0);
    m.depth_read_format = floatReadFormat();
  }
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  if (pbo) {
    const size_t pixels = static_cast<size_t>(out_w) * out_h;
    const size_t depth_bytes = pixels * (m.float_depth && m.depth_read_format == GL_RGBA ? 16 : 4);
    for (int slot = 0; slot < 2; ++slot) {
      m.pbo_colour[slot] = gl::newBuffer();
      glBindBuffer(GL_PIXEL_PACK_BUFFER, m.pbo_colour[slot].get());
      glBufferData(GL_PIXEL_PACK_BUFFER, static_cast<GLsizeiptr>(pixels * 4), nullptr, GL_STREAM_READ);
      m.pbo_depth[slot] = gl::newBuffer();
      glBindBuffer(GL_PIXEL_PACK_BUFFER, m.pbo_depth[slot].get());
      glBufferData(GL_PIXEL_PACK_BUFFER, static_cast<GLsizeiptr>(depth_bytes), nullptr, GL_STREAM_READ);
      m.pending[slot].frame = -1;
    }
    glBindBuffer(GL_PIXEL_PACK_BUFFER, 0);
  }
  gl::check("creating the view targets");
  m.view_width = width, m.view_height = height, m.factor = factor;
}

void checkView(const CameraIntrinsics& view, int factor) {
  if (const std::string why = view.validationError(); !why.empty()) throw std::invalid_argument("render view: " + why);
  if (view.hasDistortion()) throw std::invalid_argument("render view must be a pinhole camera (pass intrinsics.withoutDistortion())");
  if (view.width % factor || view.height % factor)
    throw std::invalid_argument("render view " + std::to_string(view.width) + "x" + std::to_string(view.height) +
                                " is not divisible by the read-back downscale " + std::to_string(factor));
}

void setDrawBuffers(bool colour0, bool colour1) {
  const GLenum buffers[] = {GLenum(colour0 ? GL_COLOR_ATTACHMENT0 : GL_NONE), GLenum(colour1 ? GL_COLOR_ATTACHMENT1 : GL_NONE)};
  glDrawBuffers(2, buffers);
}

// The depth pre-pass: every triangle into the z-buffer, and for the fan passes (which blend, so
// cannot write depth themselves) the linear depth too.
void depthPrePass(IbrRenderer::Impl& m, const Mat4& clip, const Eigen::Vector4f& z_row, bool linear_depth) {
  using ibr_shaders::Kind;
  glBindFramebuffer(GL_FRAMEBUFFER, m.depth_fbo.get());
  const GLenum buffer = linear_depth ? GL_COLOR_ATTACHMENT0 : GL_NONE;
  glDrawBuffers(1, &buffer);
  glViewport(0, 0, m.view_width, m.view_height);
  glClearColor(0, 0, 0, 0);
  glClearDepthf(1);
  glDepthMask(GL_TRUE);
  glClear((linear_depth ? GL_COLOR_BUFFER_BIT : 0) | GL_DEPTH_BUFFER_BIT);
  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_LESS);
  glDisable(GL_BLEND);
  glDisable(GL_CULL_FACE);
  auto& program = m.program({Kind::Depth, 1, false, !m.float_depth, false});
  glUseProgram(program.program.get());
  glUniformMatrix4fv(program.loc("u_view_clip"), 1, GL_FALSE, clip.data());
  glUniform4f(program.loc("u_view_z"), z_row[0], z_row[1], z_row[2], z_row[3]);
  glBindVertexArray(m.triangle_vao.get());
  glDrawArrays(GL_TRIANGLES, 0, m.triangle_vertices);
}

// Colour only where a fragment's depth equals the pre-pass's (the section 3.4 occlusion check,
// with no polygon sorting). `direct`: into the read-back target.
void beginColourPass(IbrRenderer::Impl& m, bool fans, bool direct) {
  glBindFramebuffer(GL_FRAMEBUFFER, direct ? m.direct_fbo.get() : m.accumulate_fbo.get());
  setDrawBuffers(true, !fans);
  glClearColor(0, 0, 0, 0);
  glClear(GL_COLOR_BUFFER_BIT);
  glDepthFunc(GL_LEQUAL);
  glDepthMask(GL_FALSE);
}

void resolvePass(IbrRenderer::Impl& m) {
  using ibr_shaders::Kind;
  glDisable(GL_DEPTH_TEST);
  glDisable(GL_BLEND);
  glBindFramebuffer(GL_FRAMEBUFFER, m.resolve_fbo.get());
  setDrawBuffers(true, m.factor > 1);
  glViewport(0, 0, m.view_width / m.factor, m.view_height / m.factor);
  auto& program = m.program({Kind::Resolve, 1, false, !m.float_depth, m.factor > 1});
  glUseProgram(program.program.get());
  glUniform1i(program.loc("u_factor"), m.factor);
  glActiveTexture(GL_TEXTURE5);
  glBindTexture(GL_TEXTURE_2D, m.accumulated.get());
  glActiveTexture(GL_TEXTURE6);
  glBindTexture(GL_TEXTURE_2D, m.linear_depth.get());
  glBindVertexArray(m.empty_vao.get());
  glDrawArrays(GL_TRIANGLES, 0, 3);
  glBindVertexArray(0);
}

void readBack(IbrRenderer::Impl& m, bool pbo, const WorldToCamera& pose, const CameraIntrinsics& view, IbrFrame& out) {
  const int w = m.view_width / m.factor, h = m.view_height / m.factor;
  const CameraIntrinsics out_intrinsics = m.factor > 1 ? view.resized(w, h) : view;
  // The colour is in resolved_colour (the resolve's or the direct pass's target); the depth in
  // linear_depth at full size, else in resolved_depth.
  const auto bind_colour_source = [&] {
    glBindFramebuffer(GL_READ_FRAMEBUFFER, m.resolve_fbo.get());
    glReadBuffer(GL_COLOR_ATTACHMENT0);
  };
  const auto bind_depth_source = [&] {
    glBindFramebuffer(GL_READ_FRAMEBUFFER, m.factor > 1 ? m.resolve_fbo.get() : m.depth_fbo.get());
    glReadBuffer(m.factor > 1 ? GL_COLOR_ATTACHMENT1 : GL_COLOR_ATTACHMENT0);
  };
  glPixelStorei(GL_PACK_ALIGNMENT, 4);
  if (!pbo) {
    out.colour.create(h, w, CV_8UC4);
    out.depth.create(h, w, CV_32F);
    bind_colour_source();
    glReadPixels(0, 0, w, h, GL_RGBA, GL_UNSIGNED_BYTE, out.colour.data);
    bind_depth_source();
    readDepthPixels(w, h, m.float_depth, m.depth_read_format, out.depth.ptr<float>(), m.depth_scratch);
    glBindFramebuffer(GL_READ_FRAMEBUFFER, 0);
    out.frame = m.frame_count;
    out.pose = pose;
    out.intrinsics = out_intrinsics;
    gl::check("reading back the IBR image");
    return;
  }
  // Double-buffered PBOs: start this frame's transfer, then collect the previous one.
  const int slot = static_cast<int>(m.frame_count % 2), previous = 1 - slot;
  const GLenum depth_format = !m.float_depth ? GL_RGBA : m.depth_read_format;
  const GLenum depth_type = !m.float_depth ? GL_UNSIGNED_BYTE : GL_FLOAT;
  bind_colour_source();
  glBindBuffer(GL_PIXEL_PACK_BUFFER, m.pbo_colour[slot].get());
  glReadPixels(0, 0, w, h, GL_RGBA, GL_UNSIGNED_BYTE, nullptr);
  bind_depth_source();
  glBindBuffer(GL_PIXEL_PACK_BUFFER, m.pbo_depth[slot].get());
  glReadPixels(0, 0, w, h, depth_format, depth_type, nullptr);
  glBindFramebuffer(GL_READ_FRAMEBUFFER, 0);
  m.pending[slot] = {m.frame_count, pose, out_intrinsics};
  out.frame = -1;
  if (m.pending[previous].frame >= 0) collectPbo(m, previous, out);
  glBindBuffer(GL_PIXEL_PACK_BUFFER, 0);
  gl::check("reading back the IBR image through PBOs");
}

// Counts each triangle's distinct cameras the way the single-pass vertex shader merges them (the
// three fans' entries in order, distinct by layer, at most `most_distinct`), and uploads the
// triangles' vertex indices grouped by that count (a counting sort).
void groupTrianglesByCameraCount(IbrRenderer::Impl& m, int k, int most_distinct) {
  m.group_size.fill(0);
  const size_t triangles = m.triangle_fans.size();
  for (size_t t = 0; t < triangles; ++t) {
    float layers[3 * kMaxBlendCameras];
    int count = 0;
    for (int32_t fan : m.triangle_fans[t])
      for (int j = 0; j < k; ++j) {
        const float layer = m.lut_data[2 * (static_cast<size_t>(fan) * k + j)];
        if (layer < 0 || count == most_distinct || std::find(layers, layers + count, layer) != layers + count) continue;
        layers[count++] = layer;
      }
    m.triangle_group[t] = static_cast<uint8_t>(count);
    ++m.group_size[count];
  }
  int start = 0;
  for (int count = 0; count <= most_distinct; ++count) {
    m.group_start[count] = start;
    start += m.group_size[count];
  }
  std::array<int, 3 * kMaxBlendCameras + 2> next = m.group_start;
  for (size_t t = 0; t < triangles; ++t) {
    const size_t slot = static_cast<size_t>(next[m.triangle_group[t]]++) * 3;
    for (uint32_t c = 0; c < 3; ++c) m.group_index_data[slot + c] = static_cast<uint32_t>(3 * t + c);
  }
  glBindVertexArray(m.triangle_vao.get());  // the index buffer is this VAO's
  glBufferSubData(GL_ELEMENT_ARRAY_BUFFER, 0, static_cast<GLsizeiptr>(m.group_index_data.size() * sizeof(uint32_t)),
                  m.group_index_data.data());
  glBindVertexArray(0);
}

}  // namespace

void IbrRenderer::render(const WorldToCamera& pose, const CameraIntrinsics& view, IbrFrame& out) {
  using ibr_shaders::Kind;
  Impl& m = *impl_;
  if (!m.model) throw std::logic_error("IbrRenderer::render before setModel");
  checkView(view, m.settings.readback_downscale);
  const RenderSettings& s = m.settings;
  m.stats = {};

  // Stream: keyframe layers the loader has ready (bounded; never waits).
  auto t = Clock::now();
  const std::vector<int>& uploaded = m.cache->upload(s.max_uploads_per_frame);
  m.stats.uploads = static_cast<int>(uploaded.size());
  placeNewKeyframes(m, *m.cache, *m.selector, s, uploaded);
  m.stats.stream_ms = msSince(t);

  // Weights: top-k cameras per fan among the resident ones; ask for the rest.
  t = Clock::now();
  SelectionConfig config{s.k, s.weights, s.exhaustive_weights, std::max(8, m.selector->fanCount() / 8)};
  m.selector->select(pose, view, config, &m.cache->residentMask(), m.table);
  m.cache->request(m.selector->wanted());
  m.stats.selection = m.selector->stats();
  m.stats.weights_ms = msSince(t);

  // The k x N lookup table: (layer, weight) per entry.
  t = Clock::now();
  const size_t entries = static_cast<size_t>(m.table.fans) * m.table.k;
  for (size_t i = 0; i < entries; ++i) {
    const int32_t camera = m.table.camera[i];
    m.lut_data[2 * i] = camera >= 0 ? static_cast<float>(m.cache->layerOf(camera)) : -1.0f;
    m.lut_data[2 * i + 1] = camera >= 0 ? m.table.weight[i] : 0.0f;
  }
  const int rows = static_cast<int>((entries + ibr_shaders::kLutWidth - 1) / ibr_shaders::kLutWidth);
  glBindTexture(GL_TEXTURE_2D, m.lut.get());
  glPixelStorei(GL_UNPACK_ALIGNMENT, 4);
  glTexSubImage2D(GL_TEXTURE_2D, 0, 0, 0, ibr_shaders::kLutWidth, rows, GL_RG, GL_FLOAT, m.lut_data.data());
  glBindTexture(GL_TEXTURE_2D, 0);
  const bool fans = s.blend == BlendMode::Fans;
  const int most_distinct = ibr_shaders::singlePassDistinct(s.k, m.caps.max_varying_vectors);
  if (!fans) groupTrianglesByCameraCount(m, s.k, most_distinct);
  if (s.finish_stages) glFinish();
  m.stats.lut_ms = msSince(t);

  // Draw: depth pre-pass, colour, resolve when needed.
  t = Clock::now();
  ensureViewTargets(m, view.width, view.height, s.readback_downscale, s.readback_pbo);
  const Rows3x4 q = textureProjection(pose, view);
  const auto [near, far] = depthRange(pose, m.sphere_centre, m.sphere_radius, 0);
  const Mat4 clip = clipMatrix(q, near, far);
  const Eigen::Vector4f z_row = zRow(pose);
  const bool direct = !fans && m.factor == 1;
  depthPrePass(m, clip, z_row, fans);
  beginColourPass(m, fans, direct);
  const auto use_program = [&](Kind kind, int distinct) {
    auto& program = m.program({kind, s.k, s.visibility, !m.float_depth, false, direct, distinct});
    glUseProgram(program.program.get());
    glUniformMatrix4fv(program.loc("u_view_clip"), 1, GL_FALSE, clip.data());
    if (kind == Kind::SinglePass) glUniform4f(program.loc("u_view_z"), z_row[0], z_row[1], z_row[2], z_row[3]);
    if (s.visibility) {
      glUniform1f(program.loc("u_depth_scale"), m.depth_scale);
      glUniform1f(program.loc("u_visibility_tolerance"), s.visibility_tolerance);
    }
  };
  const std::pair<GLenum, GLuint> textures[] = {{GL_TEXTURE_2D, m.lut.get()},
                                                {GL_TEXTURE_2D, m.cameras.get()},
                                                {GL_TEXTURE_2D, m.ratios.get()},
                                                {GL_TEXTURE_2D_ARRAY, m.cache->colourArray()},
                                                {GL_TEXTURE_2D_ARRAY, m.cache->depthArray()}};
  for (int unit = 0; unit < 5; ++unit) {
    glActiveTexture(GL_TEXTURE0 + unit);
    glBindTexture(textures[unit].first, textures[unit].second);
  }
  if (fans) {
    use_program(Kind::Fans, 0);
    glEnable(GL_BLEND);
    glBlendFunc(GL_ONE, GL_ONE);
    glBindVertexArray(m.fan_vao.get());
    glDrawArrays(GL_TRIANGLES, 0, m.fan_vertices);
  } else {
    // One draw per group of triangles with the same number of distinct cameras (see Impl).
    // Every count's shader is built on first use of the single pass (35-50 ms each on llvmpipe),
    // so that a count seen for the first time later does not stall that frame.
    for (int count = 0; count <= most_distinct; ++count)
      m.program({Kind::SinglePass, s.k, s.visibility, !m.float_depth, false, direct, count});
    glBindVertexArray(m.triangle_vao.get());
    for (int count = 0; count <= most_distinct; ++count) {
      if (m.group_size[count] == 0) continue;
      use_program(Kind::SinglePass, count);
      glDrawElements(GL_TRIANGLES, 3 * m.group_size[count], GL_UNSIGNED_INT,
                     reinterpret_cast<const void*>(static_cast<uintptr_t>(m.group_start[count]) * 3 * sizeof(uint32_t)));
    }
  }
  glBindVertexArray(0);
  glDisable(GL_BLEND);
  glDisable(GL_DEPTH_TEST);
  if (!direct) resolvePass(m);
  if (s.finish_stages) glFinish();
  gl::check("drawing the IBR image");
  m.stats.draw_ms = msSince(t);

  t = Clock::now();
  readBack(m, s.readback_pbo, pose, view, out);
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  m.stats.readback_ms = msSince(t);
  ++m.frame_count;
}

void IbrRenderer::renderFlat(const WorldToCamera& pose, const CameraIntrinsics& view, IbrFrame& out) {
  using ibr_shaders::Kind;
  Impl& m = *impl_;
  if (!m.model) throw std::logic_error("IbrRenderer::renderFlat before setModel");
  checkView(view, m.settings.readback_downscale);
  m.stats = {};
  auto t = Clock::now();
  ensureViewTargets(m, view.width, view.height, m.settings.readback_downscale, m.settings.readback_pbo);
  const Rows3x4 q = textureProjection(pose, view);
  const auto [near, far] = depthRange(pose, m.sphere_centre, m.sphere_radius, 0);
  const Mat4 clip = clipMatrix(q, near, far);
  const Eigen::Vector4f z_row = zRow(pose);
  const bool direct = m.factor == 1;
  depthPrePass(m, clip, z_row, false);
  beginColourPass(m, false, direct);
  auto& program = m.program({Kind::Flat, 1, false, !m.float_depth, false, direct});
  glUseProgram(program.program.get());
  glUniformMatrix4fv(program.loc("u_view_clip"), 1, GL_FALSE, clip.data());
  glUniform4f(program.loc("u_view_z"), z_row[0], z_row[1], z_row[2], z_row[3]);
  glUniform3f(program.loc("u_colour"), 0.5f, 0.6f, 0.7f);
  glBindVertexArray(m.triangle_vao.get());
  glDrawArrays(GL_TRIANGLES, 0, m.triangle_vertices);
  glBindVertexArray(0);
  glDisable(GL_DEPTH_TEST);
  if (!direct) resolvePass(m);
  if (m.settings.finish_stages) glFinish();
  gl::check("drawing the flat floor");
  m.stats.draw_ms = msSince(t);
  t = Clock::now();
  readBack(m, m.settings.readback_pbo, pose, view, out);
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  m.stats.readback_ms = msSince(t);
  ++m.frame_count;
}

void IbrRenderer::flush(IbrFrame& out) {
  Impl& m = *impl_;
  out.frame = -1;
  if (!m.settings.readback_pbo) return;
  const int last = static_cast<int>((m.frame_count + 1) % 2);  // the slot render() filled last
  if (m.pending[last].frame < 0) return;
  collectPbo(m, last, out);
  glBindBuffer(GL_PIXEL_PACK_BUFFER, 0);
  gl::check("collecting the last PBO read-back");
}

void IbrRenderer::prefetch(const WorldToCamera& pose, const CameraIntrinsics& view) {
  Impl& m = *impl_;
  if (!m.model) throw std::logic_error("IbrRenderer::prefetch before setModel");
  checkView(view, m.settings.readback_downscale);
  const SelectionConfig config{m.settings.k, m.settings.weights, m.settings.exhaustive_weights, 0};  // no search budget: exact
  int idle_rounds = 0;
  while (true) {
    m.selector->select(pose, view, config, &m.cache->residentMask(), m.table);
    m.cache->request(m.selector->wanted());
    m.cache->waitForLoader();
    const std::vector<int>& uploaded = m.cache->upload(INT_MAX);
    placeNewKeyframes(m, *m.cache, *m.selector, m.settings, uploaded);
    if (!uploaded.empty()) {
      idle_rounds = 0;
      continue;  // the selection may now differ (new cameras, new occlusion masks)
    }
    // Nothing new: done when nothing needed is missing, or when it cannot be had.
    if (m.selector->stats().needed_missing == 0 || ++idle_rounds >= 2) break;
  }
}

const RenderSettings& IbrRenderer::settings() const { return impl_->settings; }
const RenderStats& IbrRenderer::stats() const { return impl_->stats; }
const FanCameraTable& IbrRenderer::lastTable() const { return impl_->table; }
const FanCameraSelector* IbrRenderer::selector() const { return impl_->selector.get(); }
const KeyframeLayerCache* IbrRenderer::cache() const { return impl_->cache.get(); }
int IbrRenderer::textureLayers() const { return impl_->cache ? impl_->cache->capacity() : 0; }
size_t IbrRenderer::textureBytes() const { return impl_->cache ? impl_->cache->bytesAllocated() : 0; }

size_t IbrRenderer::framebufferBytes() const {
  const Impl& m = *impl_;
  const size_t full = static_cast<size_t>(m.view_width) * m.view_height;
  const size_t out = full / (static_cast<size_t>(m.factor) * m.factor);
  return full * (4 /*linear depth*/ + (m.half_accumulation ? 8 : 4) + 4 /*z-buffer*/) + out * (4 + (m.factor > 1 ? 4 : 0)) +
         (m.settings.readback_pbo ? 2 * out * 8 : 0);
}

RenderedView renderModelAtPose(IbrRenderer& renderer, const WorldToCamera& pose, const CameraIntrinsics& view,
                               const RenderSettings& settings) {
  if (!renderer.model()) throw std::logic_error("renderModelAtPose before IbrRenderer::setModel");
  RenderSettings direct = settings;
  direct.readback_pbo = false;
  renderer.setSettings(direct);
  renderer.prefetch(pose, view);
  IbrFrame frame;
  renderer.render(pose, view, frame);
  RenderedView result;
  cv::cvtColor(frame.colour, result.colour, cv::COLOR_BGRA2BGR);
  cv::extractChannel(frame.colour, result.coverage, 3);
  result.depth = frame.depth;
  return result;
}

}  // namespace diminish
