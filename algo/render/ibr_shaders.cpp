#include "algo/render/ibr_shaders.h"

#include <algorithm>

namespace diminish::ibr_shaders {

namespace {

std::string header(const Variant& v) {
  std::string h =
      "#version 300 es\n"
      "precision highp float;\n"
      "precision highp int;\n"
      "precision highp sampler2D;\n"
      "precision highp sampler2DArray;\n";
  h += "#define K " + std::to_string(v.k) + "\n";
  h += "#define LUT_WIDTH " + std::to_string(kLutWidth) + "\n";
  h += "#define CAMERAS_PER_ROW " + std::to_string(kCamerasPerRow) + "\n";
  h += "#define RATIO_WIDTH " + std::to_string(kRatioWidth) + "\n";
  if (v.visibility) h += "#define VISIBILITY 1\n";
  if (v.packed_depth) h += "#define PACKED_DEPTH 1\n";
  if (v.resolve_depth) h += "#define RESOLVE_DEPTH 1\n";
  if (v.direct) h += "#define DIRECT 1\n";
  h += "#define U " + std::to_string(v.distinct) + "\n";
  return h;
}

// Linear depth in a colour target: R32F when the driver can render floats, else the float's bits
// in RGBA8 (lossless: the CPU reads the four bytes back as the float).
const char* kDepthCodec = R"(
vec4 encodeDepth(float d) {
#ifdef PACKED_DEPTH
  uint b = floatBitsToUint(d);
  return vec4(float(b & 255u), float((b >> 8) & 255u), float((b >> 16) & 255u), float(b >> 24)) / 255.0;
#else
  return vec4(d, 0.0, 0.0, 0.0);
#endif
}
float decodeDepth(vec4 c) {
#ifdef PACKED_DEPTH
  uvec4 b = uvec4(c * 255.0 + 0.5);
  return uintBitsToFloat(b.r | (b.g << 8) | (b.b << 16) | (b.a << 24));
#else
  return c.r;
#endif
}
)";

// The colour passes that need no resolve (single pass, flat) write the colour and the linear depth
// together: DIRECT, the final B G R A bytes (OpenCV's order; A = coverage); otherwise R G B with
// A = coverage into the target that the resolve pass shrinks.
const char* kFinalOutputs = R"(
layout(location = 0) out vec4 o_colour;
layout(location = 1) out vec4 o_depth;
void writeFinal(vec3 rgb, bool covered, float depth) {
#ifdef DIRECT
  o_colour = covered ? vec4(rgb.bgr, 1.0) : vec4(0.0);
#else
  o_colour = covered ? vec4(rgb, 1.0) : vec4(0.0);
#endif
  o_depth = encodeDepth(depth);
}
)";

// What the textured passes' vertex shaders share: the lookup table (per fan: K entries of layer,
// weight), the camera table (per layer: the 3 rows of the keyframe's world -> texture
// projection) and the per-vertex colour ratios.
const char* kTexturedVertexCommon = R"(
uniform mat4 u_view_clip;
uniform sampler2D u_lut;
uniform sampler2D u_cameras;
uniform sampler2D u_ratios;
invariant gl_Position;

vec2 lutEntry(int fan, int j) {
  int i = fan * K + j;
  return texelFetch(u_lut, ivec2(i % LUT_WIDTH, i / LUT_WIDTH), 0).xy;
}
// (s z, t z, z) of world point X in the keyframe at `layer`: s, t are its texture coordinates.
vec3 projectInto(int layer, vec4 X) {
  ivec2 base = ivec2((layer % CAMERAS_PER_ROW) * 3, layer / CAMERAS_PER_ROW);
  return vec3(dot(texelFetch(u_cameras, base, 0), X),
              dot(texelFetch(u_cameras, base + ivec2(1, 0), 0), X),
              dot(texelFetch(u_cameras, base + ivec2(2, 0), 0), X));
}
vec3 colourRatio(int v) {
  return texelFetch(u_ratios, ivec2(v % RATIO_WIDTH, v / RATIO_WIDTH), 0).rgb;
}
)";

// The textured passes' fragment side: one camera's contribution, dropped where the camera does
// not see the point (behind it, outside its image, or, with the visibility test, occluded).
const char* kTexturedFragmentCommon = R"(
uniform sampler2DArray u_images;
#ifdef VISIBILITY
uniform sampler2DArray u_depths;        // keyframe depth maps: camera z / u_depth_scale
uniform float u_depth_scale;
uniform float u_visibility_tolerance;
#endif

// The colour camera `layer` sees at this point, when it sees it (q: projectInto of the point).
bool sampleCamera(vec3 q, float layer, out vec3 rgb) {
  rgb = vec3(0.0);
  if (q.z <= 0.0) return false;
  vec2 st = q.xy / q.z;
  if (st.x < 0.0 || st.y < 0.0 || st.x > 1.0 || st.y > 1.0) return false;
  vec3 at = vec3(st, layer);
#ifdef VISIBILITY
  if (q.z > texture(u_depths, at).r * u_depth_scale * (1.0 + u_visibility_tolerance)) return false;
#endif
  rgb = texture(u_images, at).rgb;
  return true;
}

