#include "cbla/idle_mode.h"

#include "cbla/exact_divide.h"

namespace cbla {

namespace {
constexpr uint16_t kHistory = 2U * kMaxIdleWindow;
}

void IdleMode::reset(uint32_t step) {
  *this = IdleMode{};
  active_since_ = step;
}

float IdleMode::mean_of_window(uint16_t window, uint16_t offset) const {
  // Newest first, as the history was written: the same additions in the
  // same order whatever the ring's position (the float sum is order
  // dependent), stepping back without a division per entry.
  float sum = 0.0f;
  uint16_t idx = static_cast<uint16_t>((head_ + kHistory * 2U - offset) % kHistory);
  for (uint16_t k = 0; k < window; ++k) {
    idx = idx == 0U ? static_cast<uint16_t>(kHistory - 1U) : static_cast<uint16_t>(idx - 1U);
    sum += history_[idx];
  }
  return exact_divide(sum, static_cast<float>(window));
}

IdleEvent IdleMode::update(const EngineParams& p, float best_value, uint32_t step) {
  const uint16_t window = p.idle_window < 1U ? 1U : (p.idle_window > kMaxIdleWindow ? kMaxIdleWindow : p.idle_window);
  history_[head_] = best_value;
  head_ = static_cast<uint16_t>((head_ + 1U) % kHistory);
  if (count_ < kHistory) ++count_;

  if (!p.idle_enabled) {
    const bool was_idle = idle_;
    idle_ = false;
    return was_idle ? IdleEvent::kExited : IdleEvent::kNone;
  }
  if (count_ < window) return IdleEvent::kNone;
  windowed_ = mean_of_window(window, 0);
  change_ = count_ >= 2U * window ? windowed_ - mean_of_window(window, window) : 0.0f;

  if (idle_) {
    // A change of the windowed value in either direction wakes the engine
    // (the 2015 code compared |Δ|): a person stepping in first makes the
    // predictions worse, a drop that can come a period before the rise.
    const float magnitude = change_ < 0.0f ? -change_ : change_;
    if (windowed_ > p.idle_exit_threshold || magnitude > p.idle_exit_change_threshold) {
      idle_ = false;
      active_since_ = step;
      return IdleEvent::kExited;
    }
  } else if (step - active_since_ >= p.idle_min_active_steps && windowed_ < p.idle_enter_threshold) {
    idle_ = true;
    return IdleEvent::kEntered;
  }
  return IdleEvent::kNone;
}

}  // namespace cbla
