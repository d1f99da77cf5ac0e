// Test helper for test_model_kill: opens an existing model, writes "open\n" to stdout, then
// appends keyframes until killed, writing "<id>\n" after each append returns (after its commit).
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <string>

#include "algo/model/model_store.h"
#include "tests/unit/model/model_test_support.h"

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: model_kill_writer MODEL FIRST_INDEX\n");
    return 2;
  }
  try {
    diminish::ModelStore store = diminish::ModelStore::open(argv[1]);
    if (::write(STDOUT_FILENO, "open\n", 5) != 5) return 1;
    for (int index = std::atoi(argv[2]);; ++index) {
      // 160x120 keyframes keep each transaction several pages long, so kills land mid-write.
      const int64_t id = store.appendKeyframe(diminish::test::syntheticKeyframe(index, index % 2 ? 1 : 3, 160, 120));
      const std::string line = std::to_string(id) + "\n";
      if (::write(STDOUT_FILENO, line.data(), line.size()) != ssize_t(line.size())) return 1;
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "model_kill_writer: %s\n", e.what());
    return 1;
  }
}