void addCamera(vec4 projected, int layer, inout vec3 sum, inout float weight_sum) {
  vec3 rgb;
  if (projected.w <= 0.0 || !sampleCamera(projected.xyz, float(layer), rgb)) return;
  sum += projected.w * rgb;
  weight_sum += projected.w;
}
)";

}  // namespace

int singlePassDistinct(int k, int max_varying_vectors) {
  // Rows: a vec3 and a flat vec4 per camera, plus bary, ratio and depth (two rows).
  const int exact = 3 * k;
  return 2 * exact + 2 <= max_varying_vectors ? exact : std::min(exact, 6);
}

std::string vertexSource(const Variant& v) {
  std::string s = header(v);
  switch (v.kind) {
    case Kind::Depth:
    case Kind::Visibility:
    case Kind::Flat:
      s += R"(
layout(location = 0) in vec3 a_position;
uniform mat4 u_view_clip;
uniform vec4 u_view_z;  // world -> camera z
out float v_depth;
invariant gl_Position;
void main() {
  vec4 X = vec4(a_position, 1.0);
  gl_Position = u_view_clip * X;
  v_depth = dot(u_view_z, X);
}
)";
      break;
    case Kind::Fans:
      s += kTexturedVertexCommon;
      s += R"(
layout(location = 0) in vec3 a_position;
layout(location = 1) in int a_vertex;
layout(location = 2) in int a_fan;
layout(location = 3) in float a_hat;   // 1 at the fan's shared vertex, 0 on its rim
out vec4 v_projected[K];               // xyz: projectInto, w: the camera's weight in this fan
flat out ivec4 v_layer;
out float v_hat;
out vec3 v_ratio;
void main() {
  vec4 X = vec4(a_position, 1.0);
  gl_Position = u_view_clip * X;
  ivec4 layers = ivec4(-1);
  for (int j = 0; j < K; ++j) {
    vec2 e = lutEntry(a_fan, j);
    int layer = int(e.x);
    layers[j] = layer;
    v_projected[j] = layer >= 0 ? vec4(projectInto(layer, X), e.y) : vec4(0.0);
  }
  v_layer = layers;
  v_hat = a_hat;
  v_ratio = colourRatio(a_vertex);
}
)";
      break;
    case Kind::SinglePass:
      s += kTexturedVertexCommon;
      s += R"(
layout(location = 0) in vec3 a_position;
layout(location = 1) in int a_vertex;
layout(location = 2) in ivec3 a_fans;  // the fans of the triangle's three corners
layout(location = 3) in vec3 a_bary;   // this corner's one-hot barycentric coordinate
uniform vec4 u_view_z;                 // world -> camera z
// The distinct cameras of the triangle's three fans (they share most): each is sampled once per
// fragment. U is how many this draw's triangles have (the renderer draws the triangles in
// groups by that count), so every slot holds a camera and the fragment shader needs no count.
// Per camera: its projection, and (flat) its weight in fans 0, 1, 2 and its layer.
#if U > 0
out vec3 v_projected[U];
flat out vec4 v_camera[U];
#endif
out vec3 v_bary;
out vec3 v_ratio;
out float v_depth;
void main() {
  vec4 X = vec4(a_position, 1.0);
  gl_Position = u_view_clip * X;
  v_depth = dot(u_view_z, X);
#if U > 0
  int layers[U];
  vec3 weights[U];
  for (int u = 0; u < U; ++u) {
    layers[u] = -1;
    weights[u] = vec3(0.0);
  }
  int count = 0;
  for (int m = 0; m < 3; ++m) {
    for (int j = 0; j < K; ++j) {
      vec2 e = lutEntry(a_fans[m], j);
      int layer = int(e.x);
      if (layer < 0) continue;
      int slot = -1;
      for (int u = 0; u < U; ++u)
        if (u < count && layers[u] == layer) slot = u;
      if (slot < 0 && count < U) {  // (on drivers with few varyings, cameras past U are left out)
        slot = count;
        layers[count] = layer;
        ++count;
      }
      if (slot >= 0) weights[slot][m] = e.y;
    }
  }
  for (int u = 0; u < U; ++u) {
    v_camera[u] = vec4(weights[u], float(layers[u]));
    v_projected[u] = layers[u] >= 0 ? projectInto(layers[u], X) : vec3(0.0);
  }
#endif
  v_bary = a_bary;
  v_ratio = colourRatio(a_vertex);
}
)";
      break;
    case Kind::Resolve:
      s += R"(
void main() {
  // One triangle that covers the viewport.
  vec2 corner = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
  gl_Position = vec4(corner * 2.0 - 1.0, 0.0, 1.0);
}
)";
      break;
  }
  return s;
}

