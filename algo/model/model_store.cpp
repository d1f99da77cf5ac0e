#include "algo/model/model_store.h"

#include <fcntl.h>
#include <sqlite3.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <utility>

#include "algo/model/model_schema.h"
#include "generated/build_config.h"

namespace diminish {

namespace fs = std::filesystem;
using model_schema::kApplicationId;
using model_schema::kCurrentFormatVersion;

namespace {

// A stored rotation must be orthonormal with det +1 to this (doubles round-trip exactly; a
// looser value only admits rotations read from text, which callers orthonormalize).
constexpr double kRotationTolerance = 1e-6;

[[noreturn]] void throwModelError(const std::string& path, const std::string& problem) {
  throw ModelError(path + ": " + problem);
}

std::string sqliteProblem(sqlite3* db, int rc) {
  const int primary = rc & 0xff;
  std::string what = sqlite3_errmsg(db);
  if (what == "not an error" || what.empty()) what = sqlite3_errstr(rc);
  if (primary == SQLITE_CORRUPT) return "is corrupt (SQLite: " + what + ")";
  if (primary == SQLITE_NOTADB) return "is not a valid SQLite database (SQLite: " + what + ")";
  if (rc == SQLITE_READONLY_ROLLBACK)
    return "was left mid-transaction by a writer that stopped (its -journal must be rolled back): open it "
           "writable once, e.g. `diminish model recover FILE`";
  return "SQLite error: " + what;
}

// A prepared statement that finalizes itself; every failure is a ModelError naming the file.
class Statement {
 public:
  Statement(sqlite3* db, const std::string& path, const char* sql) : db_(db), path_(path) {
    const int rc = sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr);
    if (rc != SQLITE_OK) throwModelError(path_, sqliteProblem(db_, rc));
  }
  ~Statement() { sqlite3_finalize(stmt_); }
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  // True while there is a row.
  bool step() {
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    throwModelError(path_, sqliteProblem(db_, rc));
  }
  void reset() {
    sqlite3_reset(stmt_);
    sqlite3_clear_bindings(stmt_);
  }
  void bind(int index, double value) { check(sqlite3_bind_double(stmt_, index, value)); }
  void bind(int index, int64_t value) { check(sqlite3_bind_int64(stmt_, index, value)); }
  void bind(int index, int value) { check(sqlite3_bind_int64(stmt_, index, value)); }
  void bind(int index, const std::string& value) {
    check(sqlite3_bind_text(stmt_, index, value.data(), int(value.size()), SQLITE_TRANSIENT));
  }
  void bindBlob(int index, const std::vector<uint8_t>& value) {
    check(sqlite3_bind_blob64(stmt_, index, value.data(), value.size(), SQLITE_STATIC));
  }
  void bindNull(int index) { check(sqlite3_bind_null(stmt_, index)); }

  bool isNull(int column) const { return sqlite3_column_type(stmt_, column) == SQLITE_NULL; }
  // Values of NOT NULL columns: a NULL or a non-number here means the file was edited by hand.
  double real(int column) const {
    requireType(column, true);
    return sqlite3_column_double(stmt_, column);
  }
  int64_t integer(int column) const {
    requireType(column, false);
    return sqlite3_column_int64(stmt_, column);
  }
  std::string text(int column) const {
    if (sqlite3_column_type(stmt_, column) != SQLITE_TEXT)
      throwModelError(path_, std::string("column ") + sqlite3_column_name(stmt_, column) + " is not text");
    return reinterpret_cast<const char*>(sqlite3_column_text(stmt_, column));
  }
  const uint8_t* blob(int column) const { return static_cast<const uint8_t*>(sqlite3_column_blob(stmt_, column)); }
  size_t bytes(int column) const { return size_t(sqlite3_column_bytes(stmt_, column)); }

 private:
  void check(int rc) {
    if (rc != SQLITE_OK) throwModelError(path_, sqliteProblem(db_, rc));
  }
  void requireType(int column, bool real_allowed) const {
    const int type = sqlite3_column_type(stmt_, column);
    if (type == SQLITE_INTEGER || (real_allowed && type == SQLITE_FLOAT)) return;
    throwModelError(path_, std::string("column ") + sqlite3_column_name(stmt_, column) +
                               (type == SQLITE_NULL ? " is NULL" : " does not hold a number"));
  }

  sqlite3* db_;
  const std::string& path_;
  sqlite3_stmt* stmt_ = nullptr;
};

// Relocalization features (format 4): what a file may hold, and how a set is stored.
constexpr int64_t kMaxFeaturesPerKeyframe = 100000;

std::string featuresProblem(const RelocalizationFeatures& f) {
  if (f.empty()) return "";
  if (f.kind.empty()) return "no kind";
  if (f.points.size() != f.pixels.size() || f.descriptors.rows != int(f.pixels.size()))
    return "pixels, points and descriptor rows differ in number";
  if (int64_t(f.pixels.size()) > kMaxFeaturesPerKeyframe) return "too many features";
  if (f.descriptors.type() != CV_8UC1 && f.descriptors.type() != CV_32FC1) return "descriptors are not CV_8U or CV_32F rows";
  for (size_t i = 0; i < f.pixels.size(); ++i)
    if (!std::isfinite(f.pixels[i].x) || !std::isfinite(f.pixels[i].y) || !f.points[i].allFinite())
      return "feature " + std::to_string(i) + " is not finite";
  return "";
}

void exec(sqlite3* db, const std::string& path, const char* sql) {
  char* message = nullptr;
  const int rc = sqlite3_exec(db, sql, nullptr, nullptr, &message);
  if (rc != SQLITE_OK) {
    sqlite3_free(message);
    throwModelError(path, sqliteProblem(db, rc));
  }
}

int64_t pragmaInteger(sqlite3* db, const std::string& path, const char* sql) {
  Statement statement(db, path, sql);
  if (!statement.step()) throwModelError(path, std::string(sql) + " returned nothing");
  return statement.integer(0);
}

// Inside the caller's transaction; `f` checked by featuresProblem.
void insertFeatures(sqlite3* db, const std::string& path, int64_t keyframe, const RelocalizationFeatures& f) {
  std::vector<uint8_t> pixels(f.pixels.size() * 2 * sizeof(float)), points(f.points.size() * 3 * sizeof(float));
  for (size_t i = 0; i < f.pixels.size(); ++i) {
    std::memcpy(pixels.data() + i * 2 * sizeof(float), &f.pixels[i].x, 2 * sizeof(float));
    std::memcpy(points.data() + i * 3 * sizeof(float), f.points[i].data(), 3 * sizeof(float));
  }
  const cv::Mat d = f.descriptors.isContinuous() ? f.descriptors : f.descriptors.clone();
  const std::vector<uint8_t> descriptors(d.data, d.data + d.total() * d.elemSize());
  Statement insert(db, path,
                   "INSERT INTO keyframe_features (keyframe, kind, count, descriptor_type, descriptor_cols, pixels, points, "
                   "descriptors) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)");
  insert.bind(1, keyframe);
  insert.bind(2, f.kind);
  insert.bind(3, int64_t(f.pixels.size()));
  insert.bind(4, int64_t(d.depth()));
  insert.bind(5, int64_t(d.cols));
  insert.bindBlob(6, pixels);
  insert.bindBlob(7, points);
  insert.bindBlob(8, descriptors);
  insert.step();
}

// BEGIN IMMEDIATE ... COMMIT, rolled back when left without commit (an exception).
class Transaction {
 public:
  Transaction(sqlite3* db, const std::string& path) : db_(db), path_(path) { exec(db_, path_, "BEGIN IMMEDIATE"); }
  ~Transaction() {
    if (!committed_) sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
  }
  void commit() {
    exec(db_, path_, "COMMIT");
    committed_ = true;
  }

