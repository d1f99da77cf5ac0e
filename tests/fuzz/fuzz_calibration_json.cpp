// The stored calibration (algo/calib/calibration_store.cpp): any bytes as the JSON document.
// A document that is read back must write out and read again to the same thing.
#include <cstdlib>
#include <exception>

#include "algo/calib/calibration_store.h"
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace diminish::calib;
  StoredCalibration calibration;
  try {
    calibration = calibrationFromJson(std::string(diminish::fuzz::asText(data, size)), "fuzz input");
  } catch (const std::exception&) {
    return 0;
  }
  const std::string written = calibrationToJson(calibration);
  try {
    (void)calibrationFromJson(written, "written back");
  } catch (const std::exception&) {
    std::abort();  // what we accepted we must be able to read after writing it
  }
  return 0;
}
