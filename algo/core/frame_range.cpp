#include "algo/core/frame_range.h"

#include <charconv>

namespace diminish {

Result<FrameRange> parseFrameRange(const std::string& text) {
  if (text.empty()) return FrameRange{};
  const std::string usage = "expected A:B (0-based frame indices, B exclusive, either may be empty), got '" + text + "'";
  const auto colon = text.find(':');
  if (colon == std::string::npos || text.find(':', colon + 1) != std::string::npos) return Failure{usage};
  const auto integer = [](const std::string& part, int64_t& value) {
    const auto [end, ec] = std::from_chars(part.data(), part.data() + part.size(), value);
    return ec == std::errc() && end == part.data() + part.size();
  };
  FrameRange range;
  const std::string first = text.substr(0, colon), second = text.substr(colon + 1);
  if (!first.empty() && !integer(first, range.begin)) return Failure{usage};
  if (!second.empty()) {
    int64_t end = 0;
    if (!integer(second, end)) return Failure{usage};
    range.end = end;
  }
  if (range.begin < 0) return Failure{"the range '" + text + "' starts before frame 0"};
  if (range.end && *range.end <= range.begin)
    return Failure{"the range '" + text + "' is empty: B (exclusive) must be greater than A"};
  return range;
}

}  // namespace diminish
