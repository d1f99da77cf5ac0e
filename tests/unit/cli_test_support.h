// Runs the `diminish` CLI built beside the tests (DIMINISH_BIN_DIR) and captures what it prints,
// for the CLI tests of every area. Header-only.
#pragma once

#include <cstdio>
#include <filesystem>
#include <string>

#include <sys/wait.h>

#include "tests/unit/scratch_files.h"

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

}  // namespace diminish::test
