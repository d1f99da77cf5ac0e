// Press classification (debounce, short, long) on scripted edges, and openButtonSource's errors.
// No GPIO here: the real lines are exercised under QEMU with gpio-sim (tests/hil).
#include <gtest/gtest.h>

#include <poll.h>

#include "generated/build_config.h"
#include "hal/gpio/open_button_source.h"
#include "hal/gpio/press_classifier.h"

namespace diminish::hal {
namespace {

constexpr int64_t ms = 1'000'000;

struct Script {
  PressClassifier classifier{30 * ms, 1000 * ms};
  std::vector<ClassifiedPress> out;
  void edge(bool active, int64_t t) { classifier.edge(active, t * ms, out); }
  // What the backend does: sleep until the deadline, then advance.
  void runUntil(int64_t t) {
    while (auto d = classifier.nextDeadline()) {
      if (*d > t * ms) break;
      classifier.advance(*d, out);
    }
    classifier.advance(t * ms, out);
  }
};

TEST(PressClassifier, CleanShortPressIsReportedAtReleaseWithItsDuration) {
  Script s;
  s.edge(true, 100);
  s.runUntil(300);
  EXPECT_TRUE(s.out.empty());
  EXPECT_TRUE(s.classifier.pressed());
  s.edge(false, 350);
  EXPECT_TRUE(s.out.empty()) << "a release counts only once it has settled";
  s.runUntil(400);
  ASSERT_EQ(s.out.size(), 1u);
  EXPECT_EQ(s.out[0].kind, PressKind::Short);
  EXPECT_EQ(s.out[0].pressed_at_ns, 100 * ms);
  EXPECT_EQ(s.out[0].duration_ns, 250 * ms);
}

TEST(PressClassifier, BouncingContactsGiveOnePressDatedFromTheFirstEdge) {
  Script s;
  s.edge(true, 100);  // press, bouncing for 4 ms
  s.edge(false, 102);
  s.edge(true, 104);
  s.runUntil(500);
  s.edge(false, 500);  // release, bouncing for 3 ms
  s.edge(true, 501);
  s.edge(false, 503);
  s.runUntil(700);
  ASSERT_EQ(s.out.size(), 1u);
  EXPECT_EQ(s.out[0].kind, PressKind::Short);
  EXPECT_EQ(s.out[0].pressed_at_ns, 100 * ms);
  EXPECT_EQ(s.out[0].duration_ns, 400 * ms);
}

TEST(PressClassifier, GlitchShorterThanDebounceIsNoPress) {
  Script s;
  s.edge(true, 100);
  s.edge(false, 110);
  s.runUntil(1000);
  EXPECT_TRUE(s.out.empty());
  EXPECT_FALSE(s.classifier.pressed());
  EXPECT_FALSE(s.classifier.nextDeadline().has_value()) << "nothing left to wake up for";
}

TEST(PressClassifier, LongPressIsReportedWhenTheHoldReachesTheThresholdNotAtRelease) {
  Script s;
  s.edge(true, 100);
  s.runUntil(1099);
  EXPECT_TRUE(s.out.empty());
  ASSERT_TRUE(s.classifier.nextDeadline().has_value());
  EXPECT_EQ(*s.classifier.nextDeadline(), 1100 * ms) << "the backend arms its timer for this";
  s.runUntil(1100);
  ASSERT_EQ(s.out.size(), 1u);
  EXPECT_EQ(s.out[0].kind, PressKind::Long);
  EXPECT_EQ(s.out[0].pressed_at_ns, 100 * ms);
  EXPECT_EQ(s.out[0].duration_ns, 1000 * ms);
  s.edge(false, 3000);
  s.runUntil(4000);
  EXPECT_EQ(s.out.size(), 1u) << "the release of a long press reports nothing more";
}

TEST(PressClassifier, LateWakeUpAfterReleaseStillClassifiesByTheRealHold) {
  // The loop was busy: the release edge (at 1200, after a 1100 ms hold) is read only at 5000.
  Script s;
  s.edge(true, 100);
  s.classifier.advance(130 * ms, s.out);
  s.edge(false, 1200);
  s.classifier.advance(5000 * ms, s.out);
  ASSERT_EQ(s.out.size(), 1u);
  EXPECT_EQ(s.out[0].kind, PressKind::Long);
  EXPECT_EQ(s.out[0].duration_ns, 1100 * ms);
}

TEST(PressClassifier, ReleaseBounceJustBeforeTheThresholdIsAShortPress) {
  Script s;
  s.edge(true, 0);
  s.runUntil(990);
  s.edge(false, 995);  // released 5 ms before the threshold, still bouncing when it passes
  s.edge(true, 996);
  s.edge(false, 998);
  s.runUntil(2000);
  ASSERT_EQ(s.out.size(), 1u);
  EXPECT_EQ(s.out[0].kind, PressKind::Short);
  EXPECT_EQ(s.out[0].duration_ns, 995 * ms);
}

TEST(PressClassifier, HoldAlreadyActiveAtStartIsIgnoredUntilReleased) {
  PressClassifier c(30 * ms, 1000 * ms, /*initially_active=*/true);
  std::vector<ClassifiedPress> out;
  c.advance(5000 * ms, out);
  c.edge(false, 6000 * ms, out);
  c.advance(7000 * ms, out);
  EXPECT_TRUE(out.empty());
  c.edge(true, 8000 * ms, out);
  c.edge(false, 8100 * ms, out);
  c.advance(9000 * ms, out);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].kind, PressKind::Short);
}

