// board::SmaGuard's integer accounting against the straightforward one it
// replaced: float seconds converted at every tick, the absolute time divided
// by the bucket width, the on-time summed over the buckets. Both decide every
// tick of long random schedules; they must agree on every decision, every
// counter and the on-time in the window, to the microsecond.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <random>

#include "board/safety.h"

namespace {

// The guard as it was (64-bit divisions and float conversions per tick).
class ReferenceGuard {
 public:
  static constexpr uint8_t kBuckets = board::SmaGuard::kBuckets;

  bool update(bool requested, uint64_t now_us, const board::SafetyLimits& lim, board::SafetyCounters* c) {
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
    if (blocked_) return false;
    const float duty_budget_s = lim.sma_duty_cap * lim.sma_duty_window_s;
    if (on_) {
      const bool too_long = now_us - on_since_us_ >= s_to_us(lim.sma_max_on_s);
      const bool over_duty = window_on_s() >= duty_budget_s;
      if (too_long || over_duty) {
        if (too_long)
          ++c->sma_on_time_clips;
        else
          ++c->sma_duty_clips;
        on_ = false;
        ever_off_ = true;
        off_since_us_ = now_us;
        blocked_ = true;
      }
      return on_;
    }
    if (ever_off_ && (now_us < off_since_us_ || now_us - off_since_us_ < s_to_us(lim.sma_min_cooldown_s))) {
      ++c->sma_cooldown_clips;
      blocked_ = true;
      return false;
    }
    if (window_on_s() >= duty_budget_s) {
      ++c->sma_duty_clips;
      blocked_ = true;
      return false;
    }
    on_ = true;
    on_since_us_ = now_us;
    return true;
  }

  bool on() const { return on_; }
  float window_on_s() const {
    uint64_t sum = 0U;
    for (uint32_t b : bucket_on_us_) sum += b;
    return static_cast<float>(sum) * 1.0e-6f;
  }

 private:
  static uint64_t s_to_us(float s) { return static_cast<uint64_t>(s * 1.0e6f); }

  void account(uint64_t now_us, const board::SafetyLimits& lim) {
    const uint64_t width = s_to_us(lim.sma_duty_window_s) / kBuckets;
    if (!started_) {
      started_ = true;
      last_us_ = now_us;
      bucket_index_ = now_us / width;
      ever_off_ = true;
      off_since_us_ = now_us;
      return;
    }
    if (now_us < last_us_) now_us = last_us_;
    uint64_t t = last_us_;
    while (t < now_us) {
      const uint64_t b = t / width;
      if (b > bucket_index_) {
        const uint64_t gap = b - bucket_index_;
        for (uint64_t k = 1U; k <= gap && k <= kBuckets; ++k) bucket_on_us_[(bucket_index_ + k) % kBuckets] = 0U;
        bucket_index_ = b;
      }
      const uint64_t end_of_bucket = (b + 1U) * width;
      const uint64_t seg_end = now_us < end_of_bucket ? now_us : end_of_bucket;
      if (on_) bucket_on_us_[b % kBuckets] += static_cast<uint32_t>(seg_end - t);
      t = seg_end;
    }
    last_us_ = now_us;
  }

