#include "board/safety.h"

#include <cmath>

namespace board {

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
uint64_t s_to_us(float s) { return static_cast<uint64_t>(s * 1.0e6f); }
uint64_t bucket_us(const SafetyLimits& lim) { return s_to_us(lim.sma_duty_window_s) / SmaGuard::kBuckets; }
}  // namespace

void SmaGuard::account(uint64_t now_us, const SafetyLimits& lim) {
  const uint64_t width = bucket_us(lim);
  if (!started_) {
    started_ = true;
    last_us_ = now_us;
    bucket_index_ = now_us / width;
    // Unknown history (a reset): as if the wire had just been switched off.
    ever_off_ = true;
    off_since_us_ = now_us;
    return;
  }
  if (now_us < last_us_) now_us = last_us_;  // time never runs backwards here
  // Distribute [last_us_, now_us) over the buckets it spans.
  uint64_t t = last_us_;
  while (t < now_us) {
    const uint64_t b = t / width;
    if (b > bucket_index_) {
      // Clear the buckets that fall out of the window (at most all of them).
      const uint64_t gap = b - bucket_index_;
      for (uint64_t k = 1U; k <= gap && k <= kBuckets; ++k) {
        bucket_on_us_[(bucket_index_ + k) % kBuckets] = 0U;
      }
      bucket_index_ = b;
    }
    const uint64_t end_of_bucket = (b + 1U) * width;
    const uint64_t seg_end = now_us < end_of_bucket ? now_us : end_of_bucket;
    if (on_) bucket_on_us_[b % kBuckets] += static_cast<uint32_t>(seg_end - t);
    t = seg_end;
  }
  last_us_ = now_us;
}

float SmaGuard::window_on_s() const {
  uint64_t sum = 0U;
  for (uint8_t i = 0U; i < kBuckets; ++i) sum += bucket_on_us_[i];
  return static_cast<float>(sum) * 1.0e-6f;
}

bool SmaGuard::update(bool requested, uint64_t now_us, const SafetyLimits& lim, SafetyCounters* c) {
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
  const float duty_budget_s = lim.sma_duty_cap * lim.sma_duty_window_s;
  if (on_) {
    const bool too_long = now_us - on_since_us_ >= s_to_us(lim.sma_max_on_s);
    const bool over_duty = window_on_s() >= duty_budget_s;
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
  // Off and asked to switch on.
  if (ever_off_ && now_us - off_since_us_ < s_to_us(lim.sma_min_cooldown_s)) {
    if (c != nullptr) ++c->sma_cooldown_clips;
    blocked_ = true;
    return false;
  }
  if (window_on_s() >= duty_budget_s) {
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
