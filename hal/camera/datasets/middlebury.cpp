// Middlebury multi-view stereo `*_par.txt` (Seitz et al.): a count line, then per image
// `name k11 k12 k13 k21 k22 k23 k31 k32 k33 r11 r12 r13 r21 r22 r23 r31 r32 r33 t1 t2 t3`
// with projection P = K [R | t]: [R | t] maps world points into the camera (OpenCV axes).
#include <cmath>

#include "hal/camera/datasets/readers.h"
#include "hal/camera/datasets/text_parsing.h"

namespace diminish::hal {

namespace fs = std::filesystem;

namespace {

Result<fs::path> findParFile(const fs::path& par_or_dir) {
  std::error_code ec;
  if (!fs::is_directory(par_or_dir, ec)) return par_or_dir;
  std::vector<fs::path> found;
  for (fs::directory_iterator it(par_or_dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.size() > 8 && name.ends_with("_par.txt")) found.push_back(it->path());
  }
  if (found.empty()) return Failure{par_or_dir.string() + ": holds no Middlebury *_par.txt file"};
  if (found.size() > 1)
    return Failure{par_or_dir.string() + ": holds several *_par.txt files (" + found[0].filename().string() + ", " +
                   found[1].filename().string() + ", ...); name the one to read"};
  return found.front();
}

}  // namespace

Result<Dataset> readMiddlebury(const fs::path& par_or_dir) {
  auto par = findParFile(par_or_dir);
  if (!par) return Failure{par.error()};
  const fs::path& file = *par;
  auto contents = text::readFile(file);
  if (!contents) return Failure{contents.error()};

  Dataset dataset;
  dataset.format = "middlebury";
  dataset.origin = file;
  std::optional<int64_t> declared_count;
  std::vector<Eigen::Matrix3d> view_k;
  for (const text::Line& line : text::splitLines(*contents)) {
    if (text::trim(line.text).empty()) continue;
    const auto tokens = text::splitWhitespace(line.text);
    if (!declared_count) {
      declared_count = tokens.size() == 1 ? text::parseInt(tokens[0]) : std::nullopt;
      if (!declared_count || *declared_count <= 0)
        return Failure{text::where(file, line.number,
                                   "expected the number of images, found " + text::quoted(text::trim(line.text)))};
      continue;
    }
    if (tokens.size() != 22)
      return Failure{text::where(
          file, line.number,
          "expected an image name and 21 numbers (K, R, t), found " + std::to_string(tokens.size()) + " fields")};
    double v[21];
    for (int k = 0; k < 21; ++k) {
      const auto value = text::parseDouble(tokens[k + 1]);
      if (!value)
        return Failure{text::where(file, line.number, text::quoted(tokens[k + 1]) + " is not a finite number")};
      v[k] = *value;
    }
    Eigen::Matrix3d k, r;
    k << v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8];
    r << v[9], v[10], v[11], v[12], v[13], v[14], v[15], v[16], v[17];
    const Eigen::Vector3d t(v[18], v[19], v[20]);
    if (std::abs(k(1, 0)) > 1e-9 || std::abs(k(2, 0)) > 1e-9 || std::abs(k(2, 1)) > 1e-9 ||
        std::abs(k(2, 2) - 1) > 1e-9)
      return Failure{text::where(file, line.number, "K is not upper triangular with k33 = 1")};
    if (std::abs(k(0, 1)) > 1e-6 * std::abs(k(0, 0)))
      return Failure{text::where(file, line.number, "K has a skew term, which the camera model cannot hold")};
    const auto rotation = text::rigidRotation(r);
    if (!rotation) return Failure{text::where(file, line.number, "R is not a rotation matrix")};

    DatasetView view;
    view.name = std::string(tokens[0]);
    view.image_path = file.parent_path() / view.name;
    std::error_code ec;
    if (!fs::is_regular_file(view.image_path, ec))
      return Failure{text::where(file, line.number, "image " + view.name + " does not exist")};
    view.ground_truth = WorldToCamera::fromRt(*rotation, t);
    dataset.views.push_back(std::move(view));
    view_k.push_back(k);
  }
  if (!declared_count) return Failure{file.string() + ": is empty"};
  if (static_cast<int64_t>(dataset.views.size()) != *declared_count)
    return Failure{file.string() + ": says " + std::to_string(*declared_count) + " images but lists " +
                   std::to_string(dataset.views.size())};

  // The file has no image size: the first image gives it (replay checks every frame against it).
  auto size = probeImageSize(dataset.views.front().image_path);
  if (!size) return Failure{size.error()};
  bool shared = true;
  for (const auto& k : view_k) shared = shared && k == view_k.front();
  for (size_t i = 0; i < view_k.size(); ++i) {
    const Eigen::Matrix3d& k = view_k[i];
    const CameraIntrinsics c = CameraIntrinsics::pinhole(size->width, size->height, k(0, 0), k(1, 1), k(0, 2), k(1, 2));
    if (const std::string why = c.validationError(); !why.empty())
      return Failure{file.string() + ": K of " + dataset.views[i].name + ": " + why};
    if (shared) {
      dataset.intrinsics = c;
      break;
    }
    dataset.views[i].intrinsics = c;
  }
  return dataset;
}

}  // namespace diminish::hal