  bool on_ = false, ever_off_ = false, blocked_ = false, started_ = false;
  uint64_t on_since_us_ = 0U, off_since_us_ = 0U, last_us_ = 0U, bucket_index_ = 0U;
  uint32_t bucket_on_us_[kBuckets] = {};
};

board::SafetyLimits limits(float max_on_s, float cooldown_s, float cap, float window_s) {
  board::SafetyLimits lim;
  lim.sma_max_on_s = max_on_s;
  lim.sma_min_cooldown_s = cooldown_s;
  lim.sma_duty_cap = cap;
  lim.sma_duty_window_s = window_s;
  return lim;
}

struct ScheduleStats {
  uint64_t updates = 0U, backwards = 0U, longer_than_window = 0U, on_updates = 0U;
};

// Drives a new guard and the reference with the same random schedule; returns
// false at the first disagreement (reported with its update number).
bool same_decisions(const board::SafetyLimits& lim, uint64_t seed, uint64_t updates, ScheduleStats* stats,
                    board::SafetyCounters* counters) {
  std::mt19937_64 rng(seed);
  const uint64_t window_us = static_cast<uint64_t>(lim.sma_duty_window_s * 1.0e6f);
  const uint64_t cooldown_us = static_cast<uint64_t>(lim.sma_min_cooldown_s * 1.0e6f);
  // Boots at any time: the buckets sit on multiples of their width, not of the boot.
  uint64_t now = 1000000000U + rng() % (uint64_t{1} << 40U);
  bool want = false;
  board::SmaGuard guard;
  ReferenceGuard ref;
  board::SafetyCounters ref_counters;
  const board::SmaLimitsUs lim_us = board::SmaLimitsUs::from(lim);
  for (uint64_t i = 0U; i < updates; ++i) {
    const uint32_t pick = static_cast<uint32_t>(rng() % 1000U);
    if (pick < 820U) {
      now += 10000U;  // the board tick
    } else if (pick < 900U) {
      now += rng() % 3000000U;  // a late tick, up to 3 s
    } else if (pick < 940U) {
      now += rng() % (cooldown_us + 1000000U);  // around a cool-down
    } else if (pick < 960U) {
      const uint64_t gap = window_us + rng() % (3U * window_us);  // longer than the whole window
      now += gap;
      ++stats->longer_than_window;
    } else if (pick < 975U) {
      now += window_us / 16U - now % (window_us / 16U);  // onto a bucket boundary
    } else if (pick < 985U) {
      // an update at the same microsecond
    } else {
      now -= rng() % 5000000U;  // the clock runs backwards, up to 5 s
      ++stats->backwards;
    }
    if (rng() % 100U < 4U) want = !want;  // requests of a few ticks to many seconds
    const bool got = guard.update(want, now, lim_us, counters);
    const bool expected = ref.update(want, now, lim, &ref_counters);
    ++stats->updates;
    if (got) ++stats->on_updates;
    const bool same = got == expected && guard.on() == ref.on() && guard.window_on_s() == ref.window_on_s() &&
                      counters->sma_on_time_clips == ref_counters.sma_on_time_clips &&
                      counters->sma_cooldown_clips == ref_counters.sma_cooldown_clips &&
                      counters->sma_duty_clips == ref_counters.sma_duty_clips;
    if (!same) {
      ADD_FAILURE() << "update " << i << " at " << now << " us, asked " << want << ": guard " << got << " ("
                    << guard.window_on_s() << " s in the window), reference " << expected << " (" << ref.window_on_s()
                    << " s)";
      return false;
    }
  }
  return true;
}

TEST(SmaGuard, IntegerAccountingDecidesAsTheFloatReferenceOverLongRandomSchedules) {
  const board::SafetyLimits sets[] = {
      board::SafetyLimits{},                  // the defaults: 4 s on, 8 s off, 40 % of 60 s
      limits(4.0f, 1.0f, 0.2f, 60.0f),        // the duty cap bites first
      limits(2.7f, 1.3f, 0.33f, 37.3f),       // widths and budgets that are not round
      limits(0.35f, 1.0f, 0.05f, 10.0f),      // the narrowest window, 0.625 s buckets
      limits(10.0f, 600.0f, 0.5f, 3600.0f),   // the widest limits
      limits(9.99f, 1.01f, 0.4999f, 999.9f),  // near the validated bounds
  };
  uint64_t seed = 1U;
  uint32_t duty_clips = 0U;
  for (const board::SafetyLimits& lim : sets) {
    ASSERT_EQ(lim.validate(), nullptr);
    ScheduleStats stats;
    board::SafetyCounters c;
    ASSERT_TRUE(same_decisions(lim, seed++, 300000U, &stats, &c)) << "window " << lim.sma_duty_window_s << " s";
    // The schedule reached every rule, or agreeing would prove little.
    EXPECT_GT(stats.on_updates, 1000U);
    EXPECT_GT(c.sma_on_time_clips, 0U);
    EXPECT_GT(c.sma_cooldown_clips, 0U);
    EXPECT_GT(stats.backwards, 100U);
    EXPECT_GT(stats.longer_than_window, 100U);
    duty_clips += c.sma_duty_clips;
  }
  EXPECT_GT(duty_clips, 0U);
}

// The integer budget is exactly where the float rule starts to hold: one
// microsecond less is under the cap, the budget itself is at it.
TEST(SmaGuard, TheDutyBudgetIsTheFloatRulesThreshold) {
  std::mt19937_64 rng(7U);
  std::uniform_real_distribution<float> cap(0.001f, 0.5f), window(10.0f, 3600.0f);
  for (int i = 0; i < 20000; ++i) {
    const board::SafetyLimits lim = limits(4.0f, 8.0f, cap(rng), window(rng));
    ASSERT_EQ(lim.validate(), nullptr);
    const board::SmaLimitsUs us = board::SmaLimitsUs::from(lim);
    const float budget_s = lim.sma_duty_cap * lim.sma_duty_window_s;
    ASSERT_GT(us.duty_budget_us, 0U);
    EXPECT_TRUE(static_cast<float>(us.duty_budget_us) * 1.0e-6f >= budget_s) << lim.sma_duty_cap;
    EXPECT_FALSE(static_cast<float>(us.duty_budget_us - 1U) * 1.0e-6f >= budget_s) << lim.sma_duty_cap;
    EXPECT_EQ(us.bucket_us, static_cast<uint64_t>(lim.sma_duty_window_s * 1.0e6f) / 16U);
    EXPECT_EQ(us.max_on_us, static_cast<uint64_t>(lim.sma_max_on_s * 1.0e6f));
  }
}

// A clock that runs backwards while the wire is on cuts it (as before): the
// activation's length is unknown.
TEST(SmaGuard, AClockThatRunsBackwardsWhileOnCutsTheActivation) {
  const board::SafetyLimits lim;
  board::SafetyCounters c;
  board::SmaGuard g;
  EXPECT_FALSE(g.update(false, 0, lim, &c));
  EXPECT_TRUE(g.update(true, 8000000, lim, &c));
  EXPECT_TRUE(g.update(true, 9000000, lim, &c));
  EXPECT_FALSE(g.update(true, 7000000, lim, &c));
  EXPECT_EQ(c.sma_on_time_clips, 1U);
}

// A clock that runs backwards after a switch-off keeps the wire cooling:
// the time it has been off is unknown, so the cool-down starts again from the
// switch-off's time once the clock passes it. (Unsigned subtraction once let
// it wrap to a huge off time and pass.)
TEST(SmaGuard, AClockThatRunsBackwardsAfterASwitchOffKeepsTheWireCooling) {
  const board::SafetyLimits lim;  // 8 s cool-down
  board::SafetyCounters c;
  board::SmaGuard g;
  EXPECT_FALSE(g.update(false, 0, lim, &c));
  EXPECT_TRUE(g.update(true, 8000000, lim, &c));
  EXPECT_FALSE(g.update(false, 9000000, lim, &c));  // switched off at 9 s
  EXPECT_FALSE(g.update(true, 7000000, lim, &c));   // the clock ran back 2 s
  EXPECT_EQ(c.sma_cooldown_clips, 1U);
  EXPECT_FALSE(g.update(false, 7000000, lim, &c));
  EXPECT_FALSE(g.update(true, 16999999, lim, &c));  // 8 s after the switch-off, less 1 µs
  EXPECT_FALSE(g.update(false, 16999999, lim, &c));
  EXPECT_TRUE(g.update(true, 17000000, lim, &c));
}

// A new duty window keeps every on-time counted so far: changing the limits
// never forgets what the wire has just done.
TEST(SmaGuard, ANewDutyWindowKeepsTheCountedOnTime) {
  board::SafetyLimits lim = limits(4.0f, 1.0f, 0.2f, 60.0f);
  board::SafetyCounters c;
  board::SmaGuard g;
  uint64_t t = 5000000;
  EXPECT_FALSE(g.update(false, t, lim, &c));
  t += 1000000;
  for (uint64_t end = t + 3000000; t < end; t += 10000) ASSERT_TRUE(g.update(true, t, lim, &c));
  EXPECT_FALSE(g.update(false, t, lim, &c));
  const float on_s = g.window_on_s();
  EXPECT_NEAR(on_s, 3.0f, 0.011f);
  lim.sma_duty_window_s = 15.0f;  // 0.2 x 15 s = 3 s: the wire is at the new cap
  lim.sma_duty_cap = 0.19f;
  ASSERT_EQ(lim.validate(), nullptr);
  t += 1000000;
  EXPECT_FALSE(g.update(true, t, lim, &c)) << "2.85 s of duty in 15 s: 3 s already done";
  EXPECT_EQ(g.window_on_s(), on_s);
  EXPECT_EQ(c.sma_duty_clips, 1U);
  // The counted on-time leaves the window bucket by bucket at the new width.
  EXPECT_FALSE(g.update(false, t, lim, &c));
  t += 16U * 937500U;
  EXPECT_FALSE(g.update(false, t, lim, &c));
  EXPECT_EQ(g.window_on_s(), 0.0f);
  EXPECT_TRUE(g.update(true, t, lim, &c));
}

// Limits that validate() refuses never let a wire on (the board never holds
// them; a caller that passes them gets the safe answer).
TEST(SmaGuard, LimitsThatDoNotValidateKeepTheWireOff) {
  for (const board::SafetyLimits& bad :
       {limits(NAN, 8.0f, 0.4f, 60.0f), limits(4.0f, 8.0f, 0.4f, 0.0f), limits(30.0f, 8.0f, 0.4f, 60.0f),
        limits(4.0f, 8.0f, 0.9f, 60.0f), limits(4.0f, -1.0f, 0.4f, 60.0f)}) {
    ASSERT_NE(bad.validate(), nullptr);
    board::SafetyCounters c;
    board::SmaGuard g;
    bool ever_on = false;
    for (uint64_t t = 0; t < 120000000; t += 10000) ever_on = g.update(true, t, bad, &c) || ever_on;
    EXPECT_FALSE(ever_on) << bad.validate();
  }
}

}  // namespace