 private:
  sqlite3* db_;
  const std::string& path_;
  bool committed_ = false;
};

// Several reads that must see one state of the file, though a writer may commit in between: a
// savepoint is a read transaction outside a transaction and nests inside one.
class ReadSnapshot {
 public:
  ReadSnapshot(sqlite3* db, const std::string& path) : db_(db) { exec(db, path, "SAVEPOINT read_snapshot"); }
  ~ReadSnapshot() { sqlite3_exec(db_, "RELEASE read_snapshot", nullptr, nullptr, nullptr); }
  ReadSnapshot(const ReadSnapshot&) = delete;
  ReadSnapshot& operator=(const ReadSnapshot&) = delete;

 private:
  sqlite3* db_;
};

uint32_t bigEndian32(const unsigned char* p) {
  return uint32_t(p[0]) << 24 | uint32_t(p[1]) << 16 | uint32_t(p[2]) << 8 | p[3];
}

bool hasHotJournalCandidate(const std::string& path) {
  std::error_code error;
  return fs::file_size(path + "-journal", error) > 0 && !error;
}

// Reads the 100-byte SQLite header ourselves, so an empty, garbage, truncated, foreign or newer
// file is refused with a precise message before SQLite parses any of it.
void checkFileHeader(const std::string& path, bool hot_journal) {
  std::error_code error;
  const fs::file_status status = fs::status(path, error);
  if (error || !fs::exists(status)) throwModelError(path, "no such file");
  if (!fs::is_regular_file(status)) throwModelError(path, "not a regular file");
  const uintmax_t size = fs::file_size(path, error);
  if (error) throwModelError(path, "cannot read its size: " + error.message());
  if (size == 0) throwModelError(path, "is empty (0 bytes): not a diminish model");

  std::array<unsigned char, 100> header{};
  std::ifstream in(path, std::ios::binary);
  if (!in) throwModelError(path, std::string("cannot be read: ") + std::strerror(errno));
  in.read(reinterpret_cast<char*>(header.data()), header.size());
  static constexpr char kMagic[16] = "SQLite format 3";  // with its terminating NUL
  if (size_t(in.gcount()) < header.size() || std::memcmp(header.data(), kMagic, 16) != 0)
    throwModelError(path, "is not an SQLite database (garbage or another kind of file), so not a diminish model");

  uint32_t page_size = uint32_t(header[16]) << 8 | header[17];
  if (page_size == 1) page_size = 65536;
  if (page_size < 512 || (page_size & (page_size - 1)) != 0)
    throwModelError(path, "has a corrupt SQLite header (page size " + std::to_string(page_size) + ")");
  // The page count is trustworthy when the "version-valid-for" field matches the change counter.
  // A crashed writer's journal may be about to restore the file, so its size is then not final.
  const uint32_t page_count = bigEndian32(&header[28]);
  const bool page_count_valid = bigEndian32(&header[92]) == bigEndian32(&header[24]) && page_count > 0;
  if (page_count_valid && !hot_journal && size < uintmax_t(page_count) * page_size) {
    throwModelError(path, "is truncated: its header records " + std::to_string(page_count) + " pages of " +
                              std::to_string(page_size) + " bytes (" + std::to_string(uintmax_t(page_count) * page_size) +
                              " bytes) but the file holds " + std::to_string(size) + " bytes");
  }

  const int32_t application_id = int32_t(bigEndian32(&header[68]));
  const int32_t user_version = int32_t(bigEndian32(&header[60]));
  if (application_id != kApplicationId) {
    std::ostringstream why;
    why << "is an SQLite database but not a diminish model (application_id 0x" << std::hex << uint32_t(application_id)
        << ", a model has 0x" << uint32_t(kApplicationId) << ")";
    throwModelError(path, why.str());
  }
  if (user_version > kCurrentFormatVersion)
    throwModelError(path, "was written by a newer diminish (format " + std::to_string(user_version) +
                              ", this build reads up to " + std::to_string(kCurrentFormatVersion) + ")");
  if (user_version < 1)
    throwModelError(path, "has format version " + std::to_string(user_version) + ", which no diminish wrote");
}

// Settings for a file that may have been crafted: no trusted schema, no triggers or views, no
// writes to SQLite's own tables, cell sizes checked while reading.
void configureConnection(sqlite3* db, const std::string& path) {
  sqlite3_extended_result_codes(db, 1);
  const std::array<std::pair<int, int>, 6> settings = {{{SQLITE_DBCONFIG_DEFENSIVE, 1},
                                                        {SQLITE_DBCONFIG_TRUSTED_SCHEMA, 0},
                                                        {SQLITE_DBCONFIG_ENABLE_TRIGGER, 0},
                                                        {SQLITE_DBCONFIG_ENABLE_VIEW, 0},
                                                        {SQLITE_DBCONFIG_DQS_DDL, 0},
                                                        {SQLITE_DBCONFIG_DQS_DML, 0}}};
  for (const auto& [option, value] : settings)
    if (sqlite3_db_config(db, option, value, nullptr) != SQLITE_OK)
      throwModelError(path, "SQLite refused a safety setting (sqlite3_db_config " + std::to_string(option) + ")");
  sqlite3_busy_timeout(db, 5000);  // a reader (`diminish model info`) may meet a writer mid-commit
  exec(db, path, "PRAGMA cell_size_check = ON");
}

// Rollback journal (not WAL) so a closed or crashed model is always this one file, whose
// committed state is complete on its own; EXTRA also syncs the directory after the journal is
// deleted, which is the commit point in DELETE mode, so a commit survives power loss.
void configureDurability(sqlite3* db, const std::string& path) {
  exec(db, path, "PRAGMA journal_mode = DELETE");
  exec(db, path, "PRAGMA synchronous = EXTRA");
}

sqlite3* openConnection(const std::string& path, int flags) {
  sqlite3* db = nullptr;
  const int rc = sqlite3_open_v2(path.c_str(), &db, flags | SQLITE_OPEN_EXRESCODE, nullptr);
  if (rc != SQLITE_OK) {
    const std::string why = db ? sqliteProblem(db, rc) : std::string(sqlite3_errstr(rc));
    sqlite3_close(db);
    throwModelError(path, "cannot be opened: " + why);
  }
  return db;
}

void syncDirectoryOf(const std::string& path) {
  const fs::path dir = fs::absolute(path).parent_path();
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd < 0) return;  // best effort: the file itself is synced by SQLite
  ::fsync(fd);
  ::close(fd);
}

