// Buttons and LED on GPIO character devices through libgpiod (the 1.6 API, or v2 when the build
// found libgpiod >= 2: DIMINISH_GPIOD_V2). Only open_button_source.cpp calls this.
#pragma once

#include <memory>
#include <string>

#include "hal/gpio/open_button_source.h"

namespace diminish::hal {

// `config` is already validated (names, bias, times). A failure names the line and what is wrong
// (no such chip, with the chips there are; no such line; line busy).
Result<std::unique_ptr<ButtonSource>> openGpiodButtonSource(const ButtonConfig& config);

}  // namespace diminish::hal
