#include "algo/calib/calibration_store.h"

#include "algo/core/atomic_file.h"


#include <cerrno>
#include <cmath>
#include <cstring>
#include <ctime>
#include <fstream>
#include <limits>
#include <sstream>

#include <nlohmann/json.hpp>

namespace diminish::calib {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr const char* kFormat = "diminish-calibration";
constexpr int kVersion = 1;

std::string nowUtc() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char text[32];
  std::strftime(text, sizeof text, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return text;
}

uint32_t fnv1a(const std::string& s) {
  uint32_t h = 2166136261u;
  for (unsigned char c : s) {
    h ^= c;
    h *= 16777619u;
  }
  return h;
}

[[noreturn]] void fail(const std::string& what, const std::string& problem) {
  throw CalibrationStoreError(what + ": " + problem);
}

// A JSON integer in [min, max]. nlohmann's get<int>() turns a float or a wider integer into an
// int with a plain cast, which is undefined for 6.42e62 (found by fuzz_calibration_json).
int64_t integerField(const json& object, const char* key, int64_t min, int64_t max, const std::string& what) {
  const json& v = object.at(key);
  bool integer = false;
  int64_t n = 0;
  if (v.is_number_unsigned()) {
    integer = v.get<uint64_t>() <= uint64_t(std::numeric_limits<int64_t>::max());
    n = int64_t(v.get<uint64_t>());
  } else if (v.is_number_integer()) {
    integer = true;
    n = v.get<int64_t>();
  }
  if (!integer || n < min || n > max)
    fail(what, "'" + std::string(key) + "' must be an integer in " + std::to_string(min) + ".." + std::to_string(max) +
                   ", got " + v.dump());
  return n;
}
int intField(const json& object, const char* key, const std::string& what) {
  return int(integerField(object, key, std::numeric_limits<int>::min(), std::numeric_limits<int>::max(), what));
}
size_t countField(const json& object, const char* key, const std::string& what) {
  return object.contains(key) ? size_t(integerField(object, key, 0, std::numeric_limits<int64_t>::max(), what)) : 0;
}

bool sameAspect(int w1, int h1, int w2, int h2) {
  return w1 > 0 && h1 > 0 && w2 > 0 && h2 > 0 && std::abs(double(w1) / h1 - double(w2) / h2) < 0.01 * double(w1) / h1;
}

std::string sizeText(int w, int h) { return std::to_string(w) + "x" + std::to_string(h); }

}  // namespace

std::string CaptureMode::key() const {
  std::string k = sizeText(width, height);
  if (crop) k += "-crop" + std::to_string(crop->x) + "," + std::to_string(crop->y) + "," + std::to_string(crop->width) + "," +
                 std::to_string(crop->height);
  return k;
}

bool CaptureMode::operator==(const CaptureMode& o) const {
  return width == o.width && height == o.height && crop.has_value() == o.crop.has_value() && (!crop || *crop == *o.crop);
}

std::string cameraKey(const std::string& identity) {
  std::string readable;
  for (char c : identity) {
    const bool keep = std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-' || c == '_';
    const char out = keep ? c : '_';
    if (out == '_' && !readable.empty() && readable.back() == '_') continue;
    readable += out;
  }
  while (!readable.empty() && (readable.front() == '_' || readable.front() == '.')) readable.erase(readable.begin());
  if (readable.size() > 80) readable = readable.substr(readable.size() - 80);  // the end names the device best
  char hash[16];
  std::snprintf(hash, sizeof hash, "%08x", fnv1a(identity));
  return (readable.empty() ? std::string("camera") : readable) + "-" + hash;
}

StoredCalibration storedCalibrationFrom(const CalibrationReport& r, const std::string& identity, const CaptureMode& mode,
                                        const std::string& pattern, const std::string& software_version) {
  StoredCalibration c;
  c.camera_identity = identity;
  c.mode = mode;
  c.intrinsics = r.intrinsics;
  c.software_version = software_version;
  c.pattern = pattern;
  c.rms_px = r.rms_px;
  c.verdict = r.verdict;
  c.reason = r.reason;
  c.views = r.views_used;
  c.points = r.points_used;
  c.coverage = r.coverage;
  c.tilt_spread_deg = r.tilt_spread_deg;
  c.sigma_fx = r.sigma_fx;
  c.sigma_fy = r.sigma_fy;
  c.sigma_cx = r.sigma_cx;
  c.sigma_cy = r.sigma_cy;
  c.dropped_views = r.dropped;
  return c;
}