std::string nowUtcIso8601() {
  const std::time_t now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm utc{};
  gmtime_r(&now, &utc);
  char text[32];
  std::strftime(text, sizeof text, "%Y-%m-%dT%H:%M:%SZ", &utc);
  return text;
}

// Schema check: the tables and columns of `version` exactly (extra tables are allowed: ANALYZE
// adds one), and no triggers or views (none of ours; they would run code on our reads).
void checkSchema(sqlite3* db, const std::string& path, int version) {
  {
    Statement objects(db, path, "SELECT type, name FROM sqlite_schema WHERE type IN ('trigger', 'view')");
    if (objects.step()) throwModelError(path, "schema: unexpected " + objects.text(0) + " '" + objects.text(1) + "'");
  }
  model_schema::Schema found;
  try {
    found = model_schema::readSchema(db);
  } catch (const std::runtime_error& e) {
    throwModelError(path, std::string("schema: ") + e.what());
  }
  for (const auto& [name, table] : model_schema::expectedSchema(version)) {
    const auto it = found.find(name);
    if (it == found.end())
      throwModelError(path, "schema: table '" + name + "' is missing (format " + std::to_string(version) + ")");
    for (const model_schema::Column& column : table.columns) {
      bool present = false;
      for (const model_schema::Column& actual : it->second.columns) {
        if (actual.name != column.name) continue;
        present = true;
        if (!(actual == column))
          throwModelError(path, "schema: column " + name + "." + column.name + " is declared differently");
      }
      if (!present) throwModelError(path, "schema: column " + name + "." + column.name + " is missing");
    }
    if (it->second.columns.size() != table.columns.size())
      throwModelError(path, "schema: table '" + name + "' has columns a diminish model does not have");
    if (it->second.strict != table.strict) throwModelError(path, "schema: table '" + name + "' is not STRICT");
  }
}

// CameraIntrinsics are 14 columns in this order: width, height, fx, fy, cx, cy, k1, k2, p1, p2,
// k3, k4, k5, k6 (prefixed calib_ in the model table).
// Sets `problem` (and returns what it could read) when the size is not one an image can have.
CameraIntrinsics readIntrinsics(const Statement& row, int first, std::string* problem) {
  CameraIntrinsics c;
  const int64_t width = row.integer(first), height = row.integer(first + 1);
  if (width <= 0 || height <= 0 || width > 1'000'000 || height > 1'000'000)
    *problem = "image size " + std::to_string(width) + "x" + std::to_string(height) + " is not plausible";
  c.width = int(std::clamp<int64_t>(width, 0, 1'000'000));
  c.height = int(std::clamp<int64_t>(height, 0, 1'000'000));
  c.fx = row.real(first + 2);
  c.fy = row.real(first + 3);
  c.cx = row.real(first + 4);
  c.cy = row.real(first + 5);
  for (int i = 0; i < 8; ++i) c.distortion[i] = row.real(first + 6 + i);
  return c;
}

void bindIntrinsics(Statement& statement, int first, const CameraIntrinsics& c) {
  statement.bind(first, c.width);
  statement.bind(first + 1, c.height);
  statement.bind(first + 2, c.fx);
  statement.bind(first + 3, c.fy);
  statement.bind(first + 4, c.cx);
  statement.bind(first + 5, c.cy);
  for (int i = 0; i < 8; ++i) statement.bind(first + 6 + i, c.distortion[i]);
}

bool isKnownCameraMotion(const std::string& motion) {
  return motion == "parallax" || motion == "still" || motion == "rotation";
}

bool isKnownScaleConvention(const std::string& convention) {
  return convention == "median-depth" || convention == "metre" || convention == "dataset";
}

std::string metadataProblem(const ModelMetadata& metadata) {
  if (!isKnownScaleConvention(metadata.scale_convention))
    return "unknown scale convention '" + metadata.scale_convention + "' (median-depth, metre or dataset)";
  if (!isKnownCameraMotion(metadata.camera_motion))
    return "unknown camera motion '" + metadata.camera_motion + "' (parallax, still or rotation)";
  if (!std::isfinite(metadata.metres_per_unit) || metadata.metres_per_unit < 0)
    return "metres_per_unit is not a finite non-negative number";
  if (metadata.calibration && !metadata.calibration->validationError().empty())
    return "calibration: " + metadata.calibration->validationError();
  return "";
}

std::string roiProblem(const Roi& roi) {
  if (roi.isRegion()) {
    const std::string why = roiOutlineError(roi.outline);
    return why.empty() ? why : "is an image region, and " + why;
  }
  if (!roi.base_centre.allFinite() || !roi.axis.allFinite() || !std::isfinite(roi.radius) || !std::isfinite(roi.height))
    return "is not finite";
  if (roi.radius <= 0 || roi.height <= 0) return "has a radius or height that is not positive";
  if (roi.axis.norm() < 1e-9) return "has a zero axis";
  return "";
}

// Every keyframe rule that needs no pixels. Empty when the record is acceptable.
std::string recordProblem(const KeyframeRecord& record, const OpenOptions& options) {
  const std::string intrinsics_problem = record.intrinsics.validationError();
  if (!intrinsics_problem.empty()) return "intrinsics: " + intrinsics_problem;
  const int width = record.intrinsics.width, height = record.intrinsics.height;
  if (width > options.max_image_width || height > options.max_image_height)
    return "image " + std::to_string(width) + "x" + std::to_string(height) + " exceeds the limit " +
           std::to_string(options.max_image_width) + "x" + std::to_string(options.max_image_height) +
           " ([store] max_image_width/height), refused before decoding";
  if (!record.pose.isFinite()) return "pose is not finite";
  if (!record.pose.isRigid(kRotationTolerance)) return "pose rotation is not a rotation (orthonormal, det +1)";
  if (!imageFormatFromName(record.image_codec)) return "unknown image codec '" + record.image_codec + "'";
  if (record.image_channels != 1 && record.image_channels != 3)
    return "image has " + std::to_string(record.image_channels) + " channels (1 or 3 expected)";
  // Losslessly compressed 8-bit images are never much bigger than raw: a blob far beyond that
  // is not what its size says.
  const int64_t raw = int64_t(width) * height * record.image_channels;
  if (record.image_bytes <= 0) return "image blob is empty";
  if (record.image_bytes > 2 * raw + (1 << 20))
    return "image blob of " + std::to_string(record.image_bytes) + " bytes is far larger than a " +
           std::to_string(width) + "x" + std::to_string(height) + " image needs";
  return "";
}

