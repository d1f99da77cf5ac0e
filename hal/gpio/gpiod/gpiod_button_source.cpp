// One epoll fd is what the daemon polls: it holds every button line's edge-event fd and a timerfd.
// Edges carry the kernel's CLOCK_MONOTONIC timestamps; the timer wakes the loop when a debounce
// settles or a hold reaches the long-press time (PressClassifier::nextDeadline), so a long press is
// reported while the button is still held. No thread, no polling.
#include "hal/gpio/gpiod/gpiod_button_source.h"

#include <fcntl.h>
#include <gpiod.h>
#include <poll.h>
#include <sys/epoll.h>
#include <sys/timerfd.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <map>
#include <optional>

#include "hal/common/errno_text.h"
#include "hal/common/monotonic_clock.h"
#include "hal/gpio/press_classifier.h"

namespace diminish::hal {
namespace {

constexpr const char* kConsumer = "diminish";

bool allDigits(const std::string& s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](unsigned char c) { return c >= '0' && c <= '9'; });
}

std::vector<std::string> chipPaths() {
  std::vector<std::string> paths;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator("/dev", ec))
    if (entry.path().filename().string().rfind("gpiochip", 0) == 0) paths.push_back(entry.path().string());
  std::sort(paths.begin(), paths.end());
  return paths;
}

std::string chipLabel(gpiod_chip* chip) {
#if DIMINISH_GPIOD_V2
  gpiod_chip_info* info = gpiod_chip_get_info(chip);
  if (!info) return {};
  std::string label = gpiod_chip_info_get_label(info);
  gpiod_chip_info_free(info);
  return label;
#else
  return gpiod_chip_label(chip);
#endif
}

unsigned chipLineCount(gpiod_chip* chip) {
#if DIMINISH_GPIOD_V2
  gpiod_chip_info* info = gpiod_chip_get_info(chip);
  if (!info) return 0;
  const unsigned n = gpiod_chip_info_get_num_lines(info);
  gpiod_chip_info_free(info);
  return n;
#else
  return gpiod_chip_num_lines(chip);
#endif
}

// "gpiochip0 [gpio-sim.0-node0], gpiochip1 [...]" or "none": for the missing-chip message.
std::string describeChips() {
  std::string all;
  for (const std::string& path : chipPaths()) {
    gpiod_chip* chip = gpiod_chip_open(path.c_str());
    all += (all.empty() ? "" : ", ") + std::filesystem::path(path).filename().string();
    if (chip) {
      all += " [" + chipLabel(chip) + "]";
      gpiod_chip_close(chip);
    }
  }
  return all.empty() ? "none" : all;
}

// A chip by path, name, number or label.
gpiod_chip* openChip(const std::string& name) {
#if DIMINISH_GPIOD_V2
  if (name.rfind('/', 0) == 0) return gpiod_chip_open(name.c_str());
  if (allDigits(name)) return gpiod_chip_open(("/dev/gpiochip" + name).c_str());
  if (std::filesystem::exists("/dev/" + name)) return gpiod_chip_open(("/dev/" + name).c_str());
  for (const std::string& path : chipPaths()) {
    gpiod_chip* chip = gpiod_chip_open(path.c_str());
    if (chip && chipLabel(chip) == name) return chip;
    if (chip) gpiod_chip_close(chip);
  }
  return nullptr;
#else
  return gpiod_chip_open_lookup(name.c_str());
#endif
}

// The offset of a line given as digits or by name; -1 with `why` when there is none.
int lineOffset(gpiod_chip* chip, const GpioLineConfig& line, std::string& why) {
  if (allDigits(line.line)) {
    const unsigned offset = unsigned(std::stoul(line.line));
    if (offset >= chipLineCount(chip)) {
      why = "offset " + line.line + " is past the chip's " + std::to_string(chipLineCount(chip)) + " lines";
      return -1;
    }
    return int(offset);
  }
#if DIMINISH_GPIOD_V2
  const int offset = gpiod_chip_get_line_offset_from_name(chip, line.line.c_str());
  if (offset < 0) why = "the chip has no line named '" + line.line + "'";
  return offset;
#else
  gpiod_line* found = gpiod_chip_find_line(chip, line.line.c_str());
  if (!found) {
    why = "the chip has no line named '" + line.line + "'";
    return -1;
  }
  return int(gpiod_line_offset(found));
#endif
}

