// diminish model info|verify|export|recover: look into, check and convert a T-3DM file.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>
#include <sstream>
#include <string>

#include <nlohmann/json.hpp>

#include "algo/calib/calibration_store.h"
#include "algo/diminish/relocalizer.h"
#include "algo/model/model_export.h"
#include "algo/model/model_schema.h"
#include "algo/model/model_store.h"
#include "config/option_mapping.h"
#include "config/settings.h"
#include "tools/diminish/commands.h"

namespace diminish::tool {
namespace {

using nlohmann::json;

// Reading never changes a file: older formats are migrated in memory, see OpenOptions.
OpenOptions readingOptions(bool integrity_check = false) {
  OpenOptions options;
  options.max_image_width = settings().store.max_image_width;
  options.max_image_height = settings().store.max_image_height;
  options.read_only = true;
  options.run_integrity_check = integrity_check;
  return options;
}

// Runs `body`; a failure becomes "diminish: <message>" and exit status 1.
template <typename Body>
void reportingFailures(Body body) {
  try {
    body();
  } catch (const std::exception& e) {
    std::cerr << "diminish: " << e.what() << "\n";
    exitCode() = 1;
  }
}

json intrinsicsJson(const CameraIntrinsics& c) {
  return {{"width", c.width}, {"height", c.height}, {"fx", c.fx}, {"fy", c.fy}, {"cx", c.cx}, {"cy", c.cy},
          {"distortion", c.distortion}};
}

std::string intrinsicsText(const CameraIntrinsics& c) {
  std::ostringstream text;
  text << c.width << "x" << c.height << " fx " << c.fx << " fy " << c.fy << " cx " << c.cx << " cy " << c.cy;
  if (c.hasDistortion()) {
    text << " distortion";
    for (double d : c.distortionCoefficients()) text << " " << d;
  }
  return text.str();
}

// What the state directory says about the stored calibration `id` ("<camera>/<mode>@<created>"):
// its quality when the file still holds it, else that it was replaced or is not on this machine.
json storedCalibrationInfo(const std::string& id) {
  const size_t slash = id.find('/'), at = id.rfind('@');
  if (slash == std::string::npos || at == std::string::npos || at < slash) return {{"status", "unreadable id"}};
  const auto file = std::filesystem::path(settings().store.state_dir) / "calibrations" / id.substr(0, slash) /
                    (id.substr(slash + 1, at - slash - 1) + ".json");
  std::error_code ec;
  if (!std::filesystem::exists(file, ec)) return {{"status", "not in " + settings().store.state_dir}, {"file", file.string()}};
  try {
    const calib::StoredCalibration c = calib::readCalibrationFile(file);
    if (c.id != id) return {{"status", "replaced by " + c.id}, {"file", file.string()}};
    return {{"status", "stored"}, {"file", file.string()}, {"verdict", calib::toString(c.verdict)}, {"rms_px", c.rms_px},
            {"views", c.views}, {"pattern", c.pattern}};
  } catch (const std::exception& e) {
    return {{"status", std::string("unreadable: ") + e.what()}, {"file", file.string()}};
  }
}

json modelInfo(const ModelStore& store) {
  const ModelMetadata metadata = store.readMetadata();
  const std::vector<KeyframeRecord> records = store.keyframeRecords();
  std::map<std::string, int> sizes, codecs;
  int64_t image_bytes = 0;
  double lowest_focal = 0, highest_focal = 0;  // the keyframes' fx: they differ where the capture zoomed
  for (const KeyframeRecord& r : records) {
    lowest_focal = lowest_focal == 0 ? r.intrinsics.fx : std::min(lowest_focal, r.intrinsics.fx);
    highest_focal = std::max(highest_focal, r.intrinsics.fx);
    sizes[std::to_string(r.intrinsics.width) + "x" + std::to_string(r.intrinsics.height) +
          (r.image_channels == 1 ? " grey" : " colour")]++;
    codecs[r.image_codec]++;
    image_bytes += r.image_bytes;
  }
  json info;
  info["file"] = store.path();
  {
    const std::map<int64_t, RelocalizationFeatures> features = store.readKeyframeFeatures();
    std::map<std::string, int> kinds;
    size_t total = 0;
    for (const auto& [id, f] : features) {
      kinds[f.kind]++;
      total += f.pixels.size();
    }
    info["relocalization_features"] = {{"keyframes", features.size()}, {"features", total}, {"kinds", kinds}};
  }
  info["file_bytes"] = std::filesystem::file_size(store.path());
  info["format_version"] = store.formatVersionOnDisk();
  info["current_format_version"] = model_schema::kCurrentFormatVersion;
  info["created_utc"] = metadata.created_utc;
  info["software_version"] = metadata.software_version;
  info["camera_identity"] = metadata.camera_identity;
  info["calibration"] = metadata.calibration ? intrinsicsJson(*metadata.calibration) : json(nullptr);
  info["calibration_id"] = metadata.calibration_id.empty() ? json(nullptr) : json(metadata.calibration_id);
  if (!metadata.calibration_id.empty()) info["calibration_stored"] = storedCalibrationInfo(metadata.calibration_id);
  info["scale_convention"] = metadata.scale_convention;
  info["camera_motion"] = metadata.camera_motion;
  info["metres_per_unit"] = metadata.metres_per_unit;
  info["keyframes"] = records.size();
  info["image_sizes"] = sizes;
  info["focal_lengths_px"] = records.empty() ? json(nullptr) : json::array({lowest_focal, highest_focal});
  info["image_codecs"] = codecs;
  info["image_bytes"] = image_bytes;
  if (!records.empty()) {
    info["first_timestamp_ns"] = records.front().timestamp_ns;
    info["last_timestamp_ns"] = records.back().timestamp_ns;
  }
  info["vertices"] = store.readVertices().size();
  info["triangles"] = store.readTriangles().size();
  info["colour_ratios"] = store.readColourRatios().size();
  const std::optional<Eigen::Vector3d> up = store.readSceneUp();
  info["scene_up"] = up ? json{up->x(), up->y(), up->z()} : json(nullptr);
  info["rois"] = store.readRois().size();
  return info;
}

void printInfo(const json& info) {
  auto counts = [](const json& histogram) {
    std::string text;
    for (const auto& [name, count] : histogram.items())
      text += (text.empty() ? "" : ", ") + name + " x" + std::to_string(count.get<int>());
    return text.empty() ? std::string("none") : text;
  };
  const int version = info["format_version"], current = info["current_format_version"];
  std::printf("file            %s (%llu bytes)\n", info["file"].get<std::string>().c_str(),
              info["file_bytes"].get<unsigned long long>());
  if (version == current)
    std::printf("format          %d (current)\n", version);
  else
    std::printf("format          %d (read through an in-memory migration to %d; `diminish model recover` upgrades "
                "the file)\n",
                version, current);
  std::printf("created         %s by diminish %s\n", info["created_utc"].get<std::string>().c_str(),
              info["software_version"].get<std::string>().c_str());
  std::printf("camera          %s\n", info["camera_identity"].get<std::string>().empty()
                                          ? "(no identity)"
                                          : info["camera_identity"].get<std::string>().c_str());
  if (!info["calibration"].is_null()) {
    const json& c = info["calibration"];
    CameraIntrinsics k = CameraIntrinsics::pinhole(c["width"], c["height"], c["fx"], c["fy"], c["cx"], c["cy"]);
    k.distortion = c["distortion"].get<std::array<double, 8>>();
    std::printf("calibration     %s\n", intrinsicsText(k).c_str());
    if (!info["calibration_id"].is_null()) {
      const json& stored = info["calibration_stored"];
      std::string status = stored.value("status", "");
      if (status == "stored")
        status = "verdict " + stored["verdict"].get<std::string>() + ", RMS " + std::to_string(stored["rms_px"].get<double>()).substr(0, 5) +
                 " px over " + std::to_string(stored["views"].get<size_t>()) + " views";
      std::printf("  stored as     %s (%s)\n", info["calibration_id"].get<std::string>().c_str(), status.c_str());
    } else {
      std::printf("  stored as     (not from the calibration store)\n");
    }
  } else {
    std::printf("calibration     none recorded\n");
  }
  const double metres = info["metres_per_unit"];
  if (metres > 0)
    std::printf("scale           %s, %g m per unit\n", info["scale_convention"].get<std::string>().c_str(), metres);
  else
    std::printf("scale           %s, metres per unit unknown\n", info["scale_convention"].get<std::string>().c_str());
  const std::string motion = info["camera_motion"];
  std::printf("camera motion   %s\n", motion == "still"      ? "still (one keyframe on a plane: a fixed camera)"
                                      : motion == "rotation" ? "rotation (keyframes about one centre on a sphere: a pan-tilt camera)"
                                                             : "parallax (a moving camera)");
  std::printf("keyframes       %zu\n", info["keyframes"].get<size_t>());
  std::printf("  image sizes   %s\n", counts(info["image_sizes"]).c_str());
  if (const json& focal = info["focal_lengths_px"]; focal.is_array()) {
    const double low = focal[0], high = focal[1];
    if (high > low * 1.001)
      std::printf("  focal lengths %.1f .. %.1f px (zoomed %.2fx during the capture)\n", low, high, high / low);
    else
      std::printf("  focal length  %.1f px\n", low);
  }
  std::printf("  image codecs  %s\n", counts(info["image_codecs"]).c_str());
  std::printf("  image bytes   %lld\n", info["image_bytes"].get<long long>());
  if (info.contains("first_timestamp_ns"))
    std::printf("  timestamps    %lld .. %lld ns\n", info["first_timestamp_ns"].get<long long>(),
                info["last_timestamp_ns"].get<long long>());
  std::printf("vertices        %zu\n", info["vertices"].get<size_t>());
  std::printf("triangles       %zu (%zu triangle fans, derived)\n", info["triangles"].get<size_t>(),
              info["vertices"].get<size_t>());
  std::printf("colour ratios   %zu\n", info["colour_ratios"].get<size_t>());
  if (info["scene_up"].is_null())
    std::printf("scene up        unknown\n");
  else
    std::printf("scene up        %g %g %g\n", info["scene_up"][0].get<double>(), info["scene_up"][1].get<double>(),
                info["scene_up"][2].get<double>());
  std::printf("rois            %zu\n", info["rois"].get<size_t>());
  const json& f = info["relocalization_features"];
  if (f["keyframes"].get<size_t>() == 0)
    std::printf("reloc features  none stored (computed at load; `diminish model upgrade` stores them)\n");
  else
    std::printf("reloc features  %zu in %zu keyframes (%s)\n", f["features"].get<size_t>(), f["keyframes"].get<size_t>(),
                counts(f["kinds"]).c_str());
}

void addInfo(CLI::App& model) {
  struct Args {
    std::string file;
    bool json = false;
  };
  auto args = std::make_shared<Args>();
  CLI::App* info = model.add_subcommand("info", "Metadata, counts, format, image sizes and codecs of a model");
  info->add_option("FILE", args->file, "Model file")->required();
  info->add_flag("--json", args->json, "Print one JSON object instead of text");
  info->callback([args] {
    reportingFailures([&] {
      const json summary = modelInfo(ModelStore::open(args->file, readingOptions()));
      if (args->json)
        std::cout << summary.dump(2) << "\n";
      else
        printInfo(summary);
    });
  });
}

void addVerify(CLI::App& model) {
  struct Args {
    std::string file;
    bool integrity = false;
  };
  auto args = std::make_shared<Args>();
  CLI::App* verify = model.add_subcommand("verify", "Validate a model fully and decode every image (exit 0 = sound)");
  verify->add_option("FILE", args->file, "Model file")->required();
  verify->add_flag("--integrity", args->integrity, "Also run SQLite's integrity_check over every page");
  verify->callback([args] {
    reportingFailures([&] {
      const ModelStore store = ModelStore::open(args->file, readingOptions(args->integrity));
      const std::vector<KeyframeRecord> records = store.keyframeRecords();
      for (const KeyframeRecord& record : records) store.readKeyframe(record.id);  // one image in memory at a time
      std::printf("%s: OK: format %d, %zu keyframes decoded, %zu vertices, %zu triangles%s\n", args->file.c_str(),
                  store.formatVersionOnDisk(), records.size(), store.readVertices().size(),
                  store.readTriangles().size(), args->integrity ? ", integrity_check ok" : "");
    });
  });
}

void addExport(CLI::App& model) {
  struct Args {
    std::string file, ply, colmap;
  };
  auto args = std::make_shared<Args>();
  CLI::App* command = model.add_subcommand("export", "Write the model as PLY (mesh) and/or a COLMAP text model");
  command->add_option("FILE", args->file, "Model file")->required();
  command->add_option("--ply", args->ply, "Mesh with vertex colours, binary PLY");
  command->add_option("--colmap", args->colmap, "Directory for cameras.txt, images.txt, points3D.txt, images/");
  command->callback([args] {
    if (args->ply.empty() && args->colmap.empty()) {
      std::cerr << "diminish: model export needs --ply OUT.ply and/or --colmap DIR\n";
      exitCode() = 2;
      return;
    }
    reportingFailures([&] {
      const TexturedModel model = ModelStore::open(args->file, readingOptions()).load();
      if (!args->ply.empty()) {
        exportPly(model, args->ply);
        std::printf("%s: %zu vertices, %zu faces\n", args->ply.c_str(), model.vertices.size(), model.triangles.size());
      }
      if (!args->colmap.empty()) {
        const ColmapExportSummary summary = exportColmap(model, args->colmap);
        std::printf("%s: %zu cameras, %zu images, %zu points, %zu observations\n", args->colmap.c_str(),
                    summary.cameras, summary.images, summary.points, summary.observations);
      }
    });
  });
}

void addRecover(CLI::App& model) {
  auto file = std::make_shared<std::string>();
  CLI::App* recover = model.add_subcommand(
      "recover", "Open a model for writing: rolls back a transaction a crash interrupted and migrates an older format "
                 "in place");
  recover->add_option("FILE", *file, "Model file")->required();
  recover->callback([file] {
    reportingFailures([&] {
      OpenOptions options = readingOptions();
      options.read_only = false;
      const ModelStore store = ModelStore::open(*file, options);
      std::printf("%s: format %d (was %d), %lld keyframes\n", file->c_str(), store.formatVersionOnDisk(),
                  store.openedFormatVersion(), static_cast<long long>(store.keyframeCount()));
    });
  });
}

// Brings an older model to the current format and stores the relocalization features of the
// current [diminish] settings with every keyframe (model format 4), so that loading it later
// detects and triangulates nothing.
void addUpgrade(CLI::App& model) {
  auto file = std::make_shared<std::string>();
  CLI::App* upgrade = model.add_subcommand(
      "upgrade", "Migrate a model to the current format and store its keyframes' relocalization features");
  upgrade->add_option("FILE", *file, "Model file")->required();
  upgrade->callback([file] {
    reportingFailures([&] {
      OpenOptions options = readingOptions();
      options.read_only = false;
      ModelStore store = ModelStore::open(*file, options);
      TexturedModel loaded = store.load();
      const TrackingOptions tracking = diminishOptionsFrom(settings()).tracking;
      Relocalizer relocalizer(tracking);
      relocalizer.build(loaded);
      if (relocalizer.builtFromStoredFeatures()) {
        std::printf("%s: format %d (was %d); relocalization features already stored for %zu of %zu keyframes\n", file->c_str(),
                    store.formatVersionOnDisk(), store.openedFormatVersion(), relocalizer.keyframeCount(),
                    loaded.keyframes.size());
        return;
      }
      relocalizer.storeFeatures(loaded);
      size_t stored = 0, features = 0;
      for (const Keyframe& kf : loaded.keyframes) {
        store.writeKeyframeFeatures(kf.id, kf.features);
        if (!kf.features.empty()) ++stored;
        features += kf.features.pixels.size();
      }
      std::printf("%s: format %d (was %d); stored %zu relocalization features for %zu of %zu keyframes (%s)\n", file->c_str(),
                  store.formatVersionOnDisk(), store.openedFormatVersion(), features, stored, loaded.keyframes.size(),
                  relocalizer.featureKind().c_str());
    });
  });
}

}  // namespace

void addModelCommand(CLI::App& app) {
  CLI::App* model = app.add_subcommand("model", "Inspect, check and convert T-3DM model files");
  model->require_subcommand(1);
  addInfo(*model);
  addVerify(*model);
  addExport(*model);
  addRecover(*model);
  addUpgrade(*model);
}

}  // namespace diminish::tool
