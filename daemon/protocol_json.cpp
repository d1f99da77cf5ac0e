#include "daemon/protocol_json.h"

#include <cmath>
#include <stdexcept>

#include "algo/diminish/roi.h"

namespace diminish::daemon {

using nlohmann::json;

Eigen::Vector3d vectorFromJson(const json& j, const char* what) {
  if (!j.is_array() || j.size() != 3) throw std::invalid_argument(std::string(what) + " must be [x, y, z]");
  Eigen::Vector3d v;
  for (int i = 0; i < 3; ++i) {
    if (!j[i].is_number()) throw std::invalid_argument(std::string(what) + " must hold numbers");
    v[i] = j[i].get<double>();
    if (!std::isfinite(v[i])) throw std::invalid_argument(std::string(what) + " must be finite");
  }
  return v;
}

json roiToJson(const Roi& r) {
  if (r.isRegion()) {
    json outline = json::array();
    for (const Eigen::Vector3d& p : r.outline) outline.push_back({p.x(), p.y(), p.z()});
    return {{"outline", std::move(outline)}};
  }
  return {{"base", {r.base_centre.x(), r.base_centre.y(), r.base_centre.z()}},
          {"axis", {r.axis.x(), r.axis.y(), r.axis.z()}},
          {"radius", r.radius},
          {"height", r.height}};
}

Roi roiFromJson(const json& j) {
  if (!j.is_object()) throw std::invalid_argument("an ROI is an object {base, axis, radius, height} or {outline}");
  Roi r;
  if (j.contains("outline")) {
    const json& outline = j["outline"];
    if (!outline.is_array() || outline.size() < 3 || outline.size() > kMaxRoiOutlinePoints)
      throw std::invalid_argument("an ROI's 'outline' must be an array of 3 to " + std::to_string(kMaxRoiOutlinePoints) +
                                  " points [x, y, z]");
    for (const json& point : outline) r.outline.push_back(vectorFromJson(point, "an outline point"));
    if (const std::string why = roiValidationError(r); !why.empty()) throw std::invalid_argument("bad ROI: " + why);
    return r;
  }
  if (!j.contains("base")) throw std::invalid_argument("an ROI needs 'base'");
  r.base_centre = vectorFromJson(j["base"], "'base'");
  r.axis = j.contains("axis") ? vectorFromJson(j["axis"], "'axis'") : Eigen::Vector3d::UnitZ();
  if (r.axis.norm() > 0) r.axis.normalize();
  for (const char* key : {"radius", "height"})
    if (!j.contains(key) || !j[key].is_number()) throw std::invalid_argument(std::string("an ROI needs a number '") + key + "'");
  r.radius = j["radius"].get<double>();
  r.height = j["height"].get<double>();
  const std::string why = roiValidationError(r);
  if (!why.empty()) throw std::invalid_argument("bad ROI: " + why);
  return r;
}

json captureProgressToJson(const CaptureProgress& p, uint64_t frames) {
  return {{"phase", toString(p.state)},     {"frames", frames},       {"keyframes", p.keyframes},
          {"vertices", p.vertices},         {"triangles", p.triangles}, {"coverage", p.coverage},
          {"view_range_deg", p.view_range_deg}, {"median_error_px", p.median_error_px}, {"message", p.message},
          {"camera_motion", p.camera_motion},   {"still_frames", p.still_frames},
          {"rotation_sweep_deg", p.rotation_sweep_deg}};
}

}  // namespace diminish::daemon