// Writes every metadata field into the model table's one row (inside the caller's transaction).
void updateMetadataRow(sqlite3* db, const std::string& path, const ModelMetadata& metadata) {
  Statement update(db, path,
                   "UPDATE model SET created_utc = ?1, software_version = ?2, camera_identity = ?3, "
                   "scale_convention = ?4, metres_per_unit = ?5, calib_width = ?6, calib_height = ?7, "
                   "calib_fx = ?8, calib_fy = ?9, calib_cx = ?10, calib_cy = ?11, calib_k1 = ?12, calib_k2 = ?13, "
                   "calib_p1 = ?14, calib_p2 = ?15, calib_k3 = ?16, calib_k4 = ?17, calib_k5 = ?18, calib_k6 = ?19, "
                   "calibration_id = ?20, camera_motion = ?21 WHERE id = 1");
  update.bind(1, metadata.created_utc);
  update.bind(2, metadata.software_version);
  update.bind(3, metadata.camera_identity);
  update.bind(4, metadata.scale_convention);
  update.bind(5, metadata.metres_per_unit);
  if (metadata.calibration)
    bindIntrinsics(update, 6, *metadata.calibration);
  else
    for (int i = 6; i <= 19; ++i) update.bindNull(i);
  if (metadata.calibration_id.empty())
    update.bindNull(20);
  else
    update.bind(20, metadata.calibration_id);
  update.bind(21, metadata.camera_motion);
  update.step();
}

constexpr const char* kKeyframeColumns =
    "id, timestamp_ns, width, height, fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6, "
    "r11, r12, r13, r21, r22, r23, r31, r32, r33, t1, t2, t3, image_codec, image_channels";
constexpr int kImageBytesColumn = 30;  // after kKeyframeColumns: length(image), then image

KeyframeRecord readRecord(const Statement& row, const std::string& path) {
  KeyframeRecord record;
  record.id = row.integer(0);
  record.timestamp_ns = row.integer(1);
  std::string problem;
  record.intrinsics = readIntrinsics(row, 2, &problem);
  if (!problem.empty()) throwModelError(path, "keyframe " + std::to_string(record.id) + ": " + problem);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) record.pose.rotation(r, c) = row.real(16 + 3 * r + c);
  for (int i = 0; i < 3; ++i) record.pose.translation[i] = row.real(25 + i);
  record.image_codec = row.text(28);
  record.image_channels = int(std::clamp<int64_t>(row.integer(29), -1, 1000));
  record.image_bytes = row.integer(kImageBytesColumn);
  return record;
}

}  // namespace

ModelStore::ModelStore(std::string path, sqlite3* db, const OpenOptions& options)
    : path_(std::move(path)), db_(db), options_(options) {}

ModelStore::ModelStore(ModelStore&& other) noexcept
    : path_(std::move(other.path_)),
      db_(std::exchange(other.db_, nullptr)),
      options_(other.options_),
      opened_version_(other.opened_version_),
      disk_version_(other.disk_version_) {}

ModelStore& ModelStore::operator=(ModelStore&& other) noexcept {
  if (this != &other) {
    sqlite3_close(db_);
    path_ = std::move(other.path_);
    db_ = std::exchange(other.db_, nullptr);
    options_ = other.options_;
    opened_version_ = other.opened_version_;
    disk_version_ = other.disk_version_;
  }
  return *this;
}

ModelStore::~ModelStore() { sqlite3_close(db_); }

void ModelStore::fail(const std::string& problem) const { throwModelError(path_, problem); }

void ModelStore::requireWritable(const char* operation) const {
  if (options_.read_only) fail(std::string("opened read-only: cannot ") + operation);
}

ModelStore ModelStore::create(const std::string& path, const ModelMetadata& metadata, const CreateOptions& options) {
  ModelMetadata filled = metadata;
  if (filled.created_utc.empty()) filled.created_utc = nowUtcIso8601();
  if (filled.software_version.empty()) filled.software_version = DIMINISH_VERSION;
  const std::string problem = metadataProblem(filled);
  if (!problem.empty()) throwModelError(path, "metadata: " + problem);

  if (options.overwrite) {
    std::error_code ignored;
    fs::remove(path + "-journal", ignored);
    if (fs::exists(path) && !fs::remove(path, ignored))
      throwModelError(path, "cannot replace the existing file: " + ignored.message());
  }
  // O_EXCL: refusing an existing file cannot race with another writer creating it.
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) {
    if (errno == EEXIST) throwModelError(path, "already exists (not overwritten)");
    throwModelError(path, std::string("cannot be created: ") + std::strerror(errno));
  }
  ::close(fd);

  OpenOptions open_options;
  ModelStore store(path, openConnection(path, SQLITE_OPEN_READWRITE), open_options);
  configureConnection(store.db_, path);
  configureDurability(store.db_, path);
  {
    // A new file is format 1 plus every migration: exactly what an upgraded old file becomes.
    Transaction transaction(store.db_, path);
    exec(store.db_, path, model_schema::kVersion1Sql);
    try {
      model_schema::migrate(store.db_, 1);
    } catch (const std::runtime_error& e) {
      throwModelError(path, e.what());
    }
    exec(store.db_, path, ("PRAGMA application_id = " + std::to_string(kApplicationId)).c_str());
    exec(store.db_, path,
         "INSERT INTO model (id, created_utc, software_version, camera_identity, scale_convention, metres_per_unit) "
         "VALUES (1, '', '', '', 'dataset', 0)");
    updateMetadataRow(store.db_, path, filled);
    transaction.commit();
  }
  syncDirectoryOf(path);  // the new file's directory entry must survive power loss too
  store.opened_version_ = store.disk_version_ = kCurrentFormatVersion;
  return store;
}

