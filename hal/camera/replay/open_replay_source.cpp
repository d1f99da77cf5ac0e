#include "hal/camera/replay/open_replay_source.h"

#include <algorithm>

namespace diminish::hal {

namespace fs = std::filesystem;

namespace {

bool isKind(std::string_view s) {
  const auto& kinds = replayKinds();
  return std::find(kinds.begin(), kinds.end(), s) != kinds.end();
}

std::string kindList() {
  std::string s;
  for (const auto& k : replayKinds()) s += (s.empty() ? "" : ", ") + k;
  return s;
}

bool pathExists(const fs::path& p) {
  std::error_code ec;
  return fs::exists(p, ec);
}

bool hasParFile(const fs::path& dir) {
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.size() > 8 && name.ends_with("_par.txt")) return true;
  }
  return false;
}

// A folder that is a COLMAP model (text, or binary for the reader to explain), or holds one in
// colmap/, sparse/0/ or sparse/.
std::optional<fs::path> colmapModelIn(const fs::path& dir) {
  for (const fs::path& candidate : {dir, dir / "colmap", dir / "sparse" / "0", dir / "sparse"}) {
    const bool cameras = pathExists(candidate / "cameras.txt") || pathExists(candidate / "cameras.bin");
    const bool images = pathExists(candidate / "images.txt") || pathExists(candidate / "images.bin");
    if (cameras && images) return candidate;
  }
  return std::nullopt;
}

// Fills a zero image size from the dataset's first image and checks the result.
Result<CameraIntrinsics> completeSize(CameraIntrinsics c, const Dataset& dataset) {
  if (c.width <= 0 || c.height <= 0) {
    auto size = probeImageSize(dataset.views.front().image_path);
    if (!size) return Failure{size.error()};
    c.width = size->width;
    c.height = size->height;
  }
  if (const std::string why = c.validationError(); !why.empty()) return Failure{"intrinsics: " + why};
  return c;
}

// The calibration the options give (file or value), with a zero size left for the caller.
Result<std::optional<CameraIntrinsics>> givenIntrinsics(const ReplaySourceOptions& options) {
  if (!options.intrinsics_file.empty() && options.intrinsics)
    return Failure{"give the intrinsics as a file or as a value, not both"};
  if (options.intrinsics) return std::optional<CameraIntrinsics>(*options.intrinsics);
  if (options.intrinsics_file.empty()) return std::optional<CameraIntrinsics>();
  auto c = readIntrinsicsText(options.intrinsics_file, cv::Size());
  if (!c) return Failure{c.error()};
  return std::optional<CameraIntrinsics>(*c);
}

}  // namespace

const std::vector<std::string>& replayKinds() {
  static const std::vector<std::string> kinds = {"video", "image-dir", "middlebury", "nerf", "colmap", "tum", "visp"};
  return kinds;
}