// One requested line: a button input with edge events, or the LED output.
class RequestedLine {
 public:
  RequestedLine() = default;
  RequestedLine(const RequestedLine&) = delete;
  RequestedLine& operator=(const RequestedLine&) = delete;
  ~RequestedLine() {
#if DIMINISH_GPIOD_V2
    if (buffer_) gpiod_edge_event_buffer_free(buffer_);
    if (request_) gpiod_line_request_release(request_);
#else
    if (line_) gpiod_line_release(line_);
#endif
  }

  bool request(gpiod_chip* chip, int offset, const GpioLineConfig& config, bool output, std::string& why) {
    offset_ = offset;
#if DIMINISH_GPIOD_V2
    gpiod_line_settings* settings = gpiod_line_settings_new();
    gpiod_line_config* line_config = gpiod_line_config_new();
    gpiod_request_config* request_config = gpiod_request_config_new();
    if (settings && line_config && request_config) {
      gpiod_line_settings_set_active_low(settings, config.active_low);
      if (output) {
        gpiod_line_settings_set_direction(settings, GPIOD_LINE_DIRECTION_OUTPUT);
        gpiod_line_settings_set_output_value(settings, GPIOD_LINE_VALUE_INACTIVE);
      } else {
        gpiod_line_settings_set_direction(settings, GPIOD_LINE_DIRECTION_INPUT);
        gpiod_line_settings_set_edge_detection(settings, GPIOD_LINE_EDGE_BOTH);
        gpiod_line_settings_set_event_clock(settings, GPIOD_LINE_CLOCK_MONOTONIC);
        gpiod_line_bias bias = GPIOD_LINE_BIAS_AS_IS;
        if (config.bias == "disable") bias = GPIOD_LINE_BIAS_DISABLED;
        if (config.bias == "pull-up") bias = GPIOD_LINE_BIAS_PULL_UP;
        if (config.bias == "pull-down") bias = GPIOD_LINE_BIAS_PULL_DOWN;
        gpiod_line_settings_set_bias(settings, bias);
      }
      const unsigned int offsets[] = {unsigned(offset)};
      gpiod_line_config_add_line_settings(line_config, offsets, 1, settings);
      gpiod_request_config_set_consumer(request_config, kConsumer);
      request_ = gpiod_chip_request_lines(chip, request_config, line_config);
      if (!request_) why = "cannot request the line: " + errnoText();
    } else {
      why = "out of memory";
    }
    gpiod_request_config_free(request_config);
    gpiod_line_config_free(line_config);
    gpiod_line_settings_free(settings);
    if (!request_) return false;
    if (!output) {
      buffer_ = gpiod_edge_event_buffer_new(kBatch);
      fd_ = gpiod_line_request_get_fd(request_);
    }
    return true;
#else
    line_ = gpiod_chip_get_line(chip, unsigned(offset));
    if (!line_) {
      why = "cannot get the line: " + errnoText();
      return false;
    }
    int flags = config.active_low ? GPIOD_LINE_REQUEST_FLAG_ACTIVE_LOW : 0;
    if (!output) {
      if (config.bias == "disable") flags |= GPIOD_LINE_REQUEST_FLAG_BIAS_DISABLE;
      if (config.bias == "pull-up") flags |= GPIOD_LINE_REQUEST_FLAG_BIAS_PULL_UP;
      if (config.bias == "pull-down") flags |= GPIOD_LINE_REQUEST_FLAG_BIAS_PULL_DOWN;
    }
    const gpiod_line_request_config request_config{
        kConsumer, output ? GPIOD_LINE_REQUEST_DIRECTION_OUTPUT : GPIOD_LINE_REQUEST_EVENT_BOTH_EDGES, flags};
    if (gpiod_line_request(line_, &request_config, 0) < 0) {
      const std::string reason = errnoText();
      const char* consumer = gpiod_line_consumer(line_);
      why = "cannot request the line: " + reason +
            (consumer && *consumer ? std::string(" (used by '") + consumer + "')" : std::string());
      line_ = nullptr;
      return false;
    }
    if (!output) fd_ = gpiod_line_event_get_fd(line_);
    return true;
#endif
  }

