// Runs the `diminish` CLI built beside the tests (DIMINISH_BIN_DIR) and captures what it prints,
// for the CLI tests of every area. Header-only.
#pragma once

#include <cstdio>
#include <filesystem>
#include <set>
#include <string>

#include <sys/wait.h>
#include <unistd.h>

namespace diminish::test {

struct Ran {
  int status = -1;     // the exit code; -1 when it did not exit (or could not start)
  std::string output;  // stdout and stderr together
};

// `diminish ARGS` through the shell (ARGS quoted as the caller needs).
inline Ran run(const std::string& args) {
  Ran r;
  const std::string command = std::string(DIMINISH_BIN_DIR) + "/diminish " + args + " 2>&1";
  FILE* pipe = popen(command.c_str(), "r");
  if (!pipe) return r;
  char buffer[512];
  while (fgets(buffer, sizeof buffer, pipe)) r.output += buffer;
  const int status = pclose(pipe);
  r.status = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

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
