// Replacing a small file so that a crash or a full disk leaves either the old or the new content,
// never a torn one: write a sibling temporary, fsync it, rename it over, fsync the directory.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

namespace diminish {

// Returns an empty string on success, otherwise what failed (the temporary is removed).
std::string writeFileAtomically(const std::filesystem::path& file, std::string_view text);

}  // namespace diminish
