#include "hal/gpio/press_classifier.h"

#include <algorithm>

namespace diminish::hal {

PressClassifier::PressClassifier(int64_t debounce_ns, int64_t long_press_ns, bool initially_active)
    : debounce_ns_(std::max<int64_t>(0, debounce_ns)),
      long_press_ns_(std::max<int64_t>(1, long_press_ns)),
      raw_active_(initially_active),
      stable_active_(initially_active) {}

void PressClassifier::advance(int64_t now_ns, std::vector<ClassifiedPress>& out) {
  // Long press first: while a release is still settling the button was held at least until the
  // burst started, so a hold that long is already a long press whatever the bounce turns out to be.
  if (stable_active_ && !press_reported_) {
    const bool release_pending = settling_ && raw_active_ != stable_active_;
    const int64_t held_until = release_pending ? std::min(now_ns, burst_start_ns_) : now_ns;
    if (held_until - press_start_ns_ >= long_press_ns_) {
      out.push_back({PressKind::Long, press_start_ns_, held_until - press_start_ns_});
      press_reported_ = true;
    }
  }
  if (settling_ && now_ns - last_edge_ns_ >= debounce_ns_) {
    settling_ = false;
    if (raw_active_ != stable_active_) {
      stable_active_ = raw_active_;
      if (stable_active_) {
        press_start_ns_ = burst_start_ns_;
        press_reported_ = false;
        // A debounce longer than the long-press time (odd, but configurable) still reports.
        if (now_ns - press_start_ns_ >= long_press_ns_) advance(now_ns, out);
      } else if (!press_reported_) {
        const int64_t duration = burst_start_ns_ - press_start_ns_;
        out.push_back({duration >= long_press_ns_ ? PressKind::Long : PressKind::Short, press_start_ns_, duration});
        press_reported_ = true;
      }
    }
  }
}

void PressClassifier::edge(bool active, int64_t t_ns, std::vector<ClassifiedPress>& out) {
  advance(t_ns, out);
  if (active == raw_active_) return;
  raw_active_ = active;
  if (!settling_) {
    settling_ = true;
    burst_start_ns_ = t_ns;
  }
  last_edge_ns_ = t_ns;
  if (debounce_ns_ == 0) advance(t_ns, out);
}

std::optional<int64_t> PressClassifier::nextDeadline() const {
  std::optional<int64_t> deadline;
  const auto earliest = [&](int64_t t) { deadline = deadline ? std::min(*deadline, t) : t; };
  if (settling_) earliest(last_edge_ns_ + debounce_ns_);
  // While a release settles, the hold is over as far as the threshold goes: only the settling counts.
  const bool release_pending = settling_ && raw_active_ != stable_active_;
  if (stable_active_ && !press_reported_ && !release_pending) earliest(press_start_ns_ + long_press_ns_);
  return deadline;
}

}  // namespace diminish::hal
