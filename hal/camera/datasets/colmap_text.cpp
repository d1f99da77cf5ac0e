// COLMAP text models (https://colmap.github.io/format.html):
//   cameras.txt  CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]
//   images.txt   IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME, then a POINTS2D line (may be empty)
// The quaternion and translation are world-to-camera, OpenCV camera axes. COLMAP puts the centre
// of the top-left pixel at (0.5, 0.5); OpenCV at (0, 0): cx and cy lose 0.5 on the way in.
#include <algorithm>
#include <map>
#include <set>

#include "hal/camera/datasets/readers.h"
#include "hal/camera/datasets/text_parsing.h"

namespace diminish::hal {

namespace fs = std::filesystem;

namespace {

struct ModelSpec {
  const char* name;
  size_t param_count;
};
// The models whose distortion OpenCV's model holds exactly.
constexpr ModelSpec kSupportedModels[] = {{"SIMPLE_PINHOLE", 3}, {"PINHOLE", 4}, {"SIMPLE_RADIAL", 4},
                                          {"RADIAL", 5},         {"OPENCV", 8},  {"FULL_OPENCV", 12}};
constexpr const char* kOtherColmapModels[] = {"SIMPLE_RADIAL_FISHEYE", "RADIAL_FISHEYE", "OPENCV_FISHEYE", "FOV",
                                              "THIN_PRISM_FISHEYE"};
constexpr const char* kSupportedList = "SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV, FULL_OPENCV";

// Maps COLMAP's parameters onto the OpenCV model. `p` has the model's count.
CameraIntrinsics fromColmap(const std::string& model, int width, int height, const std::vector<double>& p) {
  CameraIntrinsics c;
  c.width = width;
  c.height = height;
  auto& d = c.distortion;
  if (model == "SIMPLE_PINHOLE" || model == "SIMPLE_RADIAL" || model == "RADIAL") {
    c.fx = c.fy = p[0];
    c.cx = p[1];
    c.cy = p[2];
    if (model != "SIMPLE_PINHOLE") d[0] = p[3];
    if (model == "RADIAL") d[1] = p[4];
  } else {  // PINHOLE, OPENCV, FULL_OPENCV: fx fy cx cy [k1 k2 p1 p2 [k3 k4 k5 k6]]
    c.fx = p[0];
    c.fy = p[1];
    c.cx = p[2];
    c.cy = p[3];
    for (size_t k = 4; k < p.size(); ++k) d[k - 4] = p[k];
  }
  c.cx -= 0.5;
  c.cy -= 0.5;
  return c;
}

Result<std::map<int64_t, CameraIntrinsics>> readCameras(const fs::path& file) {
  auto contents = text::readFile(file);
  if (!contents) return Failure{contents.error()};
  std::map<int64_t, CameraIntrinsics> cameras;
  for (const text::Line& line : text::splitLines(*contents)) {
    if (text::isBlankOrComment(line.text)) continue;
    const auto tokens = text::splitWhitespace(line.text);
    if (tokens.size() < 4)
      return Failure{text::where(file, line.number, "expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]")};
    const auto id = text::parseInt(tokens[0]);
    if (!id)
      return Failure{text::where(file, line.number, "camera id " + text::quoted(tokens[0]) + " is not an integer")};
    const std::string model(tokens[1]);
    const ModelSpec* spec = nullptr;
    for (const ModelSpec& s : kSupportedModels)
      if (model == s.name) spec = &s;
    if (!spec) {
      const bool known = std::find(std::begin(kOtherColmapModels), std::end(kOtherColmapModels), model) !=
                         std::end(kOtherColmapModels);
      return Failure{text::where(
          file, line.number,
          (known ? "camera model " + model + " is not supported" : "unknown camera model " + text::quoted(model)) +
              " (supported: " + kSupportedList + ")")};
    }
    const auto width = text::parseInt(tokens[2]);
    const auto height = text::parseInt(tokens[3]);
    if (!width || !height || *width <= 0 || *height <= 0 || *width > 1000000 || *height > 1000000)
      return Failure{text::where(
          file, line.number,
          "image size " + std::string(tokens[2]) + " x " + std::string(tokens[3]) + " is not positive whole pixels")};
    if (tokens.size() - 4 != spec->param_count)
      return Failure{text::where(file, line.number,
                                 model + " takes " + std::to_string(spec->param_count) + " parameters, found " +
                                     std::to_string(tokens.size() - 4))};
    std::vector<double> params;
    for (size_t k = 4; k < tokens.size(); ++k) {
      const auto value = text::parseDouble(tokens[k]);
      if (!value) return Failure{text::where(file, line.number, text::quoted(tokens[k]) + " is not a finite number")};
      params.push_back(*value);
    }
    const CameraIntrinsics c = fromColmap(model, static_cast<int>(*width), static_cast<int>(*height), params);
    if (const std::string why = c.validationError(); !why.empty())
      return Failure{text::where(file, line.number, "camera " + std::to_string(*id) + ": " + why)};
    if (!cameras.emplace(*id, c).second)
      return Failure{text::where(file, line.number, "camera id " + std::to_string(*id) + " appears twice")};
  }
  if (cameras.empty()) return Failure{file.string() + ": lists no camera"};
  return cameras;
}

struct ColmapImage {
  std::string name;
  int64_t camera_id = 0;
  WorldToCamera pose;
};

Result<std::vector<ColmapImage>> readImages(const fs::path& file, const std::map<int64_t, CameraIntrinsics>& cameras) {
  auto contents = text::readFile(file);
  if (!contents) return Failure{contents.error()};
  const auto lines = text::splitLines(*contents);
  std::vector<ColmapImage> images;
  std::set<int64_t> ids;
  std::set<std::string> names;
  for (size_t i = 0; i < lines.size(); ++i) {
    const text::Line& line = lines[i];
    if (text::isBlankOrComment(line.text)) continue;
    const auto tokens = text::splitWhitespace(line.text);
    if (tokens.size() < 10)
      return Failure{text::where(
          file, line.number,
          "expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME, found " + std::to_string(tokens.size()) + " fields")};
    const auto id = text::parseInt(tokens[0]);
    if (!id)
      return Failure{text::where(file, line.number, "image id " + text::quoted(tokens[0]) + " is not an integer")};
    double v[7];
    for (int k = 0; k < 7; ++k) {
      const auto value = text::parseDouble(tokens[k + 1]);
      if (!value)
        return Failure{text::where(file, line.number, text::quoted(tokens[k + 1]) + " is not a finite number")};
      v[k] = *value;
    }
    const auto q = text::unitQuaternion(v[0], v[1], v[2], v[3]);
    if (!q) return Failure{text::where(file, line.number, "QW QX QY QZ is not a unit quaternion")};
    const auto camera_id = text::parseInt(tokens[8]);
    if (!camera_id || !cameras.count(*camera_id))
      return Failure{text::where(file, line.number, "camera " + text::quoted(tokens[8]) + " is not in cameras.txt")};
    // NAME is the rest of the line.
    const std::string name(text::trim(line.text.substr(static_cast<size_t>(tokens[9].data() - line.text.data()))));
    if (!ids.insert(*id).second)
      return Failure{text::where(file, line.number, "image id " + std::to_string(*id) + " appears twice")};
    if (!names.insert(name).second) return Failure{text::where(file, line.number, "image " + name + " appears twice")};
    // The next line lists the image's 2D points as X Y POINT3D_ID triples; it may be empty.
    if (i + 1 < lines.size()) {
      ++i;
      if (text::countTokens(lines[i].text) % 3 != 0)
        return Failure{text::where(file, lines[i].number, "POINTS2D is not a list of X Y POINT3D_ID triples")};
    }
    images.push_back({name, *camera_id, WorldToCamera::fromRt(q->toRotationMatrix(), {v[4], v[5], v[6]})});
  }
  if (images.empty()) return Failure{file.string() + ": lists no image"};
  return images;
}

bool holdsAll(const fs::path& root, const std::vector<ColmapImage>& images) {
  std::error_code ec;
  for (const auto& image : images)
    if (!fs::is_regular_file(root / image.name, ec)) return false;
  return true;
}

Result<fs::path> findImageRoot(const fs::path& model_dir, const std::vector<ColmapImage>& images) {
  std::error_code ec;
  const fs::path model = fs::absolute(model_dir, ec).lexically_normal();
  std::vector<fs::path> candidates = {model / "images"};
  fs::path level = model;
  for (int up = 0; up < 2 && level.has_parent_path() && level.parent_path() != level; ++up) {
    level = level.parent_path();
    candidates.push_back(level / "images");
    candidates.push_back(level);
    std::vector<fs::path> subfolders;
    for (fs::directory_iterator it(level, ec), end; !ec && it != end; it.increment(ec)) {
      std::error_code type_ec;
      if (it->is_directory(type_ec)) subfolders.push_back(it->path());
    }
    std::sort(subfolders.begin(), subfolders.end());
    candidates.insert(candidates.end(), subfolders.begin(), subfolders.end());
  }
  candidates.push_back(model);
  for (const fs::path& root : candidates)
    if (holdsAll(root, images)) return root;
  return Failure{model_dir.string() + ": could not find the images images.txt names (e.g. " + images.front().name +
                 ") in an images/ folder or the folders around the model; give the image root"};
}

}  // namespace

Result<Dataset> readColmapText(const fs::path& model_dir, const ColmapOptions& options) {
  std::error_code ec;
  const fs::path cameras_file = model_dir / "cameras.txt", images_file = model_dir / "images.txt";
  if (!fs::exists(cameras_file, ec) && fs::exists(model_dir / "cameras.bin", ec))
    return Failure{model_dir.string() +
                   ": holds a binary COLMAP model; convert it with "
                   "'colmap model_converter --output_type TXT'"};
  auto cameras = readCameras(cameras_file);
  if (!cameras) return Failure{cameras.error()};
  auto images = readImages(images_file, *cameras);
  if (!images) return Failure{images.error()};

  fs::path root = options.image_root;
  if (root.empty()) {
    auto found = findImageRoot(model_dir, *images);
    if (!found) return Failure{found.error()};
    root = *found;
  } else {
    for (const auto& image : *images)
      if (!fs::is_regular_file(root / image.name, ec))
        return Failure{images_file.string() + ": image " + image.name + " is not in " + root.string()};
  }

  std::sort(images->begin(), images->end(),
            [](const ColmapImage& a, const ColmapImage& b) { return naturalLess(a.name, b.name); });
  Dataset dataset;
  dataset.format = "colmap";
  dataset.origin = model_dir;
  std::set<int64_t> used_cameras;
  for (const auto& image : *images) used_cameras.insert(image.camera_id);
  if (used_cameras.size() == 1) dataset.intrinsics = cameras->at(*used_cameras.begin());
  for (const auto& image : *images) {
    DatasetView view;
    view.image_path = root / image.name;
    view.name = image.name;
    view.ground_truth = image.pose;
    if (used_cameras.size() > 1) view.intrinsics = cameras->at(image.camera_id);
    dataset.views.push_back(std::move(view));
  }
  return dataset;
}

}  // namespace diminish::hal