std::string calibrationToJson(const StoredCalibration& c) {
  const CameraIntrinsics& k = c.intrinsics;
  json mode = {{"width", c.mode.width}, {"height", c.mode.height}, {"crop", nullptr}};
  if (c.mode.crop)
    mode["crop"] = {{"x", c.mode.crop->x}, {"y", c.mode.crop->y}, {"width", c.mode.crop->width}, {"height", c.mode.crop->height}};
  json doc = {
      {"format", kFormat},
      {"version", kVersion},
      {"id", c.id},
      {"camera_identity", c.camera_identity},
      {"mode", mode},
      {"intrinsics",
       {{"width", k.width}, {"height", k.height}, {"fx", k.fx}, {"fy", k.fy}, {"cx", k.cx}, {"cy", k.cy}, {"distortion", k.distortion}}},
      {"created_utc", c.created_utc},
      {"software_version", c.software_version},
      {"pattern", c.pattern},
      {"quality",
       {{"rms_px", c.rms_px},
        {"verdict", toString(c.verdict)},
        {"reason", c.reason},
        {"views", c.views},
        {"points", c.points},
        {"coverage", c.coverage},
        {"tilt_spread_deg", c.tilt_spread_deg},
        {"sigma_px", {{"fx", c.sigma_fx}, {"fy", c.sigma_fy}, {"cx", c.sigma_cx}, {"cy", c.sigma_cy}}},
        {"dropped_views", c.dropped_views}}},
  };
  return doc.dump(2) + "\n";
}

StoredCalibration calibrationFromJson(const std::string& text, const std::string& what) {
  json doc;
  try {
    doc = json::parse(text);
  } catch (const json::exception& e) {
    fail(what, std::string("not JSON (") + e.what() + ")");
  }
  StoredCalibration c;
  try {
    if (doc.value("format", std::string()) != kFormat) fail(what, "not a diminish calibration (no \"format\": \"diminish-calibration\")");
    const int version = intField(doc, "version", what);
    if (version > kVersion)
      fail(what, "written by a newer diminish (calibration format " + std::to_string(version) + ", this build reads " +
                     std::to_string(kVersion) + ")");
    c.id = doc.at("id").get<std::string>();
    c.camera_identity = doc.at("camera_identity").get<std::string>();
    const json& mode = doc.at("mode");
    c.mode.width = intField(mode, "width", what);
    c.mode.height = intField(mode, "height", what);
    if (!mode.at("crop").is_null()) {
      const json& crop = mode.at("crop");
      c.mode.crop = cv::Rect(intField(crop, "x", what), intField(crop, "y", what), intField(crop, "width", what),
                             intField(crop, "height", what));
    }
    const json& k = doc.at("intrinsics");
    c.intrinsics = CameraIntrinsics::pinhole(intField(k, "width", what), intField(k, "height", what), k.at("fx").get<double>(),
                                             k.at("fy").get<double>(), k.at("cx").get<double>(), k.at("cy").get<double>());
    const auto distortion = k.at("distortion").get<std::vector<double>>();
    if (distortion.size() > 8) fail(what, "more than 8 distortion coefficients");
    for (size_t i = 0; i < distortion.size(); ++i) c.intrinsics.distortion[i] = distortion[i];
    c.created_utc = doc.value("created_utc", std::string());
    c.software_version = doc.value("software_version", std::string());
    c.pattern = doc.value("pattern", std::string());
    const json& q = doc.at("quality");
    c.rms_px = q.at("rms_px").get<double>();
    const auto verdict = verdictFromName(q.at("verdict").get<std::string>());
    if (!verdict) fail(what, "unknown verdict '" + q.at("verdict").get<std::string>() + "'");
    c.verdict = *verdict;
    c.reason = q.value("reason", std::string());
    c.views = countField(q, "views", what);
    c.points = countField(q, "points", what);
    c.coverage = q.value("coverage", 0.0);
    c.tilt_spread_deg = q.value("tilt_spread_deg", 0.0);
    if (q.contains("sigma_px")) {
      const json& s = q.at("sigma_px");
      c.sigma_fx = s.at("fx").get<double>();
      c.sigma_fy = s.at("fy").get<double>();
      c.sigma_cx = s.at("cx").get<double>();
      c.sigma_cy = s.at("cy").get<double>();
    }
    c.dropped_views = q.value("dropped_views", std::vector<std::string>());
  } catch (const json::exception& e) {
    fail(what, std::string("missing or mistyped field (") + e.what() + ")");
  }
  if (const std::string why = c.intrinsics.validationError(); !why.empty()) fail(what, "intrinsics: " + why);
  if (c.intrinsics.width != c.mode.width || c.intrinsics.height != c.mode.height)
    fail(what, "intrinsics are for " + sizeText(c.intrinsics.width, c.intrinsics.height) + " but the mode is " +
                   sizeText(c.mode.width, c.mode.height));
  return c;
}

StoredCalibration readCalibrationFile(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) fail(file.string(), std::string("cannot read (") + std::strerror(errno) + ")");
  std::ostringstream text;
  text << in.rdbuf();
  return calibrationFromJson(text.str(), file.string());
}

CalibrationStore::CalibrationStore(fs::path state_dir) : state_dir_(std::move(state_dir)) {}

fs::path CalibrationStore::pathFor(const std::string& identity, const CaptureMode& mode) const {
  return state_dir_ / "calibrations" / cameraKey(identity) / (mode.key() + ".json");
}