ModelStore ModelStore::open(const std::string& path, const OpenOptions& options) {
  checkFileHeader(path, hasHotJournalCandidate(path));
  const int flags = options.read_only ? SQLITE_OPEN_READONLY : SQLITE_OPEN_READWRITE;
  ModelStore store(path, openConnection(path, flags), options);
  configureConnection(store.db_, path);
  if (!options.read_only) exec(store.db_, path, "PRAGMA synchronous = EXTRA");

  // The first read: SQLite rolls back a crashed writer's journal here (writable connections), so
  // the header is read again as SQLite now sees it.
  const int64_t application_id = pragmaInteger(store.db_, path, "PRAGMA application_id");
  const int64_t version = pragmaInteger(store.db_, path, "PRAGMA user_version");
  if (application_id != kApplicationId) store.fail("is an SQLite database but not a diminish model (application_id)");
  if (version < 1 || version > kCurrentFormatVersion)
    store.fail("has format version " + std::to_string(version) + "; this build reads 1 to " +
               std::to_string(kCurrentFormatVersion));
  store.opened_version_ = store.disk_version_ = int(version);
  checkSchema(store.db_, path, int(version));

  if (options.run_integrity_check) {
    const std::vector<std::string> problems = store.integrityCheck();
    if (!problems.empty())
      store.fail("integrity_check: " + problems.front() +
                 (problems.size() > 1 ? " (and " + std::to_string(problems.size() - 1) + " more)" : ""));
  }

  if (version < kCurrentFormatVersion) {
    if (options.read_only) {
      // Migrate a private in-memory copy: the file stays exactly as it is.
      std::ifstream in(path, std::ios::binary);
      std::error_code error;
      const uintmax_t size = fs::file_size(path, error);
      if (error) store.fail("cannot read its size: " + error.message());
      auto* bytes = static_cast<char*>(sqlite3_malloc64(size));
      if (!bytes) store.fail("too large to migrate in memory");
      in.read(bytes, std::streamsize(size));
      if (uintmax_t(in.gcount()) != size) {
        sqlite3_free(bytes);
        store.fail("cannot be read whole for an in-memory migration");
      }
      sqlite3* memory = openConnection(":memory:", SQLITE_OPEN_READWRITE);
      const int rc = sqlite3_deserialize(memory, "main", reinterpret_cast<unsigned char*>(bytes), sqlite3_int64(size),
                                         sqlite3_int64(size), SQLITE_DESERIALIZE_FREEONCLOSE | SQLITE_DESERIALIZE_RESIZEABLE);
      sqlite3_close(store.db_);
      store.db_ = memory;
      if (rc != SQLITE_OK) store.fail("cannot be migrated in memory: " + sqliteProblem(memory, rc));
      configureConnection(store.db_, path);
    }
    // One transaction: a file whose migrated contents do not validate is left untouched.
    Transaction transaction(store.db_, path);
    try {
      model_schema::migrate(store.db_, int(version));
    } catch (const std::runtime_error& e) {
      store.fail(e.what());
    }
    checkSchema(store.db_, path, kCurrentFormatVersion);
    store.validateContents();
    transaction.commit();
    if (!options.read_only) store.disk_version_ = kCurrentFormatVersion;
  } else {
    store.validateContents();
  }
  if (!options.read_only) configureDurability(store.db_, path);
  return store;
}

void ModelStore::validateContents() const {
  const ReadSnapshot snapshot(db_, path_);
  readMetadata();
  readVertices();
  readTriangles();
  readColourRatios();
  readSceneUp();
  readRois();
  keyframeRecords();
  readKeyframeFeatures();
}

ModelMetadata ModelStore::readMetadata() const {
  Statement row(db_, path_,
                "SELECT created_utc, software_version, camera_identity, scale_convention, metres_per_unit, "
                "calib_width, calib_height, calib_fx, calib_fy, calib_cx, calib_cy, calib_k1, calib_k2, calib_p1, "
                "calib_p2, calib_k3, calib_k4, calib_k5, calib_k6, (SELECT count(*) FROM model), calibration_id, camera_motion FROM model");
  if (!row.step()) fail("metadata: the model table has no row");
  if (row.integer(19) != 1) fail("metadata: the model table has more than one row");
  ModelMetadata metadata;
  metadata.format_version = disk_version_;
  metadata.created_utc = row.text(0);
  metadata.software_version = row.text(1);
  metadata.camera_identity = row.text(2);
  metadata.scale_convention = row.text(3);
  metadata.metres_per_unit = row.real(4);
  int nulls = 0;
  for (int column = 5; column < 19; ++column) nulls += row.isNull(column);
  if (nulls != 0 && nulls != 14) fail("metadata: the calibration is partly missing");
  if (nulls == 0) {
    std::string size_problem;
    metadata.calibration = readIntrinsics(row, 5, &size_problem);
    if (!size_problem.empty()) fail("metadata: calibration " + size_problem);
  }
  if (!row.isNull(20)) metadata.calibration_id = row.text(20);
  if (!row.isNull(21)) metadata.camera_motion = row.text(21);  // NULL: written before format 5
  const std::string problem = metadataProblem(metadata);
  if (!problem.empty()) fail("metadata: " + problem);
  return metadata;
}

int64_t ModelStore::keyframeCount() const { return pragmaInteger(db_, path_, "SELECT count(*) FROM keyframes"); }

std::vector<KeyframeRecord> ModelStore::keyframeRecords() const {
  // length(image) does not read the blob's pages, so this is cheap even for hundreds of images.
  Statement rows(db_, path_, (std::string("SELECT ") + kKeyframeColumns + ", length(image) FROM keyframes ORDER BY id").c_str());
  std::vector<KeyframeRecord> records;
  while (rows.step()) {
    records.push_back(readRecord(rows, path_));
    const std::string problem = recordProblem(records.back(), options_);
    if (!problem.empty()) fail("keyframe " + std::to_string(records.back().id) + ": " + problem);
  }
  return records;
}

Keyframe ModelStore::decodeKeyframe(KeyframeRecord record, const uint8_t* blob, size_t size) const {
  const std::string which = "keyframe " + std::to_string(record.id) + ": ";
  const std::string problem = recordProblem(record, options_);
  if (!problem.empty()) fail(which + problem);
  const std::string described = "image blob (" + record.image_codec + ", " + std::to_string(size) + " bytes)";
  const Result<EncodedImageHeader> header = readEncodedImageHeader(blob, size);
  if (!header) fail(which + described + " is not an image: " + header.error());
  if (imageFormatName(header->format) != record.image_codec)
    fail(which + described + " holds " + std::string(imageFormatName(header->format)) + " data");
  // Checked before decoding: a decoder allocates what the blob's header says.
  if (header->width != record.intrinsics.width || header->height != record.intrinsics.height)
    fail(which + described + " declares " + std::to_string(header->width) + "x" + std::to_string(header->height) +
         " but the keyframe records " + std::to_string(record.intrinsics.width) + "x" +
         std::to_string(record.intrinsics.height) + "; not decoded");
  if (header->channels != 0 && header->channels != record.image_channels)
    fail(which + described + " has " + std::to_string(header->channels) + " channels, the keyframe records " +
         std::to_string(record.image_channels));
  Keyframe keyframe;
  if (!decodeImage(blob, size, record.image_channels, keyframe.image)) fail(which + described + " does not decode");
  if (keyframe.image.cols != record.intrinsics.width || keyframe.image.rows != record.intrinsics.height)
    fail(which + described + " decoded to a different size than recorded");
  keyframe.id = record.id;
  keyframe.intrinsics = record.intrinsics;
  keyframe.pose = record.pose;
  keyframe.timestamp_ns = record.timestamp_ns;
  return keyframe;
}

