// Checks the gpiod button backend against gpio-sim inside the HIL guest (tests/hil/guest/gpio.sh):
//   hil_gpio_check CHIP SIM_DIR
// CHIP: the gpio-sim chip ("gpiochip1"); SIM_DIR: its sysfs folder (.../gpio-sim.0/gpiochip1), whose
// sim_gpioN/pull this program toggles to press the button (line 0, named "button", active low with
// a pull-up) and whose sim_gpio3/value shows the LED it drives. Everything arrives through the
// source's fd, polled here as the daemon's loop does. Exit 77 when SIM_DIR is absent.
#include <poll.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "hal/gpio/open_button_source.h"

using namespace diminish::hal;
using diminish::Result;
using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;

namespace {

int failures = 0;
void check(bool ok, const std::string& what) {
  std::printf("%s %s\n", ok ? "ok  " : "FAIL", what.c_str());
  std::fflush(stdout);
  if (!ok) ++failures;
}

std::string sim;
void pull(bool down) {
  std::ofstream(sim + "/sim_gpio0/pull") << (down ? "pull-down" : "pull-up");
}
std::string readValue(int line) {
  std::string v;
  std::ifstream(sim + "/sim_gpio" + std::to_string(line) + "/value") >> v;
  return v;
}

// Polls the source's fd for up to `timeout` and collects what it reports.
std::vector<ButtonEvent> collect(ButtonSource& source, std::chrono::milliseconds timeout, size_t stop_after = 100) {
  std::vector<ButtonEvent> events;
  const auto end = Clock::now() + timeout;
  while (events.size() < stop_after) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(end - Clock::now()).count();
    if (left <= 0) break;
    pollfd p{source.fd(), POLLIN, 0};
    if (poll(&p, 1, int(left)) <= 0) continue;
    if (Result<void> read = source.readEvents(events); !read) std::printf("  readEvents: %s\n", read.error().c_str());
  }
  return events;
}

double ms(int64_t ns) { return double(ns) / 1e6; }

}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: hil_gpio_check CHIP SIM_DIR\n");
    return 2;
  }
  const std::string chip = argv[1];
  sim = argv[2];
  if (!std::filesystem::exists(sim + "/sim_gpio0/pull")) {
    std::printf("SKIP: %s has no sim_gpio0 (gpio-sim not configured)\n", sim.c_str());
    return 77;
  }
  ButtonConfig config;
  GpioLineConfig button;
  button.name = "a";
  button.chip = chip;
  button.line = "button";  // by name
  button.active_low = true;
  button.bias = "pull-up";  // gpio-sim applies the requested bias as its simulated pull
  config.buttons.push_back(button);
  GpioLineConfig led;
  led.name = "led";
  led.chip = chip;
  led.line = "3";  // by offset
  led.active_low = false;
  config.led = led;
  config.debounce_ms = 30;
  config.long_press_ms = 1500;

  Result<std::unique_ptr<ButtonSource>> opened = openButtonSource(config);
  check(opened.ok(), "open the button (by line name) and the LED (by offset) on " + chip +
                         (opened ? "" : ": " + opened.error()));
  if (!opened) return 1;
  std::unique_ptr<ButtonSource> source = std::move(*opened);

  // Idle: the fd stays quiet (nothing is polled behind it).
  check(collect(*source, 300ms).empty(), "no events while idle");

  // Short press: 250 ms.
  pull(true);
  std::this_thread::sleep_for(250ms);
  pull(false);
  auto events = collect(*source, 1000ms);
  check(events.size() == 1 && events[0].kind == PressKind::Short && events[0].button == "a",
        "a 250 ms press is one short press (" + std::to_string(events.size()) + " events)");
  if (!events.empty()) {
    const double held = ms(events[0].duration_ns);
    check(held >= 200 && held < 1500, "its kernel-timed duration is " + std::to_string(held) + " ms");
    timespec now{};
    clock_gettime(CLOCK_MONOTONIC, &now);
    const double age = ms(int64_t(now.tv_sec) * 1'000'000'000 + now.tv_nsec - events[0].pressed_at_ns);
    check(age > 0 && age < 10000, "its timestamp is CLOCK_MONOTONIC (" + std::to_string(age) + " ms ago)");
  }

  // Long press: reported while still held, once the hold reaches 1500 ms.
  const auto pressed = Clock::now();
  pull(true);
  events = collect(*source, 6000ms, 1);
  const double reported_after = std::chrono::duration<double, std::milli>(Clock::now() - pressed).count();
  check(events.size() == 1 && events[0].kind == PressKind::Long,
        "holding gives a long press before release (after " + std::to_string(reported_after) + " ms)");
  check(reported_after >= 1400, "not before the long-press time");
  pull(false);
  events = collect(*source, 600ms);
  check(events.empty(), "its release reports nothing more (" + std::to_string(events.size()) + " events)");

  // Bouncing contacts: down/up/down within a few ms, then a 300 ms press: one short press.
  pull(true);
  std::this_thread::sleep_for(2ms);
  pull(false);
  std::this_thread::sleep_for(2ms);
  pull(true);
  std::this_thread::sleep_for(300ms);
  pull(false);
  std::this_thread::sleep_for(3ms);
  pull(true);
  std::this_thread::sleep_for(3ms);
  pull(false);
  events = collect(*source, 1000ms);
  check(events.size() == 1 && events[0].kind == PressKind::Short, "a bouncing press is one short press (" +
                                                                       std::to_string(events.size()) + " events)");

  // A glitch shorter than the debounce is no press.
  pull(true);
  pull(false);
  events = collect(*source, 500ms);
  check(events.empty(), "a glitch is no press (" + std::to_string(events.size()) + " events)");

  // LED.
  Result<void> lit = source->setIndicator(true);
  check(readValue(3) == "1", "LED on drives line 3 high (value " + readValue(3) + ")" + (lit ? "" : ": " + lit.error()));
  lit = source->setIndicator(false);
  check(readValue(3) == "0", "LED off drives it low (value " + readValue(3) + ")" + (lit ? "" : ": " + lit.error()));

  // Errors: a line the chip lacks, a busy line.
  ButtonConfig bad = config;
  bad.led.reset();
  bad.buttons[0].line = "no-such-line";
  Result<std::unique_ptr<ButtonSource>> refused = openButtonSource(bad);
  check(!refused && refused.error().find("no line named 'no-such-line'") != std::string::npos,
        "a missing line name is refused: " + refused.error());
  bad.buttons[0].line = "0";
  refused = openButtonSource(bad);
  check(!refused && refused.error().find("cannot request") != std::string::npos,
        "a line already in use is refused: " + refused.error());
  source.reset();
  const Result<std::unique_ptr<ButtonSource>> reopened = openButtonSource(bad);
  check(reopened.ok(), "closing the source frees its lines" + (reopened ? "" : ": " + reopened.error()));

  std::printf("%s\n", failures ? "FAILED" : "all gpio checks passed");
  return failures ? 1 : 0;
}
