#include "algo/model/model_schema.h"

#include <sqlite3.h>

#include <mutex>
#include <stdexcept>

namespace diminish::model_schema {

// Units and conventions (docs/model-format.md): model units per metadata.scale_convention; poses
// are WorldToCamera (x_cam = R x_world + t, R row-major r11..r33), OpenCV camera axes (x right,
// y down, z forward) and OpenCV pixel coordinates (centre of the top-left pixel at (0, 0));
// distortion is OpenCV's k1 k2 p1 p2 k3 k4 k5 k6; times are nanoseconds.
const char* const kVersion1Sql = R"sql(
CREATE TABLE model (
  id INTEGER PRIMARY KEY CHECK (id = 1),
  created_utc TEXT NOT NULL,
  software_version TEXT NOT NULL,
  camera_identity TEXT NOT NULL,
  scale_convention TEXT NOT NULL,
  metres_per_unit REAL NOT NULL,
  calib_width INTEGER, calib_height INTEGER,
  calib_fx REAL, calib_fy REAL, calib_cx REAL, calib_cy REAL,
  calib_k1 REAL, calib_k2 REAL, calib_p1 REAL, calib_p2 REAL,
  calib_k3 REAL, calib_k4 REAL, calib_k5 REAL, calib_k6 REAL
) STRICT;

CREATE TABLE keyframes (
  id INTEGER PRIMARY KEY,
  timestamp_ns INTEGER NOT NULL,
  width INTEGER NOT NULL, height INTEGER NOT NULL,
  fx REAL NOT NULL, fy REAL NOT NULL, cx REAL NOT NULL, cy REAL NOT NULL,
  k1 REAL NOT NULL, k2 REAL NOT NULL, p1 REAL NOT NULL, p2 REAL NOT NULL,
  k3 REAL NOT NULL, k4 REAL NOT NULL, k5 REAL NOT NULL, k6 REAL NOT NULL,
  r11 REAL NOT NULL, r12 REAL NOT NULL, r13 REAL NOT NULL,
  r21 REAL NOT NULL, r22 REAL NOT NULL, r23 REAL NOT NULL,
  r31 REAL NOT NULL, r32 REAL NOT NULL, r33 REAL NOT NULL,
  t1 REAL NOT NULL, t2 REAL NOT NULL, t3 REAL NOT NULL,
  image_codec TEXT NOT NULL,
  image_channels INTEGER NOT NULL,
  image BLOB NOT NULL
) STRICT;

CREATE TABLE vertices (
  id INTEGER PRIMARY KEY,
  x REAL NOT NULL, y REAL NOT NULL, z REAL NOT NULL
) STRICT;

CREATE TABLE triangles (
  id INTEGER PRIMARY KEY,
  v0 INTEGER NOT NULL, v1 INTEGER NOT NULL, v2 INTEGER NOT NULL
) STRICT;

CREATE TABLE colour_ratios (
  vertex INTEGER PRIMARY KEY,
  r REAL NOT NULL, g REAL NOT NULL, b REAL NOT NULL
) STRICT;
)sql";

namespace {

const std::vector<Migration> kMigrations = {
    {2, "scene up axis and cylinder regions of interest",
     R"sql(
ALTER TABLE model ADD COLUMN scene_up_x REAL;
ALTER TABLE model ADD COLUMN scene_up_y REAL;
ALTER TABLE model ADD COLUMN scene_up_z REAL;
CREATE TABLE rois (
  id INTEGER PRIMARY KEY,
  base_x REAL NOT NULL, base_y REAL NOT NULL, base_z REAL NOT NULL,
  axis_x REAL NOT NULL, axis_y REAL NOT NULL, axis_z REAL NOT NULL,
  radius REAL NOT NULL, height REAL NOT NULL
) STRICT;
)sql",
     nullptr},
    {3, "the stored calibration a model was captured with",
     R"sql(
ALTER TABLE model ADD COLUMN calibration_id TEXT;
)sql",
     nullptr},
    {4, "per-keyframe relocalization features with their 3D points",
     R"sql(
CREATE TABLE keyframe_features (
  keyframe INTEGER PRIMARY KEY REFERENCES keyframes(id),
  kind TEXT NOT NULL,
  count INTEGER NOT NULL,
  descriptor_type INTEGER NOT NULL,
  descriptor_cols INTEGER NOT NULL,
  pixels BLOB NOT NULL,
  points BLOB NOT NULL,
  descriptors BLOB NOT NULL
) STRICT;
)sql",
     nullptr},
    {5, "how the camera moved while capturing (still cameras)",
     R"sql(
ALTER TABLE model ADD COLUMN camera_motion TEXT;
)sql",
     nullptr},
    {6, "image-region ROIs (an outline on the model's surface)",
     R"sql(
ALTER TABLE rois ADD COLUMN outline BLOB;
)sql",
     nullptr},
};