Keyframe ModelStore::readKeyframe(int64_t id) const {
  Statement row(db_, path_,
                (std::string("SELECT ") + kKeyframeColumns + ", length(image), image FROM keyframes WHERE id = ?1").c_str());
  row.bind(1, id);
  if (!row.step()) fail("no keyframe " + std::to_string(id));
  return decodeKeyframe(readRecord(row, path_), row.blob(kImageBytesColumn + 1), row.bytes(kImageBytesColumn + 1));
}

std::vector<Keyframe> ModelStore::readKeyframes() const {
  Statement rows(db_, path_,
                 (std::string("SELECT ") + kKeyframeColumns + ", length(image), image FROM keyframes ORDER BY id").c_str());
  std::vector<Keyframe> keyframes;
  while (rows.step())
    keyframes.push_back(
        decodeKeyframe(readRecord(rows, path_), rows.blob(kImageBytesColumn + 1), rows.bytes(kImageBytesColumn + 1)));
  return keyframes;
}

std::vector<Eigen::Vector3f> ModelStore::readVertices() const {
  Statement rows(db_, path_, "SELECT id, x, y, z FROM vertices ORDER BY id");
  std::vector<Eigen::Vector3f> vertices;
  while (rows.step()) {
    const int64_t id = rows.integer(0);
    if (id != int64_t(vertices.size()))
      fail("vertex ids are not 0, 1, 2, ... (id " + std::to_string(id) + " at position " + std::to_string(vertices.size()) + ")");
    const Eigen::Vector3d v(rows.real(1), rows.real(2), rows.real(3));
    if (!v.allFinite() || v.cwiseAbs().maxCoeff() > 3e38) fail("vertex " + std::to_string(id) + " is not finite");
    vertices.push_back(v.cast<float>());
  }
  return vertices;
}

std::vector<Triangle> ModelStore::readTriangles() const {
  const int64_t vertex_count = pragmaInteger(db_, path_, "SELECT count(*) FROM vertices");
  Statement rows(db_, path_, "SELECT id, v0, v1, v2 FROM triangles ORDER BY id");
  std::vector<Triangle> triangles;
  while (rows.step()) {
    const int64_t id = rows.integer(0);
    if (id != int64_t(triangles.size()))
      fail("triangle ids are not 0, 1, 2, ... (id " + std::to_string(id) + " at position " + std::to_string(triangles.size()) + ")");
    Triangle triangle;
    for (int corner = 0; corner < 3; ++corner) {
      const int64_t vertex = rows.integer(1 + corner);
      if (vertex < 0 || vertex >= vertex_count)
        fail("triangle " + std::to_string(id) + " references vertex " + std::to_string(vertex) + " but the model has " +
             std::to_string(vertex_count) + " vertices");
      triangle[corner] = uint32_t(vertex);
    }
    triangles.push_back(triangle);
  }
  return triangles;
}

std::vector<ColourRatio> ModelStore::readColourRatios() const {
  const int64_t vertex_count = pragmaInteger(db_, path_, "SELECT count(*) FROM vertices");
  Statement rows(db_, path_, "SELECT vertex, r, g, b FROM colour_ratios ORDER BY vertex");
  std::vector<ColourRatio> ratios;
  while (rows.step()) {
    const int64_t vertex = rows.integer(0);
    if (vertex != int64_t(ratios.size()))
      fail("colour ratios are not for vertices 0, 1, 2, ... (vertex " + std::to_string(vertex) + " at position " +
           std::to_string(ratios.size()) + ")");
    const Eigen::Vector3d ratio(rows.real(1), rows.real(2), rows.real(3));
    if (!ratio.allFinite() || ratio.minCoeff() < 0 || ratio.maxCoeff() > 3e38)
      fail("colour ratio of vertex " + std::to_string(vertex) + " is not finite and non-negative");
    ratios.push_back(ratio.cast<float>());
  }
  if (!ratios.empty() && int64_t(ratios.size()) != vertex_count)
    fail("has " + std::to_string(ratios.size()) + " colour ratios for " + std::to_string(vertex_count) +
         " vertices (one per vertex, or none)");
  return ratios;
}

std::optional<Eigen::Vector3d> ModelStore::readSceneUp() const {
  Statement row(db_, path_, "SELECT scene_up_x, scene_up_y, scene_up_z FROM model");
  if (!row.step()) fail("metadata: the model table has no row");
  const int nulls = row.isNull(0) + row.isNull(1) + row.isNull(2);
  if (nulls == 3) return std::nullopt;
  if (nulls != 0) fail("scene up axis is partly missing");
  const Eigen::Vector3d up(row.real(0), row.real(1), row.real(2));
  if (!up.allFinite() || std::abs(up.norm() - 1) > 1e-6) fail("scene up axis is not a finite unit vector");
  return up;
}

std::vector<Roi> ModelStore::readRois() const {
  Statement rows(db_, path_,
                 "SELECT id, base_x, base_y, base_z, axis_x, axis_y, axis_z, radius, height, outline FROM rois ORDER BY id");
  std::vector<Roi> rois;
  while (rows.step()) {
    Roi roi;
    const std::string which = "region of interest " + std::to_string(rows.integer(0));
    if (!rows.isNull(9)) {  // NULL: a cylinder (every ROI before format 6)
      // The outline: x, y, z of each point as little-endian float64 (model units).
      const uint8_t* blob = rows.blob(9);  // before its size, as SQLite advises
      const size_t bytes = rows.bytes(9);
      if (bytes % (3 * sizeof(double)) != 0 || bytes / (3 * sizeof(double)) > kMaxRoiOutlinePoints)
        fail(which + " has an outline blob of " + std::to_string(bytes) + " bytes (24 per point, 3 to " +
             std::to_string(kMaxRoiOutlinePoints) + " points)");
      for (size_t at = 0; at < bytes; at += 3 * sizeof(double)) {
        double xyz[3];
        std::memcpy(xyz, blob + at, sizeof(xyz));
        roi.outline.emplace_back(xyz[0], xyz[1], xyz[2]);
      }
      const std::string problem = roiProblem(roi);
      if (!problem.empty()) fail(which + " " + problem);
      rois.push_back(std::move(roi));
      continue;
    }
    roi.base_centre = {rows.real(1), rows.real(2), rows.real(3)};
    roi.axis = {rows.real(4), rows.real(5), rows.real(6)};
    roi.radius = rows.real(7);
    roi.height = rows.real(8);
    const std::string problem = roiProblem(roi);
    if (!problem.empty()) fail(which + " " + problem);
    if (std::abs(roi.axis.norm() - 1) > 1e-6) fail("region of interest " + std::to_string(rows.integer(0)) + " has an axis that is not a unit vector");
    rois.push_back(roi);
  }
  return rois;
}

