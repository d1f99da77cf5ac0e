// A selection of frames of a replayed sequence, written "A:B": 0-based source indices, A the first
// played (inclusive, empty = 0), B one past the last (exclusive, empty = to the end).
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "algo/core/result.h"

namespace diminish {

struct FrameRange {
  int64_t begin = 0;
  std::optional<int64_t> end;
};

// "A:B", ":B", "A:" or "" (everything). Refuses negative or empty ranges (B <= A) and anything that
// is not two integers around one colon, saying which.
Result<FrameRange> parseFrameRange(const std::string& text);

}  // namespace diminish
