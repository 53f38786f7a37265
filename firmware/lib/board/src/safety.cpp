#include "board/safety.h"

#include <cmath>

namespace board {

// Six guards a board, in the MK20's last bytes of RAM: no bigger than the
// guard with divisions was.
static_assert(sizeof(SmaGuard) <= 104U, "an SMA guard's RAM");
static_assert(sizeof(SmaLimitsUs) == 16U, "the converted limits' RAM");

const char* SafetyLimits::validate() const {
  if (!std::isfinite(sma_max_on_s) || sma_max_on_s <= 0.0f || sma_max_on_s > 10.0f) return "sma_max_on_s";
  if (!std::isfinite(sma_min_cooldown_s) || sma_min_cooldown_s < 1.0f || sma_min_cooldown_s > 600.0f)
    return "sma_min_cooldown_s";
  if (!std::isfinite(sma_duty_cap) || sma_duty_cap <= 0.0f || sma_duty_cap > 0.5f) return "sma_duty_cap";
  if (!std::isfinite(sma_duty_window_s) || sma_duty_window_s < 10.0f || sma_duty_window_s > 3600.0f)
    return "sma_duty_window_s";
  if (!std::isfinite(led_duty_cap_pct) || led_duty_cap_pct < 0.0f || led_duty_cap_pct > 100.0f)
    return "led_duty_cap_pct";
  return nullptr;
}

namespace {
// Truncates, as the guard always has: a limit never grows in the conversion.
uint64_t s_to_us(float s) { return static_cast<uint64_t>(s * 1.0e6f); }
// A validated limit in µs (at most 600 s): fits 32 bits.
uint32_t limit_us(float s) { return static_cast<uint32_t>(s_to_us(s)); }

// The float rule the duty cap was written as (window_on_s() >= budget).
bool at_duty_cap(uint64_t on_us, float budget_s) { return static_cast<float>(on_us) * 1.0e-6f >= budget_s; }
}  // namespace

SmaLimitsUs SmaLimitsUs::from(const SafetyLimits& lim) {
  SmaLimitsUs us;  // never on
  if (lim.validate() != nullptr) return us;
  us.max_on_us = limit_us(lim.sma_max_on_s);
  us.cooldown_us = limit_us(lim.sma_min_cooldown_s);
  us.bucket_us = static_cast<uint32_t>(s_to_us(lim.sma_duty_window_s) / SmaGuard::kBuckets);  // 625 000 .. 225 000 000
  // at_duty_cap is monotonic in the on-time (an integer's float never falls
  // as the integer grows; a positive factor keeps the order), so the rule is
  // one threshold: the smallest on-time where it holds, found by bisection.
  // Valid limits: budget <= 0.5 x 3600 s, so 2^32 - 1 µs (4 295 s) is past it.
  const float budget_s = lim.sma_duty_cap * lim.sma_duty_window_s;
  uint32_t below = 0U;       // budget > 0: not at the cap with no on-time
  uint32_t at = UINT32_MAX;  // at the cap
  while (at - below > 1U) {
    const uint32_t mid = below + (at - below) / 2U;
    if (at_duty_cap(mid, budget_s))
      at = mid;
    else
      below = mid;
  }
  us.duty_budget_us = at;
  return us;
}

uint64_t SmaGuard::window_on_us() const {
  uint64_t sum = 0U;
  for (uint32_t on_us : bucket_on_us_) sum += on_us;
  return sum;
}

void SmaGuard::next_bucket() {
  newest_ = static_cast<uint8_t>((newest_ + 1U) & (kBuckets - 1U));
  bucket_on_us_[newest_] = 0U;  // the oldest bucket leaves the window
  newest_end_us_ += bucket_us_;
}

void SmaGuard::account(uint64_t now_us, const SmaLimitsUs& lim) {
  const uint32_t width = lim.bucket_us > 0U ? lim.bucket_us : 1U;
  if (bucket_us_ == 0U) {  // the first update
    last_us_ = now_us;
    bucket_us_ = width;
    newest_end_us_ = (now_us / width + 1U) * width;  // once: buckets on multiples of the width
    // Unknown history (a reset): as if the wire had just been switched off.
    ever_off_ = true;
    off_since_us_ = now_us;
    return;
  }
  if (width != bucket_us_) {
    // Another duty window: every on-time counted so far stays counted; the
    // buckets age at the new width from the one holding last_us_.
    bucket_us_ = width;
    newest_end_us_ = (last_us_ / width + 1U) * width;
  }
  if (now_us <= last_us_) return;  // time never runs backwards here
  if (now_us <= newest_end_us_) {
    // Inside the newest bucket: most ticks (a bucket is at least 0.625 s).
    if (on_) bucket_on_us_[newest_] += static_cast<uint32_t>(now_us - last_us_);
    last_us_ = now_us;
    return;
  }
  uint64_t t = last_us_;
  if (now_us - newest_end_us_ >= uint64_t{kBuckets} * width) {  // now_us > newest_end_us_ here
    // A gap of a whole window or more (a stalled clock, a long pause): all
    // kBuckets buckets are rewritten below, so start where the last
    // kBuckets of them begin (the one division, only on such a gap).
    const uint64_t skipped = (now_us - newest_end_us_) / width - (kBuckets - 1U);
    newest_end_us_ += skipped * width;
    t = newest_end_us_;
  }
  // Distribute [t, now_us) over the buckets it spans (at most kBuckets + 1;
  // a 10 ms tick across a boundary: two). Invariant: t <= newest_end_us_.
  while (t < now_us) {
    if (t >= newest_end_us_) next_bucket();
    const uint64_t seg_end = now_us < newest_end_us_ ? now_us : newest_end_us_;
    if (on_) bucket_on_us_[newest_] += static_cast<uint32_t>(seg_end - t);  // <= one bucket
    t = seg_end;
  }
  last_us_ = now_us;
}

bool SmaGuard::update(bool requested, uint64_t now_us, const SmaLimitsUs& lim, SafetyCounters* c) {
  account(now_us, lim);
  if (!requested) {
    blocked_ = false;
    if (on_) {
      on_ = false;
      ever_off_ = true;
      off_since_us_ = now_us;
    }
    return false;
  }
  if (blocked_) return false;  // this request was already refused or cut once
  if (on_) {
    // A time before the activation (a clock that ran backwards) counts as too long.
    const bool too_long = now_us < on_since_us_ || now_us - on_since_us_ >= lim.max_on_us;
    const bool over_duty = window_on_us() >= lim.duty_budget_us;
    if (too_long || over_duty) {
      if (c != nullptr) {
        if (too_long)
          ++c->sma_on_time_clips;
        else
          ++c->sma_duty_clips;
      }
      on_ = false;
      ever_off_ = true;
      off_since_us_ = now_us;
      blocked_ = true;
    }
    return on_;
  }
  // Off and asked to switch on. A time before the switch-off (a clock that
  // ran backwards) counts as still cooling: the off time is unknown.
  if (ever_off_ && (now_us < off_since_us_ || now_us - off_since_us_ < lim.cooldown_us)) {
    if (c != nullptr) ++c->sma_cooldown_clips;
    blocked_ = true;
    return false;
  }
  if (window_on_us() >= lim.duty_budget_us) {
    if (c != nullptr) ++c->sma_duty_clips;
    blocked_ = true;
    return false;
  }
  on_ = true;
  on_since_us_ = now_us;
  return true;
}

float limit_led(float requested_pct, const SafetyLimits& lim, SafetyCounters* c) {
  if (!std::isfinite(requested_pct) || requested_pct < 0.0f) return 0.0f;
  if (requested_pct > lim.led_duty_cap_pct) {
    if (c != nullptr) ++c->led_clips;
    return lim.led_duty_cap_pct;
  }
  return requested_pct;
}

}  // namespace board