TexturedModel ModelStore::load() const {
  const ReadSnapshot snapshot(db_, path_);
  TexturedModel model;
  model.metadata = readMetadata();
  model.vertices = readVertices();
  model.triangles = readTriangles();
  model.colour_ratios = readColourRatios();
  model.scene_up = readSceneUp();
  model.rois = readRois();
  model.keyframes = readKeyframes();
  std::map<int64_t, RelocalizationFeatures> features = readKeyframeFeatures();
  for (Keyframe& kf : model.keyframes)
    if (auto it = features.find(kf.id); it != features.end()) kf.features = std::move(it->second);
  model.fans = buildTriangleFans(model.triangles, model.vertices.size());
  return model;
}

std::vector<std::string> ModelStore::integrityCheck() const {
  Statement rows(db_, path_, "PRAGMA integrity_check(100)");
  std::vector<std::string> problems;
  while (rows.step()) {
    std::string line = rows.text(0);
    if (line != "ok") problems.push_back(std::move(line));
  }
  return problems;
}

int64_t ModelStore::appendKeyframe(const Keyframe& keyframe) {
  requireWritable("append a keyframe");
  const cv::Mat& image = keyframe.image;
  if (image.empty() || image.depth() != CV_8U || (image.channels() != 1 && image.channels() != 3))
    fail("appendKeyframe: the image must be 8-bit grey or BGR");
  if (image.cols != keyframe.intrinsics.width || image.rows != keyframe.intrinsics.height)
    fail("appendKeyframe: the image is " + std::to_string(image.cols) + "x" + std::to_string(image.rows) +
         " but its intrinsics are for " + std::to_string(keyframe.intrinsics.width) + "x" +
         std::to_string(keyframe.intrinsics.height));
  const ImageEncoding encoding = storeImageEncoding();
  // Encoded before BEGIN: the write lock is held only for the insert and the commit.
  const std::vector<uint8_t> blob = encodeImage(image, encoding);
  KeyframeRecord record{-1, keyframe.timestamp_ns, keyframe.intrinsics, keyframe.pose,
                        std::string(imageFormatName(encoding.format)), image.channels(), int64_t(blob.size())};
  const std::string problem = recordProblem(record, options_);
  if (!problem.empty()) fail("appendKeyframe: " + problem);
  if (const std::string bad = featuresProblem(keyframe.features); !bad.empty()) fail("appendKeyframe: features: " + bad);

  Transaction transaction(db_, path_);
  Statement insert(db_, path_,
                   "INSERT INTO keyframes (timestamp_ns, width, height, fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6, "
                   "r11, r12, r13, r21, r22, r23, r31, r32, r33, t1, t2, t3, image_codec, image_channels, image) "
                   "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, ?17, ?18, ?19, ?20, "
                   "?21, ?22, ?23, ?24, ?25, ?26, ?27, ?28, ?29, ?30)");
  insert.bind(1, keyframe.timestamp_ns);
  bindIntrinsics(insert, 2, keyframe.intrinsics);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) insert.bind(16 + 3 * r + c, keyframe.pose.rotation(r, c));
  for (int i = 0; i < 3; ++i) insert.bind(25 + i, keyframe.pose.translation[i]);
  insert.bind(28, record.image_codec);
  insert.bind(29, record.image_channels);
  insert.bindBlob(30, blob);
  insert.step();
  const int64_t id = sqlite3_last_insert_rowid(db_);
  if (!keyframe.features.empty()) insertFeatures(db_, path_, id, keyframe.features);
  transaction.commit();
  return id;
}

void ModelStore::writeKeyframeFeatures(int64_t id, const RelocalizationFeatures& features) {
  requireWritable("write keyframe features");
  if (const std::string problem = featuresProblem(features); !problem.empty()) fail("writeKeyframeFeatures: " + problem);
  Transaction transaction(db_, path_);
  Statement exists(db_, path_, "SELECT count(*) FROM keyframes WHERE id = ?1");
  exists.bind(1, id);
  if (!exists.step() || exists.integer(0) != 1) fail("writeKeyframeFeatures: no keyframe " + std::to_string(id));
  Statement remove(db_, path_, "DELETE FROM keyframe_features WHERE keyframe = ?1");
  remove.bind(1, id);
  remove.step();
  if (!features.empty()) insertFeatures(db_, path_, id, features);
  transaction.commit();
}

std::map<int64_t, RelocalizationFeatures> ModelStore::readKeyframeFeatures() const {
  Statement rows(db_, path_,
                 "SELECT keyframe, kind, count, descriptor_type, descriptor_cols, pixels, points, descriptors, "
                 "(SELECT count(*) FROM keyframes k WHERE k.id = keyframe) FROM keyframe_features ORDER BY keyframe");
  std::map<int64_t, RelocalizationFeatures> out;
  while (rows.step()) {
    const int64_t id = rows.integer(0);
    const std::string which = "keyframe " + std::to_string(id) + " features: ";
    if (rows.integer(8) != 1) fail(which + "there is no such keyframe");
    const int64_t count = rows.integer(2), type = rows.integer(3), cols = rows.integer(4);
    if (count <= 0 || count > kMaxFeaturesPerKeyframe) fail(which + "count " + std::to_string(count) + " is out of range");
    if ((type != CV_8U && type != CV_32F) || cols <= 0 || cols > 1024)
      fail(which + "descriptor type " + std::to_string(type) + " x " + std::to_string(cols) + " is not CV_8U or CV_32F rows");
    const size_t element = type == CV_8U ? 1 : 4;
    if (rows.bytes(5) != size_t(count) * 2 * sizeof(float) || rows.bytes(6) != size_t(count) * 3 * sizeof(float) ||
        rows.bytes(7) != size_t(count) * size_t(cols) * element)
      fail(which + "blob sizes do not match " + std::to_string(count) + " features");
    RelocalizationFeatures f;
    f.kind = rows.text(1);
    f.pixels.resize(size_t(count));
    f.points.resize(size_t(count));
    const float* pixels = reinterpret_cast<const float*>(rows.blob(5));
    const float* points = reinterpret_cast<const float*>(rows.blob(6));
    for (int64_t i = 0; i < count; ++i) {
      std::memcpy(&f.pixels[size_t(i)].x, pixels + 2 * i, 2 * sizeof(float));
      Eigen::Vector3f p;
      std::memcpy(p.data(), points + 3 * i, 3 * sizeof(float));
      f.points[size_t(i)] = p;
    }
    f.descriptors.create(int(count), int(cols), int(type));
    std::memcpy(f.descriptors.data, rows.blob(7), rows.bytes(7));
    if (const std::string problem = featuresProblem(f); !problem.empty()) fail(which + problem);
    out.emplace(id, std::move(f));
  }
  return out;
}