void exec(sqlite3* db, const std::string& sql, const std::string& what) {
  char* message = nullptr;
  if (sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &message) != SQLITE_OK) {
    const std::string why = message ? message : sqlite3_errmsg(db);
    sqlite3_free(message);
    throw std::runtime_error(what + ": " + why);
  }
}

}  // namespace

const std::vector<Migration>& migrations() { return kMigrations; }

void migrate(sqlite3* db, int from_version) {
  for (const Migration& step : kMigrations) {
    if (step.to_version <= from_version) continue;
    const std::string what = "migration to format " + std::to_string(step.to_version) + " (" + step.description + ")";
    exec(db, step.sql, what);
    if (step.code) step.code(db);
  }
  exec(db, "PRAGMA user_version = " + std::to_string(kCurrentFormatVersion), "setting the format version");
}

Schema readSchema(sqlite3* db) {
  Schema schema;
  sqlite3_stmt* tables = nullptr;
  if (sqlite3_prepare_v2(db, "SELECT name, strict FROM pragma_table_list WHERE schema = 'main' AND type = 'table' "
                             "AND name NOT LIKE 'sqlite_%'", -1, &tables, nullptr) != SQLITE_OK)
    throw std::runtime_error(std::string("reading the schema: ") + sqlite3_errmsg(db));
  int rc;
  while ((rc = sqlite3_step(tables)) == SQLITE_ROW) {
    Table& table = schema[reinterpret_cast<const char*>(sqlite3_column_text(tables, 0))];
    table.strict = sqlite3_column_int(tables, 1) != 0;
  }
  sqlite3_finalize(tables);
  if (rc != SQLITE_DONE) throw std::runtime_error(std::string("reading the schema: ") + sqlite3_errmsg(db));

  for (auto& [name, table] : schema) {
    sqlite3_stmt* columns = nullptr;
    if (sqlite3_prepare_v2(db, "SELECT name, type, \"notnull\", pk FROM pragma_table_info(?1)", -1, &columns,
                           nullptr) != SQLITE_OK)
      throw std::runtime_error(std::string("reading the schema: ") + sqlite3_errmsg(db));
    sqlite3_bind_text(columns, 1, name.c_str(), -1, SQLITE_TRANSIENT);
    while ((rc = sqlite3_step(columns)) == SQLITE_ROW)
      table.columns.push_back({reinterpret_cast<const char*>(sqlite3_column_text(columns, 0)),
                               reinterpret_cast<const char*>(sqlite3_column_text(columns, 1)),
                               sqlite3_column_int(columns, 2) != 0, sqlite3_column_int(columns, 3) != 0});
    sqlite3_finalize(columns);
    if (rc != SQLITE_DONE) throw std::runtime_error(std::string("reading the schema: ") + sqlite3_errmsg(db));
  }
  return schema;
}

const Schema& expectedSchema(int version) {
  static std::once_flag built;
  static std::map<int, Schema> by_version;
  std::call_once(built, [] {
    sqlite3* db = nullptr;
    if (sqlite3_open(":memory:", &db) != SQLITE_OK) throw std::runtime_error("cannot open an in-memory database");
    try {
      exec(db, kVersion1Sql, "format 1 schema");
      by_version[1] = readSchema(db);
      for (const Migration& step : kMigrations) {
        exec(db, step.sql, "migration to format " + std::to_string(step.to_version));
        by_version[step.to_version] = readSchema(db);
      }
    } catch (...) {
      sqlite3_close(db);
      throw;
    }
    sqlite3_close(db);
  });
  const auto it = by_version.find(version);
  if (it == by_version.end()) throw std::out_of_range("no schema for format version " + std::to_string(version));
  return it->second;
}

}  // namespace diminish::model_schema
