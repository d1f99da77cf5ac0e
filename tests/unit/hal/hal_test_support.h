// Paths to the data the hal tests read, and a temporary folder that cleans up after itself.
#pragma once

#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>

#include "tests/unit/support/shared_data.h"

namespace diminish::test {

namespace fs = std::filesystem;

inline fs::path vispImages(const std::string& sub) { return fs::path(DIMINISH_VISP_IMAGES_DIR) / sub; }
// tests/fixtures/datasets/<sub>: the hand-written fixtures.
inline fs::path datasetFixture(const std::string& sub) { return fs::path(DIMINISH_DATASET_FIXTURES) / sub; }

class TempDir {
 public:
  TempDir() {
    std::random_device seed;
    path_ = fs::temp_directory_path() / ("diminish-hal-test-" + std::to_string(seed()) + "-" +
                                         std::to_string(std::chrono::steady_clock::now().time_since_epoch().count()));
    fs::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const fs::path& path() const { return path_; }
  fs::path operator/(const std::string& sub) const { return path_ / sub; }

 private:
  fs::path path_;
};

inline void writeText(const fs::path& file, const std::string& text) {
  fs::create_directories(file.parent_path());
  std::ofstream(file, std::ios::binary) << text;
}

}  // namespace diminish::test

// Tests on data from outside the project skip (not fail) where that data is not installed.
#define DIMINISH_SKIP_WITHOUT(path)                                                      \
  do {                                                                                   \
    if (!std::filesystem::exists(path)) GTEST_SKIP() << (path).string() << " is absent"; \
  } while (0)