void ModelStore::writeGeometry(const std::vector<Eigen::Vector3f>& vertices, const std::vector<Triangle>& triangles) {
  requireWritable("write geometry");
  for (size_t i = 0; i < vertices.size(); ++i)
    if (!vertices[i].allFinite()) fail("writeGeometry: vertex " + std::to_string(i) + " is not finite");
  for (size_t t = 0; t < triangles.size(); ++t)
    for (uint32_t vertex : triangles[t])
      if (vertex >= vertices.size())
        fail("writeGeometry: triangle " + std::to_string(t) + " references vertex " + std::to_string(vertex) +
             " of " + std::to_string(vertices.size()));
  Transaction transaction(db_, path_);
  exec(db_, path_, "DELETE FROM colour_ratios; DELETE FROM triangles; DELETE FROM vertices");
  Statement insert_vertex(db_, path_, "INSERT INTO vertices (id, x, y, z) VALUES (?1, ?2, ?3, ?4)");
  for (size_t i = 0; i < vertices.size(); ++i) {
    insert_vertex.bind(1, int64_t(i));
    for (int k = 0; k < 3; ++k) insert_vertex.bind(2 + k, double(vertices[i][k]));
    insert_vertex.step();
    insert_vertex.reset();
  }
  Statement insert_triangle(db_, path_, "INSERT INTO triangles (id, v0, v1, v2) VALUES (?1, ?2, ?3, ?4)");
  for (size_t t = 0; t < triangles.size(); ++t) {
    insert_triangle.bind(1, int64_t(t));
    for (int k = 0; k < 3; ++k) insert_triangle.bind(2 + k, int64_t(triangles[t][k]));
    insert_triangle.step();
    insert_triangle.reset();
  }
  transaction.commit();
}

void ModelStore::writeColourRatios(const std::vector<ColourRatio>& ratios) {
  requireWritable("write colour ratios");
  Transaction transaction(db_, path_);
  const int64_t vertex_count = pragmaInteger(db_, path_, "SELECT count(*) FROM vertices");
  if (!ratios.empty() && int64_t(ratios.size()) != vertex_count)
    fail("writeColourRatios: " + std::to_string(ratios.size()) + " ratios for " + std::to_string(vertex_count) +
         " vertices (one per vertex, or none)");
  for (size_t i = 0; i < ratios.size(); ++i)
    if (!ratios[i].allFinite() || ratios[i].minCoeff() < 0)
      fail("writeColourRatios: ratio " + std::to_string(i) + " is not finite and non-negative");
  exec(db_, path_, "DELETE FROM colour_ratios");
  Statement insert(db_, path_, "INSERT INTO colour_ratios (vertex, r, g, b) VALUES (?1, ?2, ?3, ?4)");
  for (size_t i = 0; i < ratios.size(); ++i) {
    insert.bind(1, int64_t(i));
    for (int k = 0; k < 3; ++k) insert.bind(2 + k, double(ratios[i][k]));
    insert.step();
    insert.reset();
  }
  transaction.commit();
}

void ModelStore::writeMetadata(const ModelMetadata& metadata) {
  requireWritable("write metadata");
  const std::string problem = metadataProblem(metadata);
  if (!problem.empty()) fail("writeMetadata: " + problem);
  Transaction transaction(db_, path_);
  updateMetadataRow(db_, path_, metadata);
  transaction.commit();
}

void ModelStore::writeSceneUp(const std::optional<Eigen::Vector3d>& up) {
  requireWritable("write the scene up axis");
  if (up && (!up->allFinite() || up->norm() < 1e-9)) fail("writeSceneUp: the up axis must be finite and non-zero");
  Transaction transaction(db_, path_);
  Statement update(db_, path_, "UPDATE model SET scene_up_x = ?1, scene_up_y = ?2, scene_up_z = ?3 WHERE id = 1");
  const Eigen::Vector3d unit = up ? up->normalized() : Eigen::Vector3d::Zero();
  for (int k = 0; k < 3; ++k) {
    if (up) update.bind(1 + k, unit[k]);
    else update.bindNull(1 + k);
  }
  update.step();
  transaction.commit();
}

void ModelStore::writeRois(const std::vector<Roi>& rois) {
  requireWritable("write regions of interest");
  for (size_t i = 0; i < rois.size(); ++i) {
    const std::string problem = roiProblem(rois[i]);
    if (!problem.empty()) fail("writeRois: region of interest " + std::to_string(i) + " " + problem);
  }
  Transaction transaction(db_, path_);
  exec(db_, path_, "DELETE FROM rois");
  Statement insert(db_, path_,
                   "INSERT INTO rois (id, base_x, base_y, base_z, axis_x, axis_y, axis_z, radius, height, outline) "
                   "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)");
  std::vector<uint8_t> outline;  // bound without a copy (SQLITE_STATIC): it must outlive the step
  for (size_t i = 0; i < rois.size(); ++i) {
    const Roi& roi = rois[i];
    insert.bind(1, int64_t(i));
    if (roi.isRegion()) {
      // The cylinder columns are NOT NULL (format 2): a region stores its centroid and zeros.
      Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
      for (const Eigen::Vector3d& p : roi.outline) centroid += p / double(roi.outline.size());
      for (int k = 0; k < 3; ++k) insert.bind(2 + k, centroid[k]);
      for (int k = 0; k < 3; ++k) insert.bind(5 + k, Eigen::Vector3d::UnitZ()[k]);
      insert.bind(8, 0.0);
      insert.bind(9, 0.0);
      outline.resize(roi.outline.size() * 3 * sizeof(double));
      for (size_t p = 0; p < roi.outline.size(); ++p)
        std::memcpy(outline.data() + p * 3 * sizeof(double), roi.outline[p].data(), 3 * sizeof(double));
      insert.bindBlob(10, outline);
    } else {
      const Eigen::Vector3d axis = roi.axis.normalized();
      for (int k = 0; k < 3; ++k) insert.bind(2 + k, roi.base_centre[k]);
      for (int k = 0; k < 3; ++k) insert.bind(5 + k, axis[k]);
      insert.bind(8, roi.radius);
      insert.bind(9, roi.height);
      insert.bindNull(10);
    }
    insert.step();
    insert.reset();
  }
  transaction.commit();
}

}  // namespace diminish
