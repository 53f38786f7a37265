// Idle mode (paper §III-B.4): when the windowed best action value stays low
// the engine rests, choosing the least-power action most of the time; it
// wakes when that value, or its rise over one window, exceeds a threshold,
// and then stays awake for a minimum number of steps.
#pragma once
#include <cstdint>

#include "cbla/limits.h"
#include "cbla/params.h"

namespace cbla {

enum class IdleEvent : uint8_t { kNone = 0, kEntered = 1, kExited = 2 };

class IdleMode {
 public:
  void reset(uint32_t step);
  // Feeds the best action value of step `step`; returns what changed.
  IdleEvent update(const EngineParams& p, float best_value, uint32_t step);
  bool idle() const { return idle_; }
  float windowed_value() const { return windowed_; }
  float windowed_change() const { return change_; }

 private:
  float mean_of_window(uint16_t window, uint16_t offset) const;

  float history_[2U * kMaxIdleWindow] = {};
  uint16_t count_ = 0;
  uint16_t head_ = 0;
  bool idle_ = false;
  uint32_t active_since_ = 0;
  float windowed_ = 0.0f;
  float change_ = 0.0f;
};

}  // namespace cbla