  int fd() const { return fd_; }

  // The logical level (active = pressed / lit); nullopt on error.
  std::optional<bool> active() const {
#if DIMINISH_GPIOD_V2
    const gpiod_line_value v = gpiod_line_request_get_value(request_, unsigned(offset_));
    if (v == GPIOD_LINE_VALUE_ERROR) return std::nullopt;
    return v == GPIOD_LINE_VALUE_ACTIVE;
#else
    const int v = gpiod_line_get_value(line_);
    if (v < 0) return std::nullopt;
    return v == 1;
#endif
  }

  bool setActive(bool on) {
#if DIMINISH_GPIOD_V2
    return gpiod_line_request_set_value(request_, unsigned(offset_), on ? GPIOD_LINE_VALUE_ACTIVE : GPIOD_LINE_VALUE_INACTIVE) == 0;
#else
    return gpiod_line_set_value(line_, on ? 1 : 0) == 0;
#endif
  }

  // Calls `edge(active, timestamp_ns)` for every queued edge, without blocking. False on a read error.
  template <typename EdgeFn>
  bool drainEdges(EdgeFn&& edge) {
    for (;;) {
      pollfd p{fd_, POLLIN, 0};
      if (poll(&p, 1, 0) <= 0 || !(p.revents & POLLIN)) return true;
#if DIMINISH_GPIOD_V2
      const int n = gpiod_line_request_read_edge_events(request_, buffer_, kBatch);
      if (n < 0) return false;
      for (int i = 0; i < n; ++i) {
        gpiod_edge_event* event = gpiod_edge_event_buffer_get_event(buffer_, unsigned(i));
        edge(gpiod_edge_event_get_event_type(event) == GPIOD_EDGE_EVENT_RISING_EDGE,
             int64_t(gpiod_edge_event_get_timestamp_ns(event)));
      }
#else
      gpiod_line_event events[kBatch];
      const int n = gpiod_line_event_read_fd_multiple(fd_, events, kBatch);
      if (n < 0) return false;
      for (int i = 0; i < n; ++i)
        edge(events[i].event_type == GPIOD_LINE_EVENT_RISING_EDGE,
             int64_t(events[i].ts.tv_sec) * 1'000'000'000 + events[i].ts.tv_nsec);
#endif
    }
  }

 private:
  static constexpr unsigned kBatch = 16;
  int offset_ = -1;
  int fd_ = -1;
#if DIMINISH_GPIOD_V2
  gpiod_line_request* request_ = nullptr;
  gpiod_edge_event_buffer* buffer_ = nullptr;
#else
  gpiod_line* line_ = nullptr;  // owned by its chip
#endif
};

struct Button {
  Button(std::string n, PressClassifier c) : name(std::move(n)), classifier(c) {}
  std::string name;
  RequestedLine line;
  PressClassifier classifier;
};

class GpiodButtonSource final : public ButtonSource {
 public:
  GpiodButtonSource(const ButtonConfig& config) : config_(config) {}

  ~GpiodButtonSource() override {
    buttons_.clear();  // lines before their chips
    led_.reset();
    for (auto& [name, chip] : chips_) gpiod_chip_close(chip);
    if (timer_fd_ >= 0) close(timer_fd_);
    if (epoll_fd_ >= 0) close(epoll_fd_);
  }

  Result<void> open() {
    epoll_fd_ = epoll_create1(EPOLL_CLOEXEC);
    timer_fd_ = timerfd_create(CLOCK_MONOTONIC, TFD_NONBLOCK | TFD_CLOEXEC);
    if (epoll_fd_ < 0 || timer_fd_ < 0 || !watch(timer_fd_))
      return Failure{"gpio: cannot create the event fds: " + errnoText()};
    const int64_t debounce = int64_t(config_.debounce_ms) * 1'000'000;
    const int64_t long_press = int64_t(config_.long_press_ms) * 1'000'000;
    for (const GpioLineConfig& line : config_.buttons) {
      auto button = std::make_unique<Button>(line.name, PressClassifier(debounce, long_press));
      if (Result<void> requested = requestLine(line, false, button->line); !requested) return requested;
      const std::optional<bool> level = button->line.active();
      button->classifier = PressClassifier(debounce, long_press, level.value_or(false));
      if (!watch(button->line.fd()))
        return Failure{"gpio button '" + line.name + "': cannot watch its event fd: " + errnoText()};
      buttons_.push_back(std::move(button));
    }
    if (config_.led) {
      led_ = std::make_unique<RequestedLine>();
      if (Result<void> requested = requestLine(*config_.led, true, *led_); !requested) return requested;
    }
    return {};
  }

