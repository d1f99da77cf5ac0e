// Buttons and the LED from configuration: lines named by chip + line name (or offset).
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "hal/gpio/button_source.h"

namespace diminish::hal {

struct GpioLineConfig {
  std::string name;          // the button's name in events ("a", "b"); the LED's is "led"
  std::string chip;          // "gpiochip0", "/dev/gpiochip0", or a chip label ("gpio-sim.0-node0")
  std::string line;          // a line name, or its offset as digits
  bool active_low = true;    // pressed (or LED lit) when the line reads low
  std::string bias = "pull-up";  // as-is, disable, pull-up, pull-down
};

struct ButtonConfig {
  std::vector<GpioLineConfig> buttons;
  std::optional<GpioLineConfig> led;
  int debounce_ms = 30;
  int long_press_ms = 1000;
};

// A failure when a chip or line cannot be found or requested, or when the build has no gpiod
// backend and `config.buttons` is not empty. An empty config gives a source with no buttons (its
// fd never becomes readable).
Result<std::unique_ptr<ButtonSource>> openButtonSource(const ButtonConfig& config);

}  // namespace diminish::hal
