// The step's cheaper arithmetic against the float arithmetic it replaced:
// integer compares, integer sums and the integer divider must give the
// same bits (and the same random draws) on every value, ties, ±0, NaN and
// infinities included, so the engine's trajectories stay bit-identical.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include "cbla/action_selector.h"
#include "cbla/exact_divide.h"
#include "cbla/idle_mode.h"
#include "cbla/kga.h"
#include "cbla/linear_model.h"
#include "cbla/params.h"
#include "cbla/prng.h"

using namespace cbla;

namespace {

uint32_t bits_of(float v) {
  uint32_t b = 0;
  std::memcpy(&b, &v, sizeof(b));
  return b;
}

// The selector as it was: float compares over the candidates.
Selection float_select(const EngineParams& p, const float* values, uint16_t n, Policy policy, Prng& prng) {
  Selection s;
  if (n == 0U) return s;
  float best = values[0];
  uint16_t ties = 1;
  uint16_t best_index = 0;
  for (uint16_t i = 1; i < n; ++i) {
    if (values[i] > best) {
      best = values[i];
      best_index = i;
      ties = 1;
    } else if (values[i] == best) {
      ++ties;
      if (prng.below(ties) == 0U) best_index = i;
    }
  }
  s.best_index = best_index;
  s.best_value = best;
  s.epsilon = policy == Policy::kRandom ? 1.0f : ActionSelector::epsilon(p, best);
  if (prng.chance(s.epsilon)) {
    s.index = static_cast<uint16_t>(prng.below(n));
    s.explored = true;
  } else {
    s.index = best_index;
  }
  return s;
}

// Values as the engine sees them (a few distinct region values, so many
// ties), with the odd special value mixed in.
float draw_value(Prng& g, const float* palette, uint32_t palette_size) {
  const uint32_t r = g.below(100U);
  if (r < 2U) return std::numeric_limits<float>::quiet_NaN();
  if (r < 4U) return r == 2U ? 0.0f : -0.0f;
  if (r < 5U) return std::numeric_limits<float>::infinity();
  if (r < 6U) return -std::numeric_limits<float>::infinity();
  if (r < 8U) return std::numeric_limits<float>::denorm_min() * (r == 6U ? 1.0f : -1.0f);
  if (r < 70U) return palette[g.below(palette_size)];
  return g.uniform(-300.0f, 300.0f);
}

}  // namespace

TEST(ExactSteps, IntegerKeySelectorChoosesAndDrawsAsTheFloatOne) {
  const EngineParams p = EngineParams::protocell_defaults();
  Prng gen(2026);
  uint32_t ties_seen = 0, nan_first = 0, zero_pairs = 0;
  for (int trial = 0; trial < 20000; ++trial) {
    float palette[6];
    const uint32_t palette_size = 1U + gen.below(6U);
    for (uint32_t i = 0; i < palette_size; ++i) palette[i] = gen.uniform(-80.0f, 40.0f);
    const uint16_t n = static_cast<uint16_t>(1U + gen.below(kMaxCandidates));
    float values[kMaxCandidates];
    for (uint16_t i = 0; i < n; ++i) values[i] = draw_value(gen, palette, palette_size);
    nan_first += std::isnan(values[0]) ? 1U : 0U;
    for (uint16_t i = 1; i < n; ++i) {
      if (values[i] == values[0]) ++ties_seen;
      if (values[i] == 0.0f && values[0] == 0.0f && bits_of(values[i]) != bits_of(values[0])) ++zero_pairs;
    }
    const Policy policy = trial % 7 == 0 ? Policy::kRandom : Policy::kCbla;
    const uint64_t seed = gen.next_u32();
    Prng a(seed), b(seed);
    const Selection got = ActionSelector::select(p, values, n, policy, a);
    const Selection want = float_select(p, values, n, policy, b);
    ASSERT_EQ(got.index, want.index) << "trial " << trial;
    ASSERT_EQ(got.best_index, want.best_index) << "trial " << trial;
    ASSERT_EQ(bits_of(got.best_value), bits_of(want.best_value)) << "trial " << trial;
    ASSERT_EQ(bits_of(got.epsilon), bits_of(want.epsilon)) << "trial " << trial;
    ASSERT_EQ(got.explored, want.explored) << "trial " << trial;
    ASSERT_EQ(a.next_u32(), b.next_u32()) << "trial " << trial << ": a different number of draws";
  }
  // The cases that matter were exercised.
  EXPECT_GT(ties_seen, 10000U);
  EXPECT_GT(nan_first, 100U);
  EXPECT_GT(zero_pairs, 10U);
}

TEST(ExactSteps, KgaIntegerMeanIsTheFloatSumsMean) {
  // The mean of the last δ fixed-point errors, as the float sum computed it.
  for (uint8_t window : {uint8_t{1}, uint8_t{2}, uint8_t{6}, uint8_t{7}, uint8_t{12}, uint8_t{16}}) {
    const uint8_t delay = 18;
    Kga kga(16, 48);
    KgaState st;
    uint16_t ring[Kga::ring_size(16, 48)] = {};
    Prng g(window);
    std::vector<uint16_t> history;
    for (int step = 0; step < 3000; ++step) {
      const uint32_t r = g.below(10U);
      // Small errors, large ones, the saturated top (4095.94 and above) and 0.
      const float error =
          r == 0U ? 0.0f : (r == 1U ? 5000.0f : (r < 5U ? g.uniform(0.0f, 4.0f) : g.uniform(0.0f, 900.0f)));
      (void)kga.update(st, ring, error, window, delay);
      history.push_back(Kga::to_fixed(error));
      const size_t n = history.size() < window ? history.size() : window;
      float sum = 0.0f;
      for (size_t k = 1; k <= n; ++k) sum += Kga::from_fixed(history[history.size() - k]);
      ASSERT_EQ(bits_of(st.mean_error), bits_of(sum / static_cast<float>(n)))
          << "window " << int{window} << " step " << step;
    }
  }
}

