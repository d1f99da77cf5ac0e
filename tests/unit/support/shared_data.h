// Where the team's shared data lives: DIMINISH_SHARED_DIR (../shared beside the clone, set by
// CMake). Tests that need a set check that it is there and skip without it.
#pragma once

#include <filesystem>
#include <string>

namespace diminish::test {

// `relative` under shared/data/ (a std::filesystem::path, which converts to std::string).
inline std::filesystem::path sharedData(const std::string& relative) {
  return std::filesystem::path(DIMINISH_SHARED_DIR) / "data" / relative;
}

}  // namespace diminish::test
