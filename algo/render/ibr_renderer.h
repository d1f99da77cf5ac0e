// The image-based renderer of the paper's section 3.4 in OpenGL ES 3: view-dependent projective
// texture mapping of the T-3DM's keyframes onto its triangle fans, blended with the weights of
// equations (1)-(4), with a depth pre-pass for the occlusion check, and read back as colour and
// linear depth for tracking and colour correction. It renders into its own framebuffers in the
// caller's current context (hal/gpu makes one); it never creates a context itself. Its GL state
// is all behind the pimpl: this header includes no GL header (tests/unit/check_gl_headers.cmake).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "algo/core/camera_intrinsics.h"
#include "algo/core/pose.h"
#include "algo/model/textured_model.h"
#include "algo/render/blend_weights.h"
#include "algo/render/fan_camera_selector.h"
#include "algo/render/keyframe_images.h"

namespace diminish {

enum class BlendMode {
  // The paper's: each fan textured with its own top-k cameras, the fans composited with additive
  // alpha blending (a fan's weight is 1 at its shared vertex and 0 on its rim), then normalised.
  Fans,
  // The same image in one pass: each fragment blends the cameras of its triangle's three fans
  // with its barycentric coordinates as the fan weights.
  SinglePass,
};
std::string blendModeName(BlendMode mode);  // "fans", "single-pass"

struct RenderSettings {
  int k = 3;  // cameras per fan, 1..kMaxBlendCameras
  BlendWeightParams weights;
  bool exhaustive_weights = false;  // weigh every camera for every fan (no tree search; measurements)
  BlendMode blend = BlendMode::SinglePass;
  bool visibility = false;             // per-keyframe depth test (shadow-map style)
  float visibility_tolerance = 0.02f;  // a point is occluded when deeper than the map by this fraction
  int visibility_downscale = 4;        // keyframe depth maps are the image size over this
  size_t texture_budget_bytes = size_t{256} << 20;
  int texture_downscale = 1;       // keyframe layers hold images shrunk by this factor
  bool nearest_texels = false;     // sample keyframes NEAREST, not bilinear (about 1/3 cheaper on llvmpipe)
  int max_uploads_per_frame = 2;   // keyframe layers streamed in per render() at most
  int readback_downscale = 1;      // 1 full, 2 half, 4 quarter size (block average; nearest depth)
  bool readback_pbo = false;       // double-buffered PBOs: render() returns the previous frame
  bool finish_stages = false;      // glFinish after each stage so that stage times are GPU times
  bool allow_float_targets = true; // false forces the RGBA8 fallbacks (tests of drivers without them)
};

// One read-back IBR image.
struct IbrFrame {
  cv::Mat colour;  // CV_8UC4, B G R A; A = 255 where the render has colour, 0 elsewhere
  cv::Mat depth;   // CV_32F, camera z of the surface; 0 where there is none
  int64_t frame = -1;               // which render() call drew it (PBO mode lags by one)
  WorldToCamera pose;               // the pose it was drawn at
  CameraIntrinsics intrinsics;      // of this image (the view's, scaled by the read-back size)
  bool valid() const { return frame >= 0; }
};

struct RenderStats {
  double stream_ms = 0;    // uploading keyframe layers (and their depth maps) that became ready
  double weights_ms = 0;   // equations (1)-(4) and the top-k per fan
  double lut_ms = 0;       // uploading the k x N lookup table
  double draw_ms = 0;      // depth pre-pass, colour pass(es), resolve
  double readback_ms = 0;  // colour + depth to the CPU
  int uploads = 0;
  SelectionStats selection;
};

class KeyframeLayerCache;  // render/keyframe_layer_cache.h, private to algo/render

class IbrRenderer {
 public:
  // Needs a current OpenGL ES 3 context; throws std::runtime_error when it has none.
  IbrRenderer();
  ~IbrRenderer();
  IbrRenderer(const IbrRenderer&) = delete;
  IbrRenderer& operator=(const IbrRenderer&) = delete;

  // Uploads the geometry and prepares the keyframe cache. `model` must outlive its use here;
  // `images` defaults to the images the model holds. Throws std::invalid_argument on a bad model.
  void setModel(const TexturedModel& model, std::shared_ptr<KeyframeImageSource> images = nullptr);
  // Throws std::invalid_argument naming the bad setting.
  void setSettings(const RenderSettings& settings);
  const RenderSettings& settings() const;
  const TexturedModel* model() const;  // the last setModel(), or null
  // Per-vertex RGB colour ratios (section 5), multiplied into the colour with smooth shading.
  void setColourRatios(const std::vector<ColourRatio>& ratios);

  // Renders the model at `pose` seen through `view` (pinhole: no distortion; width and height
  // divisible by readback_downscale) and reads it back into `out`, reusing its buffers. Never
  // waits for a keyframe image: cameras not yet resident are replaced by the best resident ones.
  void render(const WorldToCamera& pose, const CameraIntrinsics& view, IbrFrame& out);
  // Blocks until every camera the top-k of the fans in view wants is resident (or cannot be):
  // for offline renders and measurements, not for a live loop.
  void prefetch(const WorldToCamera& pose, const CameraIntrinsics& view);
  // PBO mode: the frame still in flight (invalid when there is none).
  void flush(IbrFrame& out);
  // The floor for the benchmark: the same depth pre-pass, one flat-coloured pass, resolve and
  // read-back, with no textures or weights.
  void renderFlat(const WorldToCamera& pose, const CameraIntrinsics& view, IbrFrame& out);

  const RenderStats& stats() const;
  const FanCameraTable& lastTable() const;
  const FanCameraSelector* selector() const;
  // For algo/render and its tests, which include the private cache header.
  const KeyframeLayerCache* cache() const;
  int textureLayers() const;      // keyframe layers the texture cache holds (0 before setModel)
  size_t textureBytes() const;    // the texture cache's colour + depth layers together
  bool usesFloatTargets() const;
  size_t framebufferBytes() const;  // the renderer's own targets at the current view size

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

// Convenience for offline measurements (held-out views): renders the renderer's model (give it
// with setModel first) at `pose` with `settings`, waiting for the keyframes it needs, and returns
// BGR colour, linear depth and the coverage mask (255 where the render has colour). Needs a
// current GL context.
struct RenderedView {
  cv::Mat colour;    // CV_8UC3 BGR
  cv::Mat depth;     // CV_32F, 0 where no surface
  cv::Mat coverage;  // CV_8U, 255 / 0
};
RenderedView renderModelAtPose(IbrRenderer& renderer, const WorldToCamera& pose, const CameraIntrinsics& view,
                               const RenderSettings& settings);

}  // namespace diminish
