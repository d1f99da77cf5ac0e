// Reading a request's fields once the command table has checked their types
// (requestFieldError): a field that is absent gives the fallback.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>

#include <nlohmann/json.hpp>

namespace diminish::daemon {

inline std::string text(const nlohmann::json& request, const char* key, const std::string& fallback = {}) {
  return request.contains(key) ? request[key].get<std::string>() : fallback;
}
inline double number(const nlohmann::json& request, const char* key, double fallback) {
  return request.contains(key) ? request[key].get<double>() : fallback;
}
inline bool flag(const nlohmann::json& request, const char* key, bool fallback) {
  return request.contains(key) ? request[key].get<bool>() : fallback;
}
// An index into a list of `size` `what`s (default 0). Any JSON integer is answered as it was given
// (2^64-1 too); one out of range throws std::invalid_argument: "no ROI 7 (there are 1)". The
// default too is checked: with an empty list there is no ROI 0 (roi.adjust with no ROI and no
// index indexed an empty vector: found by fuzz_control_protocol).
inline size_t listIndex(const nlohmann::json& request, const char* key, size_t size, const std::string& what) {
  if (!request.contains(key)) {
    if (size == 0) throw std::invalid_argument("no " + what + " (there are none)");
    return 0;
  }
  const nlohmann::json& value = request[key];
  const bool in_range = value.is_number_unsigned() ? value.get<uint64_t>() < size
                                                   : value.get<int64_t>() >= 0 && uint64_t(value.get<int64_t>()) < size;
  if (!in_range) throw std::invalid_argument("no " + what + " " + value.dump() + " (there are " + std::to_string(size) + ")");
  return value.is_number_unsigned() ? size_t(value.get<uint64_t>()) : size_t(value.get<int64_t>());
}

}  // namespace diminish::daemon
