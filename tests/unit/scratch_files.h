// Scratch files for tests: one directory per test process under TMP, removed when it exits.
// Header-only; no dependency on the programs under test.
#pragma once

#include <filesystem>
#include <set>
#include <string>
#include <system_error>

#include <unistd.h>

namespace diminish::test {

// The scratch directories this test process made, removed when it exits (CTest runs each test in
// a process of its own), so that runs leave nothing behind in TMP.
struct ScratchDirectories {
  std::set<std::filesystem::path> made;
  ~ScratchDirectories() {
    for (const auto& dir : made) {
      std::error_code ec;
      std::filesystem::remove_all(dir, ec);
    }
  }
};

// TMP/PREFIX-PID/NAME, the directory made: one scratch directory per test process.
inline std::filesystem::path scratchFile(const std::string& prefix, const std::string& name) {
  static ScratchDirectories directories;
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / (prefix + "-" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  directories.made.insert(dir);
  return dir / name;
}

}  // namespace diminish::test
