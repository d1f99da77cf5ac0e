#include <gtest/gtest.h>

#include "algo/core/frame_range.h"

using namespace diminish;

TEST(FrameRange, ParsesEveryForm) {
  const auto all = parseFrameRange("");
  ASSERT_TRUE(all.ok());
  EXPECT_EQ(all->begin, 0);
  EXPECT_FALSE(all->end);
  const auto both = parseFrameRange("5:12");
  ASSERT_TRUE(both.ok()) << both.error();
  EXPECT_EQ(both->begin, 5);
  EXPECT_EQ(*both->end, 12);
  const auto open_end = parseFrameRange("56:");
  ASSERT_TRUE(open_end.ok());
  EXPECT_EQ(open_end->begin, 56);
  EXPECT_FALSE(open_end->end);
  const auto open_start = parseFrameRange(":3");
  ASSERT_TRUE(open_start.ok());
  EXPECT_EQ(open_start->begin, 0);
  EXPECT_EQ(*open_start->end, 3);
}

TEST(FrameRange, RefusesWhatIsNotARangeSayingWhy) {
  for (const char* text : {"5", "a:b", "1:2:3", "1.5:3", " 1:3", "1:3 ", "99999999999999999999:1"}) {
    const auto r = parseFrameRange(text);
    EXPECT_FALSE(r.ok()) << text;
    EXPECT_NE(r.error().find("expected A:B"), std::string::npos) << text << ": " << r.error();
  }
  EXPECT_NE(parseFrameRange("5:2").error().find("is empty"), std::string::npos);
  EXPECT_NE(parseFrameRange("5:5").error().find("is empty"), std::string::npos);
  EXPECT_NE(parseFrameRange("-1:5").error().find("before frame 0"), std::string::npos);
}

TEST(Result, CarriesAValueOrTheReason) {
  Result<int> good = 3;
  ASSERT_TRUE(good.ok());
  EXPECT_EQ(*good, 3);
  Result<int> bad = Failure{"no value"};
  EXPECT_FALSE(bad);
  EXPECT_EQ(bad.error(), "no value");
  EXPECT_EQ(Result<int>(Failure{""}).error(), "unknown error") << "a failure always says something";
  const Result<void> done;
  EXPECT_TRUE(done.ok());
  const Result<void> failed = Failure{"disk full"};
  EXPECT_FALSE(failed.ok());
  EXPECT_EQ(failed.error(), "disk full");
}
