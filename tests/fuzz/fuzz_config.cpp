// The configuration loader (config/settings.cpp): any bytes as diminish.toml. Bad input must be
// a std::exception naming the problem; anything else (a crash, a sanitizer report) is a bug.
#include <exception>

#include "config/settings.h"
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto path = diminish::fuzz::writeScratch("diminish.toml", diminish::fuzz::asText(data, size));
  try {
    const diminish::Settings settings = diminish::loadSettings(path.string());
    (void)diminish::printSettings(settings);  // what `config --print` shows of what was accepted
  } catch (const std::exception&) {
  }
  return 0;
}
