// Buttons and the LED: GPIO presses (hal/gpio) become their configured actions, which run the same
// handlers as the socket's commands; the LED shows the state.
#include <sys/epoll.h>

#include "daemon/daemon.h"
#include "hal/gpio/open_button_source.h"

namespace diminish::daemon {

using nlohmann::json;

void Daemon::runAction(ButtonAction action) {
  const std::string name = toString(action);
  const Reply logged{[name](json) { logLine("button: " + name + " done"); },
                     [name](const std::string& e) { logLine("button: " + name + ": " + e); }};
  switch (action) {
    case ButtonAction::CaptureToggle:
      if (mode_ == Mode::Capturing) return stopCapture(logged);
      return startCapture(logged);
    case ButtonAction::CaptureCancel: return cancelCapture(logged);
    case ButtonAction::DiminishToggle: return setDiminish(mode_ != Mode::Diminishing, logged);
    case ButtonAction::RoiCentre: {
      const auto k = engine_->camera();
      if (!k) return logged.error("no calibration");
      return placeRoi({float(k->width / 2.0), float(k->height / 2.0)}, settings_.daemon.roi_radius_px,
                      settings_.daemon.roi_height_px, false, logged);
    }
    case ButtonAction::RoiClear: return setRois({});
    case ButtonAction::Snapshot: return snapshot("", logged);
    case ButtonAction::CalibrateToggle:
      try {
        if (mode_ == Mode::Calibrating) calibrate({{"action", "stop"}}, logged);
        else calibrate({{"action", "start"}, {"pattern", settings_.daemon.calibration_pattern}}, logged);
      } catch (const std::exception& e) {
        logged.error(e.what());
      }
      return;
    case ButtonAction::None: return;
  }
}

void Daemon::openButtons() {
  const DaemonConfig& c = settings_.daemon;
  if (c.button_a.empty() && c.button_b.empty() && c.led.empty()) return;
  hal::ButtonConfig config;
  for (const auto& [name, line] : {std::pair{"a", c.button_a}, std::pair{"b", c.button_b}})
    if (!line.empty()) config.buttons.push_back({name, c.button_chip, line});
  if (!c.led.empty()) config.led = hal::GpioLineConfig{"led", c.button_chip, c.led, false, "as-is"};
  config.debounce_ms = c.debounce_ms;
  config.long_press_ms = c.long_press_ms;
  Result<std::unique_ptr<hal::ButtonSource>> opened = hal::openButtonSource(config);
  if (!opened) {
    logLine("buttons: " + opened.error() + " (buttons off)");
    return;
  }
  buttons_ = std::move(*opened);
  loop_.add(buttons_->fd(), EPOLLIN, [this](uint32_t) { onButtons(); });
  logLine("buttons: a=" + c.button_a + " b=" + c.button_b + (c.led.empty() ? "" : " led=" + c.led));
}

void Daemon::onButtons() {
  std::vector<hal::ButtonEvent> events;
  if (const Result<void> read = buttons_->readEvents(events); !read) logLine("buttons: " + read.error());
  for (const auto& e : events) {
    if (e.kind != hal::PressKind::Long) {
      pressButton(e.button, false);
      continue;
    }
    if (pending_long_ && pending_long_->button != e.button) {  // the other one is held too
      pending_long_.reset();
      pressButton("ab", true);
      continue;
    }
    runPendingLongPress();
    pending_long_ = PendingLongPress{e.button, std::chrono::steady_clock::now()};
  }
}

// A lone long press runs its own action once the window for the other button has passed.
void Daemon::runPendingLongPress() {
  if (!pending_long_) return;
  const std::string button = pending_long_->button;
  pending_long_.reset();
  pressButton(button, true);
}

ButtonAction Daemon::pressButton(const std::string& button, bool long_press) {
  const DaemonConfig& c = settings_.daemon;
  const ButtonAction action = button == "a"    ? (long_press ? c.a_long : c.a_short)
                              : button == "b"  ? (long_press ? c.b_long : c.b_short)
                              : button == "ab" ? c.ab_long
                                               : ButtonAction::None;
  logLine("button " + button + (long_press ? " long" : " short") + ": " + toString(action));
  event({{"type", "button"}, {"button", button}, {"press", long_press ? "long" : "short"}, {"action", toString(action)}});
  runAction(action);
  return action;
}

void Daemon::tick() {
  last_tick_ = std::chrono::steady_clock::now();
  ++ticks_;
  // The frame rate over the last two seconds or so (status, /metrics).
  if (engine_) {
    const double since = std::chrono::duration<double>(last_tick_ - rate_since_).count();
    if (rate_since_ == std::chrono::steady_clock::time_point{} || since >= 2.0) {
      const uint64_t frames = engine_->framesProcessed();
      if (rate_since_ != std::chrono::steady_clock::time_point{}) frame_rate_ = double(frames - rate_frames_) / since;
      rate_since_ = last_tick_;
      rate_frames_ = frames;
    }
  }
  if (pending_long_ && last_tick_ - pending_long_->at >= std::chrono::milliseconds(400)) runPendingLongPress();
  // The LED: steady while capturing, blinking while diminishing, off otherwise.
  bool led = mode_ == Mode::Capturing || mode_ == Mode::Building || (mode_ == Mode::Diminishing && ticks_ % 2 == 0);
  if (buttons_ && led != led_on_) buttons_->setIndicator(led);
  led_on_ = led;
}

}  // namespace diminish::daemon