TEST(PressClassifier, RepeatedLevelFromAMissedEdgeIsIgnored) {
  Script s;
  s.edge(true, 100);
  s.edge(true, 200);  // the kernel queue overflowed or read a bounced level
  s.runUntil(300);
  s.edge(false, 400);
  s.runUntil(500);
  ASSERT_EQ(s.out.size(), 1u);
  EXPECT_EQ(s.out[0].pressed_at_ns, 100 * ms);
}

TEST(PressClassifier, ZeroDebounceReportsAtTheEdge) {
  PressClassifier c(0, 1000 * ms);
  std::vector<ClassifiedPress> out;
  c.edge(true, 10 * ms, out);
  c.edge(false, 60 * ms, out);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].duration_ns, 50 * ms);
}

GpioLineConfig line(std::string name, std::string chip, std::string offset) {
  GpioLineConfig l;
  l.name = std::move(name);
  l.chip = std::move(chip);
  l.line = std::move(offset);
  return l;
}

ButtonConfig withButtons(std::vector<GpioLineConfig> lines) {
  ButtonConfig config;
  config.buttons = std::move(lines);
  return config;
}

TEST(OpenButtonSource, EmptyConfigGivesASourceWhoseFdNeverFires) {
  auto opened = openButtonSource({});
  ASSERT_TRUE(opened) << opened.error();
  ButtonSource& source = **opened;
  pollfd p{source.fd(), POLLIN, 0};
  EXPECT_EQ(poll(&p, 1, 20), 0);
  std::vector<ButtonEvent> events;
  EXPECT_TRUE(source.readEvents(events));
  EXPECT_TRUE(events.empty());
  EXPECT_TRUE(source.setIndicator(true));  // no LED: a no-op
}

TEST(OpenButtonSource, BadConfigIsRefusedWithTheReason) {
  struct Case {
    ButtonConfig config;
    std::string expected;
  };
  std::vector<Case> cases;
  cases.push_back({withButtons({line("a", "gpiochip0", "0"), line("a", "gpiochip0", "1")}), "two buttons are named 'a'"});
  cases.push_back({withButtons({line("a", "", "0")}), "no chip"});
  cases.push_back({withButtons({line("a", "gpiochip0", "")}), "no line"});
  ButtonConfig bias = withButtons({line("a", "gpiochip0", "0")});
  bias.buttons[0].bias = "pull-sideways";
  cases.push_back({bias, "unknown bias 'pull-sideways'"});
  ButtonConfig times = withButtons({line("a", "gpiochip0", "0")});
  times.long_press_ms = 10;
  cases.push_back({times, "long_press_ms must be longer than debounce_ms"});
  for (const Case& c : cases) {
    const auto source = openButtonSource(c.config);
    EXPECT_FALSE(source);
    EXPECT_NE(source.error().find(c.expected), std::string::npos) << source.error();
  }
}

TEST(OpenButtonSource, MissingChipNamesTheButtonTheChipAndWhatIsThere) {
  ButtonConfig config = withButtons({line("a", "no-such-gpio-chip", "3")});
  const auto source = openButtonSource(config);
  EXPECT_FALSE(source);
  const std::string& error = source.error();
#if DIMINISH_HAVE_GPIOD
  EXPECT_NE(error.find("gpio button 'a'"), std::string::npos) << error;
  EXPECT_NE(error.find("no such GPIO chip"), std::string::npos) << error;
  EXPECT_NE(error.find("chips here:"), std::string::npos) << error;
#else
  EXPECT_NE(error.find("no gpiod backend"), std::string::npos) << error;
#endif
}

}  // namespace
}  // namespace diminish::hal