Result<SourceLocation> locateReplaySource(const std::string& spec, const ReplaySourceOptions& options) {
  std::string kind = options.kind;
  fs::path path = spec;
  if (const size_t colon = spec.find(':'); colon != std::string::npos && isKind(spec.substr(0, colon))) {
    const std::string prefix = spec.substr(0, colon);
    if (!kind.empty() && kind != prefix) return Failure{"the source says " + prefix + " but the kind given is " + kind};
    kind = prefix;
    path = spec.substr(colon + 1);
  }
  if (!kind.empty() && !isKind(kind)) return Failure{"unknown source kind '" + kind + "' (one of " + kindList() + ")"};
  if (path.empty()) return Failure{"no source path given"};
  if (!pathExists(path)) return Failure{path.string() + ": does not exist"};
  std::error_code ec;
  const bool dir = fs::is_directory(path, ec);
  if (!options.visp_xml.empty()) {
    if (kind.empty()) kind = "visp";
    if (kind != "visp") return Failure{"a ViSP XML was given, but the source kind is " + kind};
  }
  if (!kind.empty()) {
    if (kind == "colmap" && dir)
      if (auto model = colmapModelIn(path)) path = *model;
    return SourceLocation{kind, path};
  }

  if (!dir) {
    const std::string name = path.filename().string();
    if (name.ends_with(".json")) return SourceLocation{"nerf", path};
    if (name.ends_with("_par.txt")) return SourceLocation{"middlebury", path};
    if (name == "rgb.txt") return SourceLocation{"tum", path};
    if (name == "cameras.txt" || name == "images.txt") return SourceLocation{"colmap", path.parent_path()};
    if (hasImageExtension(path)) return Failure{path.string() + ": a single image is not a sequence; give its folder"};
    return SourceLocation{"video", path};
  }
  if (hasParFile(path)) return SourceLocation{"middlebury", path};
  if (pathExists(path / "transforms.json") || pathExists(path / "transforms_train.json"))
    return SourceLocation{"nerf", path};
  if (auto model = colmapModelIn(path)) return SourceLocation{"colmap", *model};
  if (pathExists(path / "rgb.txt")) return SourceLocation{"tum", path};
  if (listImageFiles(path)) return SourceLocation{"image-dir", path};
  return Failure{path.string() +
                 ": cannot tell what it holds: no *_par.txt, transforms.json, COLMAP model (here, in colmap/ "
                 "or sparse/0/), rgb.txt or images"};
}

namespace {

Result<Dataset> readDatasetAt(const SourceLocation& location, const ReplaySourceOptions& options) {
  const std::string& kind = location.kind;
  const fs::path& path = location.path;
  if (kind == "middlebury") return readMiddlebury(path);
  if (kind == "nerf") return readNerf(path);
  if (kind == "colmap") return readColmapText(path, ColmapOptions{options.colmap_image_root});
  if (kind == "visp") {
    if (options.visp_xml.empty()) return Failure{"a visp source needs its ViSP camera XML file"};
    return readVispSequence(path, options.visp_xml, options.visp_camera);
  }
  if (kind == "tum") return readTum(path, TumOptions{std::nullopt, options.tum_max_time_difference_s});
  if (kind == "image-dir") return readImageDirectory(path);
  return Failure{path.string() + ": a " + kind + " source, not a dataset of image files"};
}

Result<Dataset> openDatasetAt(const SourceLocation& location, const ReplaySourceOptions& options) {
  auto given = givenIntrinsics(options);
  if (!given) return Failure{given.error()};
  const std::string& kind = location.kind;
  const bool carries_calibration = kind == "middlebury" || kind == "nerf" || kind == "colmap" || kind == "visp";
  if (carries_calibration && *given)
    return Failure{kind + " sources carry their own calibration; extra intrinsics apply to video, image-dir and tum"};
  auto dataset = readDatasetAt(location, options);
  if (!dataset) return dataset;
  if (*given) {
    auto complete = completeSize(**given, *dataset);
    if (!complete) return Failure{complete.error()};
    dataset->intrinsics = *complete;
  }
  return dataset;
}

}  // namespace

Result<Dataset> openDataset(const std::string& spec, const ReplaySourceOptions& options) {
  auto location = locateReplaySource(spec, options);
  if (!location) return Failure{location.error()};
  return openDatasetAt(*location, options);
}

Result<std::unique_ptr<ReplaySource>> openReplaySource(const std::string& spec, const ReplaySourceOptions& options) {
  auto location = locateReplaySource(spec, options);
  if (!location) return Failure{location.error()};
  if (location->kind == "video") {
    auto given = givenIntrinsics(options);
    if (!given) return Failure{given.error()};
    return ReplaySource::fromVideo(location->path, options.replay, *given);
  }
  auto dataset = openDatasetAt(*location, options);
  if (!dataset) return Failure{dataset.error()};
  return ReplaySource::fromDataset(std::move(*dataset), options.replay);
}

}  // namespace diminish::hal
