#include "config/option_mapping.h"

#include <filesystem>
#include <stdexcept>

#include "algo/core/atomic_file.h"
#include "algo/diminish/relocalizer.h"
#include "algo/model/model_store.h"
#include "generated/build_config.h"

namespace diminish {

RenderSettings renderSettingsFrom(const RenderConfig& c) {
  RenderSettings s;
  s.k = c.k;
  s.weights.alpha = static_cast<float>(c.alpha);
  s.weights.beta = static_cast<float>(c.beta);
  s.weights.gamma = static_cast<float>(c.gamma);
  s.weights.v_min = static_cast<float>(c.v_min);
  s.weights.weighting = c.weighting;
  s.blend = c.blend;
  s.visibility = c.visibility;
  s.visibility_tolerance = static_cast<float>(c.visibility_tolerance);
  s.visibility_downscale = c.visibility_downscale;
  s.texture_budget_bytes = static_cast<size_t>(c.texture_budget_mib) << 20;
  s.texture_downscale = c.texture_downscale;
  s.nearest_texels = c.nearest_texels;
  s.max_uploads_per_frame = c.max_uploads_per_frame;
  s.readback_downscale = c.readback_downscale;
  s.readback_pbo = c.readback_pbo;
  return s;
}

DiminishOptions diminishOptionsFrom(const Settings& settings) {
  const DiminishConfig& c = settings.diminish;
  DiminishOptions o;
  o.tracking.max_corners = c.max_corners;
  o.tracking.ransac_reprojection_px = c.ransac_px;
  o.tracking.min_inliers = c.min_inliers;
  o.tracking.min_inlier_ratio = c.min_inlier_ratio;
  o.tracking.max_rms_px = c.max_rms_px;
  o.tracking.roi_margin_px = c.roi_margin_px;
  o.tracking.relocalization_feature = c.orb_relocalization ? TrackingOptions::Feature::Orb : TrackingOptions::Feature::Sift;
  o.tracking.orb_features = c.orb_features;
  o.tracking.sift_features = c.sift_features;
  o.tracking.retrieval = c.thumbnail_retrieval ? TrackingOptions::Retrieval::Thumbnails : TrackingOptions::Retrieval::Voting;
  o.photometric_registration = c.photometric_registration;
  o.photometric.patch = c.patch_px;
  o.photometric.smoothing = c.ratio_smoothing;
  o.blur_radius = c.blur_radius_px;
  o.tracking_downscale = c.tracking_downscale;
  o.background_photometric = c.background_photometric;
  o.background_tracking_reference = c.background_tracking_reference;
  o.background_relocalization = c.background_relocalization;
  o.render_downscale = c.render_downscale;
  o.stale_fraction = c.stale_fraction;
  o.stale_margin = c.stale_margin;
  o.stale_ceiling = c.stale_ceiling;
  o.stale_frames = c.stale_frames;
  return o;
}

DiminishOptions offlineDiminishOptionsFrom(const Settings& settings) {
  DiminishOptions o = diminishOptionsFrom(settings);
  o.background_relocalization = false;
  return o;
}

std::unique_ptr<hal::GpuContext> makeGpuContext(const GpuConfig& config) {
  hal::GpuContextOptions gpu;
  gpu.platform = hal::gpuPlatformFromName(config.platform).value_or(hal::GpuPlatform::Auto);
  gpu.drm_node = config.drm_node;
  Result<std::unique_ptr<hal::GpuContext>> created = hal::GpuContext::create(gpu);
  if (!created) throw std::runtime_error("no GPU context: " + created.error());
  return std::move(*created);
}

void writeWholeModel(const TexturedModel& model, const std::string& path, const std::string& identity,
                     const TrackingOptions& tracking) {
  const std::string temporary = path + ".partial";
  TexturedModel with_features = model;  // keyframe images are shared, not copied
  addRelocalizationFeatures(with_features, tracking);
  try {
    ModelMetadata metadata = model.metadata;
    metadata.software_version = DIMINISH_VERSION;
    metadata.camera_identity = identity;
    CreateOptions create;
    create.overwrite = true;
    ModelStore store = ModelStore::create(temporary, metadata, create);
    for (const Keyframe& kf : with_features.keyframes) store.appendKeyframe(kf);
    store.writeGeometry(model.vertices, model.triangles);
    if (!model.colour_ratios.empty()) store.writeColourRatios(model.colour_ratios);
    if (model.scene_up) store.writeSceneUp(model.scene_up);
    if (!model.rois.empty()) store.writeRois(model.rois);
  } catch (...) {
    std::error_code ignored;
    std::filesystem::remove(temporary, ignored);
    throw;
  }
  if (const Result<void> replaced = replaceWithTemporary(temporary, path); !replaced) throw std::runtime_error(replaced.error());
}

}  // namespace diminish
