// The on-disk schema of a model file and its history (docs/model-format.md describes it).
// Version 1 is kept verbatim as it shipped; every later version is a migration step on top of it,
// and a new file is made the same way (version 1, then every step), so a migrated file and a new
// one have exactly the same schema.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

struct sqlite3;

namespace diminish::model_schema {

// PRAGMA application_id of every model file: "DIMI". A SQLite file without it is not a model.
constexpr int32_t kApplicationId = 0x44494D49;
// PRAGMA user_version written by this build; it reads every version from 1 to this one.
constexpr int kCurrentFormatVersion = 6;

// The schema format version 1 created (historical: never edit it).
extern const char* const kVersion1Sql;

struct Migration {
  int to_version;           // applied to a file at to_version - 1
  const char* description;  // for logs and docs
  const char* sql;          // the schema change
  // Data changes SQL cannot express; may be null. Throws on failure (the step is rolled back).
  void (*code)(sqlite3* db);
};

// In order: to_version 2, 3, ...; the last one's to_version is kCurrentFormatVersion.
const std::vector<Migration>& migrations();

// Brings a database at `from_version` to kCurrentFormatVersion (sets user_version too). Runs
// inside the caller's transaction. Throws std::runtime_error naming the failed step.
void migrate(sqlite3* db, int from_version);

struct Column {
  std::string name;
  std::string type;
  bool not_null = false;
  bool primary_key = false;
  bool operator==(const Column&) const = default;
};
struct Table {
  bool strict = false;  // STRICT tables refuse values of the wrong type
  std::vector<Column> columns;
  bool operator==(const Table&) const = default;
};
using Schema = std::map<std::string, Table>;  // by table name

// The tables and columns a file of `version` has: built once by running the history above on
// an in-memory database, so it can never disagree with what the code writes.
const Schema& expectedSchema(int version);

// What a database holds: its tables (not SQLite's own) and their columns.
Schema readSchema(sqlite3* db);

}  // namespace diminish::model_schema