fs::path CalibrationStore::save(StoredCalibration& c) const {
  if (c.created_utc.empty()) c.created_utc = nowUtc();
  c.id = cameraKey(c.camera_identity) + "/" + c.mode.key() + "@" + c.created_utc;
  const fs::path file = pathFor(c.camera_identity, c.mode);
  std::error_code ec;
  fs::create_directories(file.parent_path(), ec);
  if (ec) fail(file.parent_path().string(), "cannot create the directory (" + ec.message() + "): give a writable --state-dir");
  const std::string text = calibrationToJson(c);
  if (const Result<void> written = writeFileAtomically(file, text); !written)
    throw CalibrationStoreError(written.error() + ": give a writable --state-dir");
  return file;
}

std::optional<StoredCalibration> CalibrationStore::find(const std::string& identity, const CaptureMode& mode) const {
  const fs::path file = pathFor(identity, mode);
  std::error_code ec;
  if (!fs::exists(file, ec)) return std::nullopt;
  StoredCalibration c = readCalibrationFile(file);
  if (c.camera_identity != identity) fail(file.string(), "belongs to camera '" + c.camera_identity + "', not '" + identity + "'");
  if (!(c.mode == mode)) fail(file.string(), "holds mode " + c.mode.key() + ", not " + mode.key());
  return c;
}

std::vector<StoredCalibration> CalibrationStore::modesOf(const std::string& identity) const {
  std::vector<StoredCalibration> found;
  const fs::path dir = state_dir_ / "calibrations" / cameraKey(identity);
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    if (it->path().extension() != ".json") continue;
    StoredCalibration c = readCalibrationFile(it->path());
    if (c.camera_identity == identity) found.push_back(std::move(c));
  }
  std::sort(found.begin(), found.end(), [](const auto& a, const auto& b) { return a.mode.key() < b.mode.key(); });
  return found;
}

Result<ResolvedIntrinsics> findStoredIntrinsics(const CalibrationStore& store, const std::string& identity,
                                                const CaptureMode& mode) {
  if (auto exact = store.find(identity, mode)) return ResolvedIntrinsics{exact->intrinsics, exact->id, "stored calibration " + exact->id, false};
  const std::vector<StoredCalibration> modes = store.modesOf(identity);
  const StoredCalibration* best = nullptr;
  for (const StoredCalibration& c : modes) {
    const bool same_crop = c.mode.crop.has_value() == mode.crop.has_value() && (!mode.crop || *c.mode.crop == *mode.crop);
    if (!same_crop || !sameAspect(c.mode.width, c.mode.height, mode.width, mode.height)) continue;
    if (!best || c.mode.width > best->mode.width) best = &c;
  }
  if (best) {
    ResolvedIntrinsics r{best->intrinsics.resized(mode.width, mode.height), best->id, "", true};
    r.origin = "stored calibration " + best->id + ", rescaled from " + sizeText(best->mode.width, best->mode.height) + " to " +
               sizeText(mode.width, mode.height);
    return r;
  }
  if (modes.empty())
    return Failure{"camera '" + identity + "' has no calibration in " + (store.stateDir() / "calibrations").string() +
                   ": run `diminish calibrate`"};
  std::string list;
  for (const auto& c : modes) list += (list.empty() ? "" : ", ") + c.mode.key();
  return Failure{"camera '" + identity + "' is calibrated in mode " + list + " but not in " + mode.key() +
                 " (another aspect ratio or crop: the field of view differs): calibrate this mode"};
}

ModelCameraCheck checkModelCamera(const ModelMetadata& model, const std::string& live_identity, const CameraIntrinsics& live) {
  ModelCameraCheck check;
  if (model.camera_identity.empty()) {
    check.message = "the model records no camera identity: it cannot be checked against the live camera";
    return check;
  }
  if (!live_identity.empty() && model.camera_identity != live_identity) {
    check.ok = false;
    check.message = "the model was captured with camera '" + model.camera_identity + "', the live camera is '" +
                    live_identity + "': capture a model with this camera (or name the camera with --camera if it is the same one)";
    return check;
  }
  if (!model.calibration) {
    check.message = "the model records no calibration: its capture mode cannot be checked";
    return check;
  }
  const CameraIntrinsics& m = *model.calibration;
  if (m.width == live.width && m.height == live.height) return check;
  if (!sameAspect(m.width, m.height, live.width, live.height)) {
    check.ok = false;
    check.message = "the model was captured in mode " + sizeText(m.width, m.height) + ", the live camera runs at " +
                    sizeText(live.width, live.height) +
                    " (another aspect ratio: another crop of the sensor, another field of view): capture the model in this mode";
    return check;
  }
  check.rescaled = true;
  check.message = "the model was captured at " + sizeText(m.width, m.height) + ", the live camera runs at " +
                  sizeText(live.width, live.height) + ": same camera and crop, the image scale differs by " +
                  std::to_string(double(live.width) / m.width).substr(0, 5) + " (keyframes keep their own intrinsics)";
  return check;
}

}  // namespace diminish::calib
