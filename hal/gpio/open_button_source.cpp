#include "hal/gpio/open_button_source.h"

#include <sys/eventfd.h>
#include <unistd.h>

#include <set>

#include "generated/build_config.h"

#if DIMINISH_HAVE_GPIOD
#include "hal/gpio/gpiod/gpiod_button_source.h"
#endif

namespace diminish::hal {
namespace {

// No buttons configured: an fd that never becomes readable, so the daemon's loop needs no special case.
class NoButtons final : public ButtonSource {
 public:
  NoButtons() : fd_(eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK)) {}
  ~NoButtons() override {
    if (fd_ >= 0) close(fd_);
  }
  int fd() const override { return fd_; }
  Result<void> readEvents(std::vector<ButtonEvent>&) override { return {}; }
  Result<void> setIndicator(bool) override { return {}; }

 private:
  int fd_;
};

std::string checkLine(const GpioLineConfig& line, const std::string& what) {
  if (line.chip.empty()) return what + ": no chip given";
  if (line.line.empty()) return what + ": no line given (a line name or an offset)";
  static const std::set<std::string> biases = {"as-is", "disable", "pull-up", "pull-down"};
  if (!biases.count(line.bias)) return what + ": unknown bias '" + line.bias + "' (as-is, disable, pull-up, pull-down)";
  return {};
}

std::string checkConfig(const ButtonConfig& config) {
  std::set<std::string> names;
  for (const GpioLineConfig& button : config.buttons) {
    if (button.name.empty()) return "gpio: a button has no name";
    if (!names.insert(button.name).second) return "gpio: two buttons are named '" + button.name + "'";
    if (std::string e = checkLine(button, "gpio button '" + button.name + "'"); !e.empty()) return e;
  }
  if (config.led)
    if (std::string e = checkLine(*config.led, "gpio led"); !e.empty()) return e;
  if (config.debounce_ms < 0) return "gpio: debounce_ms must not be negative";
  if (config.long_press_ms <= config.debounce_ms) return "gpio: long_press_ms must be longer than debounce_ms";
  return {};
}

}  // namespace

Result<std::unique_ptr<ButtonSource>> openButtonSource(const ButtonConfig& config) {
  if (config.buttons.empty() && !config.led) return std::unique_ptr<ButtonSource>(std::make_unique<NoButtons>());
  if (std::string error = checkConfig(config); !error.empty()) return Failure{std::move(error)};
#if DIMINISH_HAVE_GPIOD
  return openGpiodButtonSource(config);
#else
  return Failure{
      "gpio: this build has no gpiod backend (DIMINISH_WITH_GPIOD=OFF; install libgpiod-dev and reconfigure)"};
#endif
}

}  // namespace diminish::hal
