// TUM RGB-D sequences (https://cvg.cit.tum.de/data/datasets/rgbd-dataset/file_formats):
// rgb.txt lists `timestamp filename`, groundtruth.txt `timestamp tx ty tz qx qy qz qw`: the
// colour camera's optical centre and orientation in the motion-capture world (camera-to-world).
// Lines starting with '#' are comments. The shared data's colmap/reference-poses.txt has the
// same shape with a frame index in place of the timestamp.
#include <algorithm>
#include <array>
#include <cmath>

#include "hal/camera/datasets/readers.h"
#include "hal/camera/datasets/text_parsing.h"

namespace diminish::hal {

namespace fs = std::filesystem;

namespace {

// "1305031102.175304" exactly in nanoseconds (a double would round it to a fraction of a
// microsecond); other spellings of a number go through double.
std::optional<int64_t> parseTimestampNs(std::string_view token) {
  const size_t dot = token.find('.');
  const std::string_view whole = token.substr(0, dot);
  std::string_view fraction = dot == std::string_view::npos ? std::string_view{} : token.substr(dot + 1);
  const bool plain = !whole.empty() && whole.size() <= 10 && fraction.size() <= 9 &&
                     std::all_of(whole.begin(), whole.end(), [](char c) { return c >= '0' && c <= '9'; }) &&
                     std::all_of(fraction.begin(), fraction.end(), [](char c) { return c >= '0' && c <= '9'; });
  if (plain && *text::parseInt(whole) < 9'000'000'000) {
    int64_t ns = *text::parseInt(whole) * 1'000'000'000;
    int64_t scale = 100'000'000;
    for (char c : fraction) {
      ns += (c - '0') * scale;
      scale /= 10;
    }
    return ns;
  }
  const auto seconds = text::parseDouble(token);
  if (!seconds || std::abs(*seconds) > 9e9) return std::nullopt;
  return std::llround(*seconds * 1e9);
}

}  // namespace

Result<std::vector<TrajectoryPose>> readTrajectory(const fs::path& file) {
  auto contents = text::readFile(file);
  if (!contents) return Failure{contents.error()};
  std::vector<TrajectoryPose> poses;
  for (const text::Line& line : text::splitLines(*contents)) {
    if (text::isBlankOrComment(line.text)) continue;
    const auto tokens = text::splitWhitespace(line.text);
    if (tokens.size() != 8)
      return Failure{
          text::where(file, line.number,
                      "expected 'stamp tx ty tz qx qy qz qw', found " + std::to_string(tokens.size()) + " fields")};
    double v[8];
    for (int k = 0; k < 8; ++k) {
      const auto value = text::parseDouble(tokens[k]);
      if (!value) return Failure{text::where(file, line.number, text::quoted(tokens[k]) + " is not a finite number")};
      v[k] = *value;
    }
    const auto q = text::unitQuaternion(v[7], v[4], v[5], v[6]);
    if (!q) return Failure{text::where(file, line.number, "qx qy qz qw is not a unit quaternion")};
    poses.push_back({v[0], CameraToWorld{q->toRotationMatrix(), {v[1], v[2], v[3]}}});
  }
  if (poses.empty()) return Failure{file.string() + ": holds no pose"};
  return poses;
}

Result<Dataset> readTum(const fs::path& dir_or_rgb, const TumOptions& options) {
  std::error_code ec;
  const bool given_file = fs::is_regular_file(dir_or_rgb, ec);
  const fs::path dir = given_file ? dir_or_rgb.parent_path() : dir_or_rgb;
  const fs::path rgb_file = given_file ? dir_or_rgb : dir / "rgb.txt";
  auto contents = text::readFile(rgb_file);
  if (!contents) return Failure{contents.error()};

  Dataset dataset;
  dataset.format = "tum";
  dataset.origin = dir;
  std::vector<double> view_seconds;
  for (const text::Line& line : text::splitLines(*contents)) {
    if (text::isBlankOrComment(line.text)) continue;
    const auto tokens = text::splitWhitespace(line.text);
    if (tokens.size() != 2)
      return Failure{text::where(rgb_file, line.number,
                                 "expected 'timestamp filename', found " + std::to_string(tokens.size()) + " fields")};
    const auto stamp = parseTimestampNs(tokens[0]);
    if (!stamp) return Failure{text::where(rgb_file, line.number, text::quoted(tokens[0]) + " is not a timestamp")};
    if (!dataset.views.empty() && *stamp <= *dataset.views.back().timestamp_ns)
      return Failure{text::where(rgb_file, line.number, "timestamps do not increase")};
    DatasetView view;
    view.name = std::string(tokens[1]);
    view.image_path = dir / view.name;
    if (!fs::is_regular_file(view.image_path, ec))
      return Failure{text::where(rgb_file, line.number, "image " + view.name + " does not exist")};
    view.timestamp_ns = *stamp;
    view_seconds.push_back(*text::parseDouble(tokens[0]));
    dataset.views.push_back(std::move(view));
  }
  if (dataset.views.empty()) return Failure{rgb_file.string() + ": lists no image"};

  // Each view takes the ground-truth pose nearest in time, when it is close enough.
  const fs::path groundtruth_file = dir / "groundtruth.txt";
  if (fs::exists(groundtruth_file, ec)) {
    auto trajectory = readTrajectory(groundtruth_file);
    if (!trajectory) return Failure{trajectory.error()};
    std::sort(trajectory->begin(), trajectory->end(),
              [](const TrajectoryPose& a, const TrajectoryPose& b) { return a.stamp < b.stamp; });
    for (size_t i = 0; i < dataset.views.size(); ++i) {
      const double t = view_seconds[i];
      auto after = std::lower_bound(trajectory->begin(), trajectory->end(), t,
                                    [](const TrajectoryPose& p, double s) { return p.stamp < s; });
      const TrajectoryPose* nearest = nullptr;
      if (after != trajectory->end()) nearest = &*after;
      if (after != trajectory->begin() && (!nearest || t - std::prev(after)->stamp < nearest->stamp - t))
        nearest = &*std::prev(after);
      if (nearest && std::abs(nearest->stamp - t) <= options.max_time_difference_s)
        dataset.views[i].ground_truth = nearest->camera_to_world.inverse();
    }
  }

  if (options.intrinsics) {
    CameraIntrinsics c = *options.intrinsics;
    if (c.width <= 0 || c.height <= 0) {
      auto size = probeImageSize(dataset.views.front().image_path);
      if (!size) return Failure{size.error()};
      c.width = size->width;
      c.height = size->height;
    }
    if (const std::string why = c.validationError(); !why.empty()) return Failure{"TUM intrinsics: " + why};
    dataset.intrinsics = c;
  }
  return dataset;
}

Result<CameraIntrinsics> tumFreiburgIntrinsics(std::string_view camera) {
  // TUM's published colour-camera calibration, distortion d0..d4 in OpenCV order (k1 k2 p1 p2 k3).
  struct Kinect {
    const char* name;
    double fx, fy, cx, cy;
    std::array<double, 5> d;
  };
  static const Kinect kKinects[] = {
      {"fr1", 517.3, 516.5, 318.6, 255.3, {0.2624, -0.9531, -0.0054, 0.0026, 1.1633}},
      {"fr2", 520.9, 521.0, 325.1, 249.7, {0.2312, -0.7849, -0.0033, -0.0001, 0.9172}},
      {"fr3", 535.4, 539.2, 320.1, 247.6, {0, 0, 0, 0, 0}},
  };
  for (const Kinect& k : kKinects) {
    if (camera != k.name) continue;
    CameraIntrinsics c = CameraIntrinsics::pinhole(640, 480, k.fx, k.fy, k.cx, k.cy);
    std::copy(k.d.begin(), k.d.end(), c.distortion.begin());
    return c;
  }
  return Failure{"unknown TUM camera " + text::quoted(camera) + " (fr1, fr2 or fr3)"};
}

}  // namespace diminish::hal
