// JSON forms shared by the daemon's protocol and its state file.
#pragma once

#include <nlohmann/json.hpp>

#include "algo/capture/capture_session.h"
#include "algo/model/textured_model.h"

namespace diminish::daemon {

// A cylinder: {"base": [x, y, z], "axis": [x, y, z], "radius": r, "height": h}; an image
// region: {"outline": [[x, y, z], ...]} (model units).
nlohmann::json roiToJson(const Roi& roi);
// Throws std::invalid_argument naming the field that is missing or of the wrong type.
Roi roiFromJson(const nlohmann::json& j);
// Three finite numbers; throws std::invalid_argument naming `what`.
Eigen::Vector3d vectorFromJson(const nlohmann::json& j, const char* what);

nlohmann::json captureProgressToJson(const CaptureProgress& p, uint64_t frames);

}  // namespace diminish::daemon
