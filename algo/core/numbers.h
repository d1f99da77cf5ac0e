// Small helpers for the numbers of messages and statistics, shared so that every message prints a
// figure the same way.
#pragma once

#include <algorithm>
#include <sstream>
#include <string>
#include <vector>

namespace diminish {

// `value` with `digits` after the point: fixed(12.345, 1) is "12.3".
inline std::string fixed(double value, int digits) {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(digits);
  s << value;
  return s.str();
}

// The median of `values` (the upper middle one of an even count), which it reorders; 0 when empty.
inline double medianInPlace(std::vector<double>& values) {
  if (values.empty()) return 0;
  const auto mid = values.begin() + values.size() / 2;
  std::nth_element(values.begin(), mid, values.end());
  return *mid;
}

}  // namespace diminish
