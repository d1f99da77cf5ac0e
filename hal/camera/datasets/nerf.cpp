// NeRF / instant-ngp / nerfstudio transforms.json. Each frame's transform_matrix is
// camera-to-world with OpenGL camera axes (x right, y up, z backward); ours are OpenCV's
// (x right, y down, z forward), so the camera's y and z axes are flipped. instant-ngp and
// nerfstudio (like COLMAP, whose numbers colmap2nerf copies) put pixel centres at +0.5, so
// cx and cy lose 0.5 to reach OpenCV's convention; their default is the image centre w/2, h/2.
#include <cmath>

#include <nlohmann/json.hpp>

#include "hal/camera/datasets/readers.h"
#include "hal/camera/datasets/text_parsing.h"

namespace diminish::hal {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// The calibration keys a file or frame may carry; per-frame keys override the file's.
struct CameraKeys {
  std::optional<double> fl_x, fl_y, cx, cy, w, h, k1, k2, k3, k4, p1, p2, angle_x, angle_y;
};

// Reads the keys present in `object` into `keys`; a key holding anything but a finite number
// is an error (nlohmann reads NaN written as a bare word as a parse error already).
std::string readCameraKeys(const json& object, CameraKeys& keys) {
  const std::pair<const char*, std::optional<double> CameraKeys::*> fields[] = {
      {"fl_x", &CameraKeys::fl_x},
      {"fl_y", &CameraKeys::fl_y},
      {"cx", &CameraKeys::cx},
      {"cy", &CameraKeys::cy},
      {"w", &CameraKeys::w},
      {"h", &CameraKeys::h},
      {"k1", &CameraKeys::k1},
      {"k2", &CameraKeys::k2},
      {"k3", &CameraKeys::k3},
      {"k4", &CameraKeys::k4},
      {"p1", &CameraKeys::p1},
      {"p2", &CameraKeys::p2},
      {"camera_angle_x", &CameraKeys::angle_x},
      {"camera_angle_y", &CameraKeys::angle_y}};
  for (const auto& [name, member] : fields) {
    const auto it = object.find(name);
    if (it == object.end() || it->is_null()) continue;
    if (!it->is_number() || !std::isfinite(it->get<double>()))
      return std::string("'") + name + "' is not a finite number: " + it->dump();
    keys.*member = it->get<double>();
  }
  return {};
}

std::string checkCameraModel(const json& object) {
  if (const auto it = object.find("is_fisheye"); it != object.end() && it->is_boolean() && it->get<bool>())
    return "fisheye cameras (is_fisheye) are not supported; only the OpenCV pinhole model is";
  if (const auto it = object.find("camera_model"); it != object.end()) {
    if (!it->is_string()) return "'camera_model' is not a string";
    const std::string model = it->get<std::string>();
    if (model != "OPENCV" && model != "PINHOLE" && model != "SIMPLE_PINHOLE")
      return "camera_model " + model + " is not supported (OPENCV, PINHOLE and SIMPLE_PINHOLE are)";
  }
  return {};
}

Result<CameraIntrinsics> intrinsicsFrom(const CameraKeys& keys, const std::optional<cv::Size>& image_size) {
  const double w = keys.w ? *keys.w : image_size ? image_size->width : 0;
  const double h = keys.h ? *keys.h : image_size ? image_size->height : 0;
  if (w <= 0 || h <= 0 || w != std::floor(w) || h != std::floor(h) || w > 1e6 || h > 1e6)
    return Failure{"image size w x h = " + std::to_string(w) + " x " + std::to_string(h) +
                   " is not positive whole pixels"};
  double fx = 0;
  if (keys.fl_x) {
    fx = *keys.fl_x;
  } else if (keys.angle_x) {
    if (*keys.angle_x <= 0 || *keys.angle_x >= M_PI) return Failure{"camera_angle_x is not in (0, pi)"};
    fx = 0.5 * w / std::tan(0.5 * *keys.angle_x);
  } else {
    return Failure{"no focal length: give fl_x or camera_angle_x"};
  }
  double fy = fx;
  if (keys.fl_y) {
    fy = *keys.fl_y;
  } else if (keys.angle_y) {
    if (*keys.angle_y <= 0 || *keys.angle_y >= M_PI) return Failure{"camera_angle_y is not in (0, pi)"};
    fy = 0.5 * h / std::tan(0.5 * *keys.angle_y);
  }
  if (keys.k4 && *keys.k4 != 0) return Failure{"k4 is not a term of the OpenCV pinhole distortion model"};
  const double cx = (keys.cx ? *keys.cx : 0.5 * w) - 0.5;
  const double cy = (keys.cy ? *keys.cy : 0.5 * h) - 0.5;
  CameraIntrinsics c = CameraIntrinsics::pinhole(static_cast<int>(w), static_cast<int>(h), fx, fy, cx, cy);
  c.distortion[0] = keys.k1.value_or(0);
  c.distortion[1] = keys.k2.value_or(0);
  c.distortion[2] = keys.p1.value_or(0);
  c.distortion[3] = keys.p2.value_or(0);
  c.distortion[4] = keys.k3.value_or(0);
  if (const std::string why = c.validationError(); !why.empty()) return Failure{why};
  return c;
}

Result<WorldToCamera> poseFrom(const json& matrix) {
  if (!matrix.is_array() || matrix.size() < 3 || matrix.size() > 4)
    return Failure{"transform_matrix is not a 4x4 (or 3x4) array"};
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  for (size_t r = 0; r < matrix.size(); ++r) {
    if (!matrix[r].is_array() || matrix[r].size() != 4)
      return Failure{"transform_matrix row " + std::to_string(r) + " does not hold 4 numbers"};
    for (size_t c = 0; c < 4; ++c) {
      const json& v = matrix[r][c];
      if (!v.is_number() || !std::isfinite(v.get<double>()))
        return Failure{"transform_matrix holds " + v.dump() + ", not a finite number"};
      m(r, c) = v.get<double>();
    }
  }
  if ((m.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-6)
    return Failure{"transform_matrix's last row is not 0 0 0 1"};
  const auto rotation = text::rigidRotation(m.topLeftCorner<3, 3>());
  if (!rotation) return Failure{"transform_matrix is not a rigid motion (its 3x3 part is no rotation)"};
  // OpenGL camera axes to OpenCV ones: flip the camera's y and z.
  const Eigen::Matrix3d gl_to_cv = Eigen::Vector3d(1, -1, -1).asDiagonal();
  const CameraToWorld camera_to_world{*rotation * gl_to_cv, m.topRightCorner<3, 1>()};
  return camera_to_world.inverse();
}

// file_path may leave out the extension (the original NeRF synthetic scenes do).
std::optional<fs::path> resolveImage(const fs::path& base, const std::string& file_path) {
  const fs::path p = (base / file_path).lexically_normal();
  std::error_code ec;
  if (fs::is_regular_file(p, ec)) return p;
  if (p.has_extension()) return std::nullopt;
  for (const char* ext : {".png", ".jpg", ".jpeg", ".PNG", ".JPG", ".pgm"}) {
    fs::path candidate = p;
    candidate += ext;
    if (fs::is_regular_file(candidate, ec)) return candidate;
  }
  return std::nullopt;
}

}  // namespace

Result<Dataset> readNerf(const fs::path& transforms_or_dir) {
  fs::path file = transforms_or_dir;
  std::error_code ec;
  if (fs::is_directory(file, ec)) {
    file = transforms_or_dir / "transforms.json";
    if (!fs::exists(file, ec) && fs::exists(transforms_or_dir / "transforms_train.json", ec))
      file = transforms_or_dir / "transforms_train.json";
  }
  auto contents = text::readFile(file);
  if (!contents) return Failure{contents.error()};
  json root;
  try {
    root = json::parse(*contents);
  } catch (const json::exception& e) {
    return Failure{file.string() + ": not valid JSON: " + e.what()};
  }
  if (!root.is_object()) return Failure{file.string() + ": the top level is not a JSON object"};
  if (std::string why = checkCameraModel(root); !why.empty()) return Failure{file.string() + ": " + why};
  CameraKeys file_keys;
  if (std::string why = readCameraKeys(root, file_keys); !why.empty()) return Failure{file.string() + ": " + why};
  const auto frames = root.find("frames");
  if (frames == root.end() || !frames->is_array() || frames->empty())
    return Failure{file.string() + ": has no non-empty 'frames' array"};

  Dataset dataset;
  dataset.format = "nerf";
  dataset.origin = file;
  std::optional<cv::Size> probed_size;  // first image's size, used when w and h are absent
  for (size_t i = 0; i < frames->size(); ++i) {
    const json& frame = (*frames)[i];
    const std::string context = file.string() + ": frame " + std::to_string(i) + ": ";
    if (!frame.is_object()) return Failure{context + "is not a JSON object"};
    const auto file_path = frame.find("file_path");
    if (file_path == frame.end() || !file_path->is_string()) return Failure{context + "has no 'file_path' string"};
    const auto matrix = frame.find("transform_matrix");
    if (matrix == frame.end()) return Failure{context + "has no 'transform_matrix'"};
    if (std::string why = checkCameraModel(frame); !why.empty()) return Failure{context + why};

    DatasetView view;
    view.name = file_path->get<std::string>();
    const auto image = resolveImage(file.parent_path(), view.name);
    if (!image) return Failure{context + "image " + view.name + " does not exist"};
    view.image_path = *image;
    auto pose = poseFrom(*matrix);
    if (!pose) return Failure{context + pose.error()};
    view.ground_truth = *pose;

    CameraKeys keys = file_keys;
    if (std::string why = readCameraKeys(frame, keys); !why.empty()) return Failure{context + why};
    if ((!keys.w || !keys.h) && !probed_size) {
      auto size = probeImageSize(view.image_path);
      if (!size) return Failure{context + size.error()};
      probed_size = *size;
    }
    auto intrinsics = intrinsicsFrom(keys, probed_size);
    if (!intrinsics) return Failure{context + intrinsics.error()};
    view.intrinsics = *intrinsics;
    dataset.views.push_back(std::move(view));
  }
  // One shared calibration when every frame has the same one (the common case).
  bool shared = true;
  for (const auto& v : dataset.views) shared = shared && *v.intrinsics == *dataset.views.front().intrinsics;
  if (shared) {
    dataset.intrinsics = dataset.views.front().intrinsics;
    for (auto& v : dataset.views) v.intrinsics.reset();
  }
  return dataset;
}

}  // namespace diminish::hal