  int fd() const override { return epoll_fd_; }

  Result<void> readEvents(std::vector<ButtonEvent>& events) override {
    uint64_t expirations = 0;
    [[maybe_unused]] const ssize_t r = read(timer_fd_, &expirations, sizeof expirations);  // EAGAIN when not expired
    std::string error;  // the last button that failed; empty (nothing allocated) when all read
    for (auto& button : buttons_) {
      presses_.clear();
      if (!button->line.drainEdges([&](bool active, int64_t t) { button->classifier.edge(active, t, presses_); }))
        error = "gpio button '" + button->name + "': reading edge events failed: " + errnoText();
      const int64_t now = monotonicNowNs();
      // The v1 uAPI reads the level after the interrupt, so a fast bounce can report one level
      // twice and miss the other: reconcile with the level the line has now.
      if (const std::optional<bool> level = button->line.active(); level && *level != button->classifier.rawActive())
        button->classifier.edge(*level, now, presses_);
      button->classifier.advance(now, presses_);
      for (const ClassifiedPress& p : presses_) events.push_back({button->name, p.kind, p.pressed_at_ns, p.duration_ns});
    }
    armTimer();
    if (!error.empty()) return Failure{std::move(error)};
    return {};
  }

  Result<void> setIndicator(bool on) override {
    if (led_ && !led_->setActive(on)) return Failure{"gpio led: cannot set the line: " + errnoText()};
    return {};
  }

 private:
  bool watch(int fd) {
    epoll_event event{};
    event.events = EPOLLIN;
    event.data.fd = fd;
    return epoll_ctl(epoll_fd_, EPOLL_CTL_ADD, fd, &event) == 0;
  }

  Result<void> requestLine(const GpioLineConfig& line, bool output, RequestedLine& requested) {
    const std::string what = (output ? "gpio led" : "gpio button '" + line.name + "'") + " (chip '" + line.chip +
                             "', line '" + line.line + "'): ";
    gpiod_chip* chip = chips_.count(line.chip) ? chips_[line.chip] : openChip(line.chip);
    if (!chip) return Failure{what + "no such GPIO chip (chips here: " + describeChips() + ")"};
    chips_[line.chip] = chip;
    std::string why;
    const int offset = lineOffset(chip, line, why);
    if (offset < 0 || !requested.request(chip, offset, line, output, why)) return Failure{what + why};
    return {};
  }

  void armTimer() {
    std::optional<int64_t> deadline;
    for (const auto& button : buttons_)
      if (const auto d = button->classifier.nextDeadline()) deadline = deadline ? std::min(*deadline, *d) : *d;
    itimerspec spec{};
    if (deadline) {
      // An absolute time already past fires at once; zero would disarm, so never pass 0.
      const int64_t t = std::max<int64_t>(*deadline, 1);
      spec.it_value.tv_sec = t / 1'000'000'000;
      spec.it_value.tv_nsec = t % 1'000'000'000;
    }
    timerfd_settime(timer_fd_, TFD_TIMER_ABSTIME, &spec, nullptr);
  }

  ButtonConfig config_;
  int epoll_fd_ = -1, timer_fd_ = -1;
  std::map<std::string, gpiod_chip*> chips_;
  std::vector<std::unique_ptr<Button>> buttons_;
  std::unique_ptr<RequestedLine> led_;
  std::vector<ClassifiedPress> presses_;
};

}  // namespace

Result<std::unique_ptr<ButtonSource>> openGpiodButtonSource(const ButtonConfig& config) {
  auto source = std::make_unique<GpiodButtonSource>(config);
  if (Result<void> opened = source->open(); !opened) return Failure{opened.error()};
  return std::unique_ptr<ButtonSource>(std::move(source));
}

}  // namespace diminish::hal
