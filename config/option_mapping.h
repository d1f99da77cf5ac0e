// What the tools and the daemon share beyond the settings themselves: the settings mapped onto
// the algo/ option structs, the GL context from [gpu], and whole-model writes. A library both
// link (diminish_config_mapping), so that tools/ and daemon/ never include each other.
#pragma once

#include <memory>
#include <string>

#include "algo/diminish/diminish_pipeline.h"
#include "algo/model/textured_model.h"
#include "algo/render/ibr_renderer.h"
#include "config/settings.h"
#include "hal/gpu/gpu_context.h"

namespace diminish {

RenderSettings renderSettingsFrom(const RenderConfig& config);
DiminishOptions diminishOptionsFrom(const Settings& settings);
// The same for offline tools that go through recorded frames as fast as they can (run, eval,
// bench reloc): relocalization in line, so that what they write does not depend on timing.
DiminishOptions offlineDiminishOptionsFrom(const Settings& settings);

// A GL context from [gpu]; throws std::runtime_error naming every platform tried.
std::unique_ptr<hal::GpuContext> makeGpuContext(const GpuConfig& config);

// Writes the whole model to `path` atomically: into `path`.partial, renamed over `path` only once
// complete, so a failed or interrupted write leaves the previous file as it was. Throws on failure
// (and removes the partial file). Every keyframe is stored with its relocalization features of
// `tracking` (addRelocalizationFeatures: computed unless the model already holds them), so that
// loading it later needs no detection or triangulation.
void writeWholeModel(const TexturedModel& model, const std::string& path, const std::string& identity,
                     const TrackingOptions& tracking);

}  // namespace diminish
