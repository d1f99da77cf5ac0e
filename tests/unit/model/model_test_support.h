// Helpers shared by the model tests: temporary directories, sample models, raw SQLite access for
// corrupting files, and running the diminish tool.
#pragma once

#include <sqlite3.h>
#include <stdlib.h>
#include <sys/wait.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "algo/model/model_store.h"
#include "algo/model/textured_model.h"

namespace diminish::test {

class TempDir {
 public:
  TempDir() {
    std::string pattern = (std::filesystem::temp_directory_path() / "diminish-model-XXXXXX").string();
    if (!mkdtemp(pattern.data())) throw std::runtime_error("mkdtemp failed");
    path_ = pattern;
  }
  ~TempDir() {
    std::error_code ignored;
    std::filesystem::remove_all(path_, ignored);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  std::string file(const std::string& name) const { return (path_ / name).string(); }

 private:
  std::filesystem::path path_;
};

inline std::vector<char> readBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

inline void writeBytes(const std::string& path, const std::vector<char>& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), std::streamsize(bytes.size()));
}

// Runs SQL on a file with a plain connection (no defensive settings): how the tests damage files.
inline void execSql(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr) != SQLITE_OK)
    throw std::runtime_error("cannot open " + path);
  char* message = nullptr;
  const int rc = sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &message);
  const std::string why = message ? message : "";
  sqlite3_free(message);
  sqlite3_close(db);
  if (rc != SQLITE_OK) throw std::runtime_error("SQL failed on " + path + ": " + why);
}

// Bytes as an SQL blob literal's hex digits: x'...'.
inline std::string sqlHex(const std::vector<uint8_t>& bytes) {
  static constexpr char kDigits[] = "0123456789abcdef";
  std::string hex;
  for (uint8_t b : bytes) {
    hex += kDigits[b >> 4];
    hex += kDigits[b & 15];
  }
  return hex;
}

// The first column of the first row of `sql`, as an integer (throws when there is no row).
inline int64_t queryInteger(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  sqlite3_stmt* statement = nullptr;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK ||
      sqlite3_prepare_v2(db, sql.c_str(), -1, &statement, nullptr) != SQLITE_OK) {
    const std::string why = sqlite3_errmsg(db);
    sqlite3_close(db);
    throw std::runtime_error("query failed on " + path + ": " + why);
  }
  const bool row = sqlite3_step(statement) == SQLITE_ROW;
  const int64_t value = row ? sqlite3_column_int64(statement, 0) : 0;
  sqlite3_finalize(statement);
  sqlite3_close(db);
  if (!row) throw std::runtime_error("no row for: " + sql);
  return value;
}

// A textured test image: smooth gradients plus a seeded pattern, so PNG has work to do.
inline cv::Mat patternImage(int width, int height, int channels, unsigned seed) {
  cv::Mat image(height, width, channels == 1 ? CV_8UC1 : CV_8UC3);
  cv::RNG random(seed);
  random.fill(image, cv::RNG::UNIFORM, 0, 256);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      if (channels == 1) image.at<uint8_t>(y, x) = uint8_t((x * 3 + y * 5 + (image.at<uint8_t>(y, x) & 7)) & 0xff);
      else {
        cv::Vec3b& p = image.at<cv::Vec3b>(y, x);
        p = {uint8_t((x + seed) & 0xff), uint8_t((y * 2) & 0xff), uint8_t((p[2] & 15) + 100)};
      }
    }
  return image;
}

inline WorldToCamera posesAroundOrigin(int index) {
  const Eigen::Matrix3d r =
      (Eigen::AngleAxisd(0.1 * index, Eigen::Vector3d::UnitY()) * Eigen::AngleAxisd(0.05, Eigen::Vector3d::UnitX()))
          .toRotationMatrix();
  return WorldToCamera::fromRt(r, Eigen::Vector3d(0.01 * index, -0.02, 2.0));
}

