// Debounce and short/long classification of one button, from its edges and the passing of time.
// Pure logic (no device, no clock): the gpiod backend feeds it kernel edge timestamps and wakes it
// at nextDeadline() with a timerfd; the unit tests feed it scripted edges.
//
// Debounce: a change of level counts once the line has stayed at the new level for `debounce`
// after its last edge; a glitch shorter than that is dropped. The change is dated by the first edge
// of the burst (the kernel's timestamp of the real press), so bouncing does not shorten a press.
// Long press: reported as soon as the (debounced) hold reaches `long_press`, not at release; the
// release of a long press then reports nothing more. A press shorter than that is reported as
// Short at its release.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include "hal/gpio/button_source.h"

namespace diminish::hal {

struct ClassifiedPress {
  PressKind kind = PressKind::Short;
  int64_t pressed_at_ns = 0;
  int64_t duration_ns = 0;
};

class PressClassifier {
 public:
  // `initially_active`: the line's level when watching starts. A button already held then is
  // ignored until it is released (no press is invented for a hold whose start nobody saw).
  PressClassifier(int64_t debounce_ns, int64_t long_press_ns, bool initially_active = false);

  // One edge: the line became active (pressed) or inactive at `t_ns`. Edges must come in time
  // order; a repeated level (a missed edge in between) is ignored. Appends any press that the
  // passing of time up to `t_ns` completed.
  void edge(bool active, int64_t t_ns, std::vector<ClassifiedPress>& out);
  // Time has reached `now_ns` with no edge since the last call: settles the debounce and reports
  // a long press whose hold reached its threshold.
  void advance(int64_t now_ns, std::vector<ClassifiedPress>& out);
  // When advance() next has something to do; nullopt when only an edge can change anything.
  std::optional<int64_t> nextDeadline() const;

  bool pressed() const { return stable_active_; }  // the debounced level
  bool rawActive() const { return raw_active_; }   // the level the last edge left

 private:
  int64_t debounce_ns_, long_press_ns_;
  bool raw_active_, stable_active_;
  bool settling_ = false;        // an edge came less than `debounce` ago
  int64_t burst_start_ns_ = 0;   // first edge since the level was last settled
  int64_t last_edge_ns_ = 0;
  int64_t press_start_ns_ = 0;
  bool press_reported_ = true;   // long already reported, or a hold nobody saw start
};

}  // namespace diminish::hal
