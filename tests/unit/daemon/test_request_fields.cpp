// The request field readers every command handler uses (daemon/request_fields.h).
#include <limits>
#include <stdexcept>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "daemon/request_fields.h"

namespace diminish::daemon {
namespace {

using nlohmann::json;

size_t indexOf(const json& request, size_t size) { return listIndex(request, "index", size, "ROI"); }

TEST(RequestFields, AListIndexIsInRangeOrRefused) {
  EXPECT_EQ(indexOf(json::object(), 3), 0u);
  EXPECT_EQ(indexOf({{"index", 2}}, 3), 2u);
  EXPECT_THROW(indexOf({{"index", 3}}, 3), std::invalid_argument);
  EXPECT_THROW(indexOf({{"index", -1}}, 3), std::invalid_argument);
  EXPECT_THROW(indexOf({{"index", std::numeric_limits<uint64_t>::max()}}, 3), std::invalid_argument);
}

// roi.adjust with no ROI and no index read element 0 of an empty list (found by fuzzing): the
// default index is refused like any other when the list is empty.
TEST(RequestFields, TheDefaultIndexOfAnEmptyListIsRefused) {
  try {
    indexOf(json::object(), 0);
    FAIL() << "index 0 of an empty list was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "no ROI (there are none)");
  }
  EXPECT_THROW(indexOf({{"index", 0}}, 0), std::invalid_argument);
}

}  // namespace
}  // namespace diminish::daemon
