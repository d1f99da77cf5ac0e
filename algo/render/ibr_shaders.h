// GLSL ES 3.00 sources of the image-based renderer (ibr_renderer.cpp builds the variants).
#pragma once

#include <string>

namespace diminish::ibr_shaders {

// Layout constants shared by the C++ side and the shaders.
constexpr int kLutWidth = 1024;       // lookup-table texels per row (entry fan * k + j)
constexpr int kCamerasPerRow = 256;   // camera-table rows of 3 texels (P_tex rows) per texture row
constexpr int kRatioWidth = 1024;     // colour-ratio texels per row (one per vertex)

enum class Kind { Depth, Visibility, Flat, Fans, SinglePass, Resolve };

struct Variant {
  Kind kind = Kind::Depth;
  int k = 3;
  bool visibility = false;     // sample the keyframe depth maps
  bool packed_depth = false;   // depth targets are RGBA8 holding float bits (no float targets)
  bool resolve_depth = false;  // the resolve pass also writes the reduced-size depth
  bool direct = false;         // single pass / flat: write the final B G R A colour (no resolve)
  int distinct = 9;            // single pass: the distinct cameras of each triangle this draw holds (0..3k)
};

// The most distinct cameras a single-pass triangle samples, for k cameras per fan when the driver
// offers `max_varying_vectors`: 3k when it fits (every triangle exact), else 6 (ES 3.0's minimum
// of 15 vectors).
int singlePassDistinct(int k, int max_varying_vectors);

std::string vertexSource(const Variant& variant);
std::string fragmentSource(const Variant& variant);

}  // namespace diminish::ibr_shaders
