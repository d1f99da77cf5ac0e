// Replacing a file so that a crash or a full disk leaves either the old or the new content, never
// a torn one: write a sibling temporary, fsync it, rename it over, fsync the directory. Every
// durable write of the project (models, the state file, calibrations, snapshots) goes through here.
#pragma once

#include <filesystem>
#include <string_view>

#include "algo/core/result.h"

namespace diminish {

// Writes `text` to FILE.partial and renames it over `file` (the temporary is removed on failure).
Result<void> writeFileAtomically(const std::filesystem::path& file, std::string_view text);

// The last step for a temporary written by other means (a SQLite model, an encoded image): fsync
// it, rename it over `file`, fsync the directory. On failure the temporary is removed.
Result<void> replaceWithTemporary(const std::filesystem::path& temporary, const std::filesystem::path& file);

}  // namespace diminish
