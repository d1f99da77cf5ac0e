// One T-3DM as one SQLite file (docs/model-format.md). Keyframes are appended one transaction
// each, so a capture cut off by a crash keeps every keyframe whose append returned. Opening
// validates the whole file except the image pixels (those are checked when decoded), migrates an
// older format forward, and refuses anything else with a ModelError naming the file and problem.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "algo/model/image_codec.h"
#include "algo/model/textured_model.h"

struct sqlite3;

namespace diminish {

// Every failure of the store: the message starts with the file's path and names the problem.
class ModelError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct OpenOptions {
  // A keyframe recorded larger than this is refused before its image is decoded (a corrupt or
  // hostile file must not make us allocate gigabytes). Defaults match config's [store].
  int max_image_width = 8192;
  int max_image_height = 8192;
  // Never changes the file. An older format is then migrated in memory (the file is read whole),
  // and a file a crashed writer left mid-transaction is refused until it is opened writable once.
  bool read_only = false;
  // Runs PRAGMA integrity_check (reads every page: seconds for a large model) before trusting it.
  bool run_integrity_check = false;
};

struct CreateOptions {
  bool overwrite = false;  // replace an existing file instead of refusing
};

// A keyframe as stored, without its pixels: what validation and `model info` look at.
struct KeyframeRecord {
  int64_t id = -1;
  int64_t timestamp_ns = 0;
  CameraIntrinsics intrinsics;  // width and height are the image's size
  WorldToCamera pose;
  std::string image_codec;      // imageFormatName() of the blob
  int image_channels = 0;       // 1 grey, 3 BGR
  int64_t image_bytes = 0;
};

class ModelStore {
 public:
  // Makes a new model file holding `metadata` (created_utc and software_version are filled in
  // when empty). Refuses an existing file unless options.overwrite.
  static ModelStore create(const std::string& path, const ModelMetadata& metadata, const CreateOptions& options = {});
  // Opens and validates an existing model; migrates an older format (see OpenOptions::read_only).
  static ModelStore open(const std::string& path, const OpenOptions& options = {});

  ModelStore(ModelStore&& other) noexcept;
  ModelStore& operator=(ModelStore&& other) noexcept;
  ModelStore(const ModelStore&) = delete;
  ModelStore& operator=(const ModelStore&) = delete;
  ~ModelStore();

  const std::string& path() const { return path_; }
  bool readOnly() const { return options_.read_only; }
  // The format the file was in when opened: older than current when it was migrated.
  int openedFormatVersion() const { return opened_version_; }
  // The format the file is in now: current, unless it was migrated in memory (read_only).
  int formatVersionOnDisk() const { return disk_version_; }

  // Writers: each is one durable transaction (committed means on disk, even across power loss).
  // The image is encoded before the transaction starts. Returns the keyframe's new id.
  int64_t appendKeyframe(const Keyframe& keyframe);
  // Replaces all vertices and triangles; drops the colour ratios, which belonged to the old vertices.
  void writeGeometry(const std::vector<Eigen::Vector3f>& vertices, const std::vector<Triangle>& triangles);
  // One ratio per vertex, or none (= all (1,1,1)).
  void writeColourRatios(const std::vector<ColourRatio>& ratios);
  void writeMetadata(const ModelMetadata& metadata);
  void writeSceneUp(const std::optional<Eigen::Vector3d>& up);  // normalised when stored
  void writeRois(const std::vector<Roi>& rois);          // axes normalised when stored
  // Replaces the relocalization features of keyframe `id` (format 4); empty features remove them.
  // appendKeyframe stores a keyframe's own features too.
  void writeKeyframeFeatures(int64_t id, const RelocalizationFeatures& features);

  // Readers. All values were validated at open; images are validated when decoded.
  ModelMetadata readMetadata() const;
  int64_t keyframeCount() const;
  std::vector<KeyframeRecord> keyframeRecords() const;
  Keyframe readKeyframe(int64_t id) const;  // decodes the image
  std::vector<Keyframe> readKeyframes() const;
  std::vector<Eigen::Vector3f> readVertices() const;
  std::vector<Triangle> readTriangles() const;
  std::vector<ColourRatio> readColourRatios() const;
  std::optional<Eigen::Vector3d> readSceneUp() const;
  std::vector<Roi> readRois() const;
  // The stored relocalization features by keyframe id (keyframes without any are absent).
  std::map<int64_t, RelocalizationFeatures> readKeyframeFeatures() const;
  // Everything, images decoded and triangle fans built (fans are derived, never stored).
  TexturedModel load() const;

  // PRAGMA integrity_check: empty when the file is sound, else SQLite's findings.
  std::vector<std::string> integrityCheck() const;

 private:
  ModelStore(std::string path, sqlite3* db, const OpenOptions& options);
  [[noreturn]] void fail(const std::string& problem) const;
  void requireWritable(const char* operation) const;
  void validateContents() const;
  Keyframe decodeKeyframe(KeyframeRecord record, const uint8_t* blob, size_t size) const;

  std::string path_;
  sqlite3* db_ = nullptr;
  OpenOptions options_;
  int opened_version_ = 0;
  int disk_version_ = 0;
};

}  // namespace diminish