// Keyframe `index` of a small synthetic capture, looking at the origin from 2 units away.
inline Keyframe syntheticKeyframe(int index, int channels = 3, int width = 64, int height = 48) {
  Keyframe keyframe;
  keyframe.intrinsics = CameraIntrinsics::pinhole(width, height, 60.0, 61.0, width / 2.0 - 0.3, height / 2.0 + 0.2);
  keyframe.intrinsics.distortion = {-0.12, 0.03, 0.001, -0.0005, 0.002, 0, 0, 0};
  keyframe.pose = posesAroundOrigin(index);
  keyframe.timestamp_ns = 1'700'000'000'000'000'000LL + index * 33'333'333LL;
  keyframe.image = patternImage(width, height, channels, unsigned(index + 1));
  return keyframe;
}

// A grid of vertices in the plane z = 0 around the origin, two triangles per cell.
inline void gridGeometry(int columns, int rows, std::vector<Eigen::Vector3f>& vertices, std::vector<Triangle>& triangles) {
  vertices.clear();
  triangles.clear();
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < columns; ++c) vertices.emplace_back(0.1f * (c - columns / 2), 0.1f * (r - rows / 2), 0.01f * c);
  for (int r = 0; r + 1 < rows; ++r)
    for (int c = 0; c + 1 < columns; ++c) {
      const uint32_t a = r * columns + c, b = a + 1, d = a + columns, e = d + 1;
      triangles.push_back({a, b, e});
      triangles.push_back({a, e, d});
    }
}

inline ModelMetadata sampleMetadata() {
  ModelMetadata metadata;
  metadata.created_utc = "2024-05-01T12:34:56Z";
  metadata.software_version = "test-1.2.3";
  metadata.camera_identity = "usb-0c45:6366-SN1234";
  CameraIntrinsics calibration = CameraIntrinsics::pinhole(640, 480, 520.5, 521.25, 319.75, 239.5);
  calibration.distortion = {-0.2, 0.05, 0.001, 0.002, -0.01, 0.003, 0.0004, 0.00005};
  metadata.calibration = calibration;
  metadata.scale_convention = "median-depth";
  metadata.metres_per_unit = 0.75;
  metadata.camera_motion = "still";  // not the default: the round trip must carry it
  return metadata;
}

// Writes a complete model (every field set) and returns what was written.
inline TexturedModel writeSampleModel(const std::string& path, int keyframe_count = 4) {
  TexturedModel model;
  model.metadata = sampleMetadata();
  ModelStore store = ModelStore::create(path, model.metadata);
  for (int i = 0; i < keyframe_count; ++i) {
    Keyframe keyframe = syntheticKeyframe(i, i % 2 == 0 ? 3 : 1);
    keyframe.id = store.appendKeyframe(keyframe);
    model.keyframes.push_back(keyframe);
  }
  gridGeometry(6, 5, model.vertices, model.triangles);
  store.writeGeometry(model.vertices, model.triangles);
  for (size_t v = 0; v < model.vertices.size(); ++v)
    model.colour_ratios.emplace_back(1.0f + 0.01f * v, 0.9f, 1.1f - 0.001f * v);
  store.writeColourRatios(model.colour_ratios);
  model.scene_up = Eigen::Vector3d(0, -1, 0);
  store.writeSceneUp(model.scene_up);
  Roi roi;
  roi.base_centre = {0.1, 0.2, 0.0};
  roi.axis = {0, -1, 0};
  roi.radius = 0.15;
  roi.height = 0.4;
  model.rois = {roi};
  store.writeRois(model.rois);
  model.fans = buildTriangleFans(model.triangles, model.vertices.size());
  return model;
}

struct CommandResult {
  int exit_code = -1;
  std::string output;  // stdout and stderr together
};

inline CommandResult runCommand(const std::string& command) {
  CommandResult result;
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  if (!pipe) return result;
  char buffer[4096];
  size_t n;
  while ((n = fread(buffer, 1, sizeof buffer, pipe)) > 0) result.output.append(buffer, n);
  const int status = pclose(pipe);
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return result;
}

inline std::string quoted(const std::string& text) { return "'" + text + "'"; }

}  // namespace diminish::test