TEST(ExactSteps, IdleWindowMeansAreTheFloatSumsInWriteOrder) {
  // windowed_value() and windowed_change() as the ring's float sums, newest
  // first, whatever the ring's position and the window (changed mid-run).
  EngineParams p = EngineParams::protocell_defaults();
  p.idle_min_active_steps = 0;
  IdleMode idle;
  idle.reset(0);
  Prng g(5);
  std::vector<float> fed;
  for (uint32_t step = 0; step < 4000; ++step) {
    if (step % 500 == 0) p.idle_window = static_cast<uint16_t>(1U + g.below(kMaxIdleWindow));
    const float v = g.below(4U) == 0U ? -0.0f : g.uniform(-60.0f, 30.0f);
    (void)idle.update(p, v, step);
    fed.push_back(v);
    const size_t w = p.idle_window;
    if (fed.size() < w) continue;
    float sum = 0.0f;
    for (size_t k = 1; k <= w; ++k) sum += fed[fed.size() - k];
    const float mean = sum / static_cast<float>(w);
    ASSERT_EQ(bits_of(idle.windowed_value()), bits_of(mean)) << "step " << step;
    if (fed.size() >= 2U * w) {
      float older = 0.0f;
      for (size_t k = 1; k <= w; ++k) older += fed[fed.size() - w - k];
      ASSERT_EQ(bits_of(idle.windowed_change()), bits_of(mean - older / static_cast<float>(w))) << "step " << step;
    }
  }
}

TEST(ExactSteps, DivideIsTheFloatDivision) {
  // Random bit patterns (every exponent, so zeros, subnormals, infinities,
  // NaN, overflowing and underflowing quotients too), random values of the
  // engine's magnitudes, and mantissas at their ends.
  Prng g(1234);
  auto from_bits = [](uint32_t b) {
    float v = 0.0f;
    std::memcpy(&v, &b, sizeof(v));
    return v;
  };
  uint64_t normal_quotients = 0;
  for (int i = 0; i < 3000000; ++i) {
    float a = 0.0f, b = 0.0f;
    switch (i % 4) {
      case 0:
        a = from_bits(g.next_u32());
        b = from_bits(g.next_u32());
        break;
      case 1:
        a = g.uniform(-5000.0f, 5000.0f);
        b = g.uniform(-100.0f, 100.0f);
        break;
      case 2: {  // mantissas all ones or all zeros, exponents near each other
        const uint32_t ends[] = {0x000000U, 0x7FFFFFU, 0x000001U, 0x7FFFFEU};
        a = from_bits((g.below(256U) << 23U) | ends[g.below(4U)] | (g.below(2U) << 31U));
        b = from_bits(((100U + g.below(56U)) << 23U) | ends[g.below(4U)]);
        break;
      }
      default:  // quotients near the smallest and largest normals
        a = from_bits((g.below(2U) != 0U ? 1U + g.below(24U) : 230U + g.below(25U)) << 23U |
                      (g.next_u32() & 0x7FFFFFU));
        b = from_bits((100U + g.below(54U)) << 23U | (g.next_u32() & 0x7FFFFFU));
        break;
    }
    const float want = a / b;
    const float got = exact_divide(a, b);
    if (std::isnan(want)) {
      ASSERT_TRUE(std::isnan(got)) << a << " / " << b;
      continue;
    }
    if (std::isnormal(want)) ++normal_quotients;
    ASSERT_EQ(bits_of(got), bits_of(want)) << std::hexfloat << a << " / " << b;
  }
  EXPECT_GT(normal_quotients, 2000000U);
}

TEST(ExactSteps, BelowDrawsAsWithItsThresholdAlwaysComputed) {
  // below() computes the rejection threshold only for a draw under the
  // bound (the threshold is smaller than the bound): the same results and
  // the same number of draws as the plain rejection loop.
  Prng g(99);
  for (int i = 0; i < 200000; ++i) {
    const uint32_t r = g.below(4U);
    const uint32_t bound =
        r == 0U ? 2U + g.below(200U) : (r == 1U ? 0x80000001U + g.below(0x7FFFFFFEU) : 1U + g.next_u32());
    const uint64_t seed = g.next_u32();
    Prng a(seed), b(seed);
    uint32_t want = 0U;
    if (bound > 1U) {
      const uint32_t threshold = (0U - bound) % bound;
      for (;;) {
        const uint32_t v = b.next_u32();
        if (v >= threshold) {
          want = v % bound;
          break;
        }
      }
    }
    ASSERT_EQ(a.below(bound), want) << "bound " << bound;
    ASSERT_EQ(a.next_u32(), b.next_u32()) << "bound " << bound;
  }
}