std::string fragmentSource(const Variant& v) {
  std::string s = header(v);
  switch (v.kind) {
    case Kind::Depth:
      s += kDepthCodec;
      s += R"(
in float v_depth;
layout(location = 0) out vec4 o_depth;
void main() { o_depth = encodeDepth(v_depth); }
)";
      break;
    case Kind::Visibility:
      s += kDepthCodec;
      s += R"(
in float v_depth;
uniform float u_inv_depth_scale;
layout(location = 0) out vec4 o_depth;
void main() {
  gl_FragDepth = clamp(v_depth * u_inv_depth_scale, 0.0, 1.0);  // linear: the test compares z
  o_depth = encodeDepth(v_depth);
}
)";
      break;
    case Kind::Flat:
      s += kDepthCodec;
      s += kFinalOutputs;
      s += R"(
in float v_depth;
uniform vec3 u_colour;
void main() { writeFinal(u_colour, true, v_depth); }
)";
      break;
    case Kind::Fans:
      s += kTexturedFragmentCommon;
      s += R"(
in vec4 v_projected[K];
flat in ivec4 v_layer;
in float v_hat;
in vec3 v_ratio;
layout(location = 0) out vec4 o_accumulated;  // premultiplied by the fan weight; added up
void main() {
  vec3 sum = vec3(0.0);
  float weight_sum = 0.0;
  for (int j = 0; j < K; ++j) addCamera(v_projected[j], v_layer[j], sum, weight_sum);
  // No camera sees this point: add nothing (no discard, which would cost the early depth test).
  o_accumulated = weight_sum > 0.0 ? vec4(sum / weight_sum * v_ratio * v_hat, v_hat) : vec4(0.0);
}
)";
      break;
    case Kind::SinglePass:
      s += kTexturedFragmentCommon;
      s += kDepthCodec;
      s += kFinalOutputs;
      s += R"(
#if U > 0
in vec3 v_projected[U];
flat in vec4 v_camera[U];
#endif
in vec3 v_bary;
in vec3 v_ratio;
in float v_depth;
void main() {
#if U > 0
  // Each camera once; each fan renormalises over its cameras that see this point. The loop has
  // a constant bound: it unrolls, and nothing is indexed at run time.
  vec3 fan0 = vec3(0.0), fan1 = vec3(0.0), fan2 = vec3(0.0);
  vec3 weight_sums = vec3(0.0);
  for (int u = 0; u < U; ++u) {
    vec4 camera = v_camera[u];
    vec3 rgb;
    if (sampleCamera(v_projected[u], camera.w, rgb)) {
      fan0 += camera.x * rgb;
      fan1 += camera.y * rgb;
      fan2 += camera.z * rgb;
      weight_sums += camera.xyz;
    }
  }
  vec3 total = vec3(0.0);
  float fan_weight_sum = 0.0;
  if (weight_sums.x > 0.0) { total += v_bary.x * fan0 / weight_sums.x; fan_weight_sum += v_bary.x; }
  if (weight_sums.y > 0.0) { total += v_bary.y * fan1 / weight_sums.y; fan_weight_sum += v_bary.y; }
  if (weight_sums.z > 0.0) { total += v_bary.z * fan2 / weight_sums.z; fan_weight_sum += v_bary.z; }
  bool covered = fan_weight_sum > 0.0;
  writeFinal(covered ? total / fan_weight_sum * v_ratio : vec3(0.0), covered, v_depth);
#else
  writeFinal(vec3(0.0), false, v_depth);  // no camera: depth only
#endif
}
)";
      break;
    case Kind::Resolve:
      s += kDepthCodec;
      s += R"(
uniform sampler2D u_accumulated;
uniform sampler2D u_linear_depth;
uniform int u_factor;
layout(location = 0) out vec4 o_colour;
#ifdef RESOLVE_DEPTH
layout(location = 1) out vec4 o_depth;
#endif
void main() {
  ivec2 base = ivec2(gl_FragCoord.xy) * u_factor;
  vec4 sum = vec4(0.0);
  float nearest = 0.0;
  for (int dy = 0; dy < u_factor; ++dy) {
    for (int dx = 0; dx < u_factor; ++dx) {
      ivec2 p = base + ivec2(dx, dy);
      sum += texelFetch(u_accumulated, p, 0);
#ifdef RESOLVE_DEPTH
      float d = decodeDepth(texelFetch(u_linear_depth, p, 0));
      if (d > 0.0 && (nearest == 0.0 || d < nearest)) nearest = d;
#endif
    }
  }
  vec3 colour = sum.a > 0.0 ? sum.rgb / sum.a : vec3(0.0);
  o_colour = vec4(colour.bgr, sum.a > 0.0 ? 1.0 : 0.0);  // B G R A bytes: OpenCV's order
#ifdef RESOLVE_DEPTH
  o_depth = encodeDepth(nearest);
#endif
}
)";
      break;
  }
  return s;
}

}  // namespace diminish::ibr_shaders
