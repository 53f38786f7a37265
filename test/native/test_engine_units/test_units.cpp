// Unit tests of each engine mechanism against hand-computed values.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>

#include "../support/engine_test_support.h"
#include "cbla/action_selector.h"
#include "cbla/idle_mode.h"
#include "cbla/kga.h"
#include "cbla/linear_model.h"
#include "cbla/params.h"
#include "cbla/prng.h"
#include "cbla/region_tree.h"
#include "cbla/splitter.h"

using namespace cbla;
using cbla_test::led_spec;

// ---------------------------------------------------------------- KGA
TEST(Kga, RewardOnKnownErrorSequence) {
  // δ = 2, τ = 2. Means: 10, 15, 25, 20, 5. metaM = the mean two appends back
  // (the oldest known while younger): 10, 10, 10, 15, 25.
  Kga kga(2, 2);
  KgaState st;
  uint16_t ring[Kga::ring_size(2, 2)] = {};
  const float errors[] = {10, 20, 30, 10, 0};
  const float means[] = {10, 15, 25, 20, 5};
  const float rewards[] = {0, -5, -15, -5, 20};
  for (int i = 0; i < 5; ++i) {
    const float r = kga.update(st, ring, errors[i], 2, 2);
    EXPECT_FLOAT_EQ(st.mean_error, means[i]) << "append " << i;
    EXPECT_FLOAT_EQ(r, rewards[i]) << "append " << i;
  }
}

TEST(Kga, WindowSmallerThanCapacityUsesOnlyLastErrors) {
  Kga kga(8, 8);
  KgaState st;
  uint16_t ring[Kga::ring_size(8, 8)] = {};
  for (float e : {100.0f, 100.0f, 4.0f, 6.0f}) kga.update(st, ring, e, 2, 3);
  EXPECT_FLOAT_EQ(st.mean_error, 5.0f);
}

TEST(Kga, RmsError) {
  const float a[] = {3.0f, 0.0f};
  const float p[] = {0.0f, 4.0f};
  EXPECT_FLOAT_EQ(Kga::rms(a, p, 2), std::sqrt(12.5f));
}

// ---------------------------------------------------------------- model
TEST(LinearModel, RecoversKnownLinearMap) {
  constexpr uint8_t F = 3, O = 2;
  float stats[linear_model::stats_size(F, O)];
  linear_model::clear(stats, F, O);
  Prng prng(7);
  for (int i = 0; i < 400; ++i) {
    const float x[F] = {1.0f, prng.uniform(), prng.uniform()};
    const float y[O] = {3.0f + 2.0f * x[1] - 1.0f * x[2] + 0.01f * prng.gaussian(), -7.0f + 0.5f * x[1] + 4.0f * x[2]};
    linear_model::accumulate(stats, F, O, x, y, 1.0f);
  }
  float w[F * O];
  ASSERT_TRUE(linear_model::solve(stats, F, O, 1e-6f, w));
  EXPECT_NEAR(w[0 * O + 0], 3.0f, 0.01f);
  EXPECT_NEAR(w[1 * O + 0], 2.0f, 0.01f);
  EXPECT_NEAR(w[2 * O + 0], -1.0f, 0.01f);
  EXPECT_NEAR(w[0 * O + 1], -7.0f, 1e-3f);
  EXPECT_NEAR(w[1 * O + 1], 0.5f, 1e-3f);
  EXPECT_NEAR(w[2 * O + 1], 4.0f, 1e-3f);
}

TEST(LinearModel, DowndateUndoesAppend) {
  constexpr uint8_t F = 2, O = 1;
  float a[linear_model::stats_size(F, O)], b[linear_model::stats_size(F, O)];
  linear_model::clear(a, F, O);
  linear_model::clear(b, F, O);
  const float x1[] = {1.0f, 0.25f}, y1[] = {10.0f};
  const float x2[] = {1.0f, 0.75f}, y2[] = {20.0f};
  linear_model::accumulate(a, F, O, x1, y1, 1.0f);
  linear_model::accumulate(a, F, O, x2, y2, 1.0f);
  linear_model::accumulate(a, F, O, x2, y2, -1.0f);
  linear_model::accumulate(b, F, O, x1, y1, 1.0f);
  for (size_t i = 0; i < sizeof(a) / sizeof(a[0]); ++i) EXPECT_FLOAT_EQ(a[i], b[i]);
}

TEST(LinearModel, AnInputAtRestKeepsItsSpreadThroughAddsAndRemoves) {
  // A resting Protocell's region: light at 1323 ± 1 count and IR at 355 ± 4
  // of a 0..4095 range, LED off; the next light follows the light by 0.8.
  // A window of 171 samples slides over 3000 steps (add one, remove the
  // oldest), as the exemplar pool does. Raw float sums lost the inputs'
  // spread here: slopes of 10¹⁰ and predictions of 10⁷ counts.
  constexpr uint8_t F = 4, O = 2;
  constexpr int kWindow = 171;
  constexpr float kRange = 4095.0f;
  float st[linear_model::stats_size(F, O)];
  linear_model::clear(st, F, O);
  Prng prng(21);
  float xs[kWindow][F], ys[kWindow][O];
  float light = 1323.0f, ir = 355.0f;
  for (int t = 0; t < 3000; ++t) {
    const float light_next = 1323.0f + 0.8f * (light - 1323.0f) + 1.1f * prng.gaussian();
    const float ir_next = 355.0f + 0.9f * (ir - 355.0f) + 2.0f * prng.gaussian();
    const int k = t % kWindow;
    if (t >= kWindow) linear_model::accumulate(st, F, O, xs[k], ys[k], -1.0f);
    xs[k][0] = 1.0f;
    xs[k][1] = light / kRange;
    xs[k][2] = ir / kRange;
    xs[k][3] = 0.0f;
    ys[k][0] = light_next;
    ys[k][1] = ir_next;
    linear_model::accumulate(st, F, O, xs[k], ys[k], 1.0f);
    light = light_next;
    ir = ir_next;
  }
  EXPECT_FLOAT_EQ(linear_model::count(st), static_cast<float>(kWindow));
  float w[F * O];
  ASSERT_TRUE(linear_model::solve(st, F, O, 1e-3f, w));
  EXPECT_NEAR(w[1 * O + 0] / kRange, 0.8f, 0.15f);  // light(t) → light(t+1), per count
  EXPECT_NEAR(w[2 * O + 1] / kRange, 0.9f, 0.15f);  // IR(t) → IR(t+1)
  // A point a few counts off the mean is predicted within a few counts.
  const float x[F] = {1.0f, 1326.0f / kRange, 362.0f / kRange, 0.0f};
  float y[O];
  ASSERT_TRUE(linear_model::predict_at(st, F, O, 1e-3f, x, y));
  EXPECT_NEAR(y[0], 1323.0f + 0.8f * 3.0f, 4.0f);
  EXPECT_NEAR(y[1], 355.0f + 0.9f * 7.0f, 8.0f);
}

TEST(LinearModel, FewSamplesPredictTheirMean) {
  // The bias is not regularised: one sample is predicted as itself.
  constexpr uint8_t F = 2, O = 1;
  float st[linear_model::stats_size(F, O)];
  linear_model::clear(st, F, O);
  const float x[] = {1.0f, 0.5f}, y[] = {1234.0f};
  linear_model::accumulate(st, F, O, x, y, 1.0f);
  float w[F * O], p[O];
  ASSERT_TRUE(linear_model::solve(st, F, O, 1e-3f, w));
  linear_model::predict(w, F, O, x, p);
  EXPECT_NEAR(p[0], 1234.0f, 1.0f);
}

// ---------------------------------------------------------------- splitter
struct PoolFixture {
  int16_t values[600 * 3];
  uint16_t links[600];
  uint32_t scratch[600];
  ExemplarPool pool;
  ExemplarList all;
  PoolFixture() { EXPECT_TRUE(pool.init(led_spec(), values, links, 600)); }
  void add(float s, float m, float s_next) {
    const float sv[] = {s}, mv[] = {m}, nv[] = {s_next};
    pool.push_back(all, pool.store(sv, mv, nv));
  }
};

TEST(ExemplarPool, RemoveAfterUnlinksOneExemplarAndKeepsTheOrder) {
  auto f = std::make_unique<PoolFixture>();
  for (int i = 0; i < 4; ++i) f->add(static_cast<float>(i), 0.0f, 0.0f);  // indices 0..3, oldest first
  EXPECT_EQ(f->pool.remove_after(f->all, 1U), 2U) << "the one after index 1";
  EXPECT_EQ(f->pool.remove_after(f->all, 1U), 3U) << "then the newest: the tail moves back";
  EXPECT_EQ(f->all.count, 2U);
  EXPECT_EQ(f->all.tail, 1U);
  EXPECT_EQ(f->pool.remove_after(f->all, 1U), kNoExemplar) << "nothing after the newest";
  f->add(9.0f, 0.0f, 0.0f);  // appended after the moved tail
  EXPECT_EQ(f->pool.remove_after(f->all, kNoExemplar), 0U) << "kNoExemplar: the oldest";
  EXPECT_EQ(f->pool.pop_front(f->all), 1U);
  EXPECT_FLOAT_EQ(f->pool.value(f->pool.pop_front(f->all), 0), 9.0f);
  EXPECT_EQ(f->all.count, 0U);
  EXPECT_EQ(f->pool.remove_after(f->all, 600U), kNoExemplar) << "an index beyond the pool";
}

TEST(Splitter, FindsCutBetweenTwoClusters) {
  for (SplitSearch search : {SplitSearch::kExactSweep, SplitSearch::kRandomCuts}) {
    auto f = std::make_unique<PoolFixture>();
    Prng prng(3);
    for (int i = 0; i < 200; ++i) {
      const bool low = (i % 2) == 0;
      const float m = low ? prng.uniform(0.0f, 40.0f) : prng.uniform(60.0f, 100.0f);
      f->add(prng.uniform(0.0f, 4095.0f), m, (low ? 100.0f : 2000.0f) + 5.0f * prng.gaussian());
    }
    const SplitCandidate c = Splitter::find(f->pool, f->all, f->scratch, 600, 3, search, prng);
    ASSERT_TRUE(c.found);
    EXPECT_EQ(c.dim, 1) << "cut must be on M, the input that separates the clusters";
    EXPECT_GT(c.value, 40.0f);
    EXPECT_LT(c.value, 60.0f);
    EXPECT_EQ(c.left_count, 100);
    EXPECT_EQ(c.right_count, 100);
    EXPECT_GT(c.quality(), 0.99f);
  }
}

TEST(Splitter, ExactSweepIsAtLeastAsGoodAsRandomCuts) {
  auto f = std::make_unique<PoolFixture>();
  Prng prng(11);
  for (int i = 0; i < 300; ++i) {
    const float m = prng.uniform(0.0f, 100.0f);
    f->add(prng.uniform(0.0f, 4095.0f), m, 20.0f * m + (m > 70.0f ? 500.0f : 0.0f) + 30.0f * prng.gaussian());
  }
  const SplitCandidate exact = Splitter::find(f->pool, f->all, f->scratch, 600, 3, SplitSearch::kExactSweep, prng);
  const SplitCandidate rnd = Splitter::find(f->pool, f->all, f->scratch, 600, 3, SplitSearch::kRandomCuts, prng);
  ASSERT_TRUE(exact.found && rnd.found);
  EXPECT_LE(exact.split_sse, rnd.split_sse * 1.0001f);
}

TEST(Splitter, RespectsMinimumSide) {
  auto f = std::make_unique<PoolFixture>();
  for (int i = 0; i < 5; ++i) f->add(0.0f, static_cast<float>(i), static_cast<float>(i));
  Prng prng(1);
  EXPECT_FALSE(Splitter::find(f->pool, f->all, f->scratch, 600, 3, SplitSearch::kExactSweep, prng).found);
  const SplitCandidate c = Splitter::find(f->pool, f->all, f->scratch, 600, 2, SplitSearch::kExactSweep, prng);
  ASSERT_TRUE(c.found);
  EXPECT_GE(c.left_count, 2);
  EXPECT_GE(c.right_count, 2);
}

// ---------------------------------------------------------------- region tree
struct TreeFixture {
  cbla_test::Memory<cbla_test::SmallStorage> mem;
  RegionTree tree;
  EngineParams p = EngineParams::protocell_defaults();
  Prng prng{5};
  TreeFixture(float tau1 = 10.0f, float tau2 = 1.0f) {
    p.split_threshold = tau1;
    p.split_error_threshold = tau2;
    EXPECT_TRUE(tree.init(led_spec(), mem.get(), p, 0));
  }
  void append(float s, float m, float s_next, float error) {
    const float sv[] = {s}, mv[] = {m}, nv[] = {s_next};
    const float sm[] = {s, m};
    tree.append(tree.find_leaf(sm), sv, mv, nv, error, p);
  }
};

TEST(RegionTree, SplitCriteriaAtThresholds) {
  auto f = std::make_unique<TreeFixture>(10.0f, 5.0f);
  for (int i = 0; i < 10; ++i) f->append(0, static_cast<float>(i * 10), static_cast<float>(i), 6.0f);
  EXPECT_FALSE(f->tree.wants_split(0, f->p, 0)) << "N = 10 is not > τ1 = 10";
  f->append(0, 50, 5, 6.0f);
  EXPECT_TRUE(f->tree.wants_split(0, f->p, 0)) << "N = 11 > τ1 and <e> = 6 > τ2 = 5";
  f->p.split_error_threshold = 6.0f;
  EXPECT_FALSE(f->tree.wants_split(0, f->p, 0)) << "<e> = 6 is not > τ2 = 6";
}

// 60 exemplars whose S(t+1) steps from 100 to 3000 at M = 50, each with error 50.
static void append_two_halves(TreeFixture& f, Prng& prng) {
  for (int i = 0; i < 60; ++i) {
    const float m = prng.uniform(0.0f, 100.0f);
    f.append(prng.uniform(0.0f, 4095.0f), m, m < 50.0f ? 100.0f : 3000.0f, 50.0f);
  }
}

TEST(RegionTree, SplitPartitionsExemplarsExactlyAndGrowsTau1) {
  auto f = std::make_unique<TreeFixture>(10.0f, 1.0f);
  Prng prng(9);
  append_two_halves(*f, prng);
  ASSERT_EQ(f->tree.split(0, f->p, SplitSearch::kExactSweep, f->prng, 60), SplitOutcome::kSplit);
  const Region& root = f->tree.region(0);
  ASSERT_FALSE(root.is_leaf());
  const Region& l = f->tree.region(root.left);
  const Region& r = f->tree.region(root.right);
  EXPECT_EQ(l.exemplars.count + r.exemplars.count, 60);
  EXPECT_EQ(root.exemplars.count, 0);
  EXPECT_FLOAT_EQ(l.tau1, 10.0f * f->p.split_threshold_growth);
  EXPECT_FLOAT_EQ(r.tau1, 10.0f * f->p.split_threshold_growth);
  const ExemplarPool& pool = f->tree.pool();
  for (uint16_t e = l.exemplars.head; e != kNoExemplar; e = pool.next(e))
    EXPECT_LT(pool.value(e, root.split_dim), root.split_value);
  for (uint16_t e = r.exemplars.head; e != kNoExemplar; e = pool.next(e))
    EXPECT_GE(pool.value(e, root.split_dim), root.split_value);
  EXPECT_EQ(f->tree.exemplars_in_leaves(), pool.used());
  // Grandchildren grow again (enough new data that the cut explains more
  // than half of what the first one did: the child's quality bar).
  for (int i = 0; i < 200; ++i) {
    const float m = prng.uniform(0.0f, 49.0f);
    f->append(prng.uniform(0.0f, 4095.0f), m, m < 25.0f ? 0.0f : 1000.0f, 50.0f);
  }
  ASSERT_EQ(f->tree.split(root.left, f->p, SplitSearch::kExactSweep, f->prng, 100), SplitOutcome::kSplit);
  const float g = f->p.split_threshold_growth;
  EXPECT_FLOAT_EQ(f->tree.region(f->tree.region(root.left).left).tau1, 10.0f * g * g);
}

TEST(Kga, PackedErrorsAreExactBelowTwoCountsAndWithinThreePercentAbove) {
  uint16_t last = 0;
  for (uint32_t v = 0; v <= 65535U; ++v) {
    const uint16_t fixed = static_cast<uint16_t>(v);
    const uint8_t q = Kga::pack_error(fixed);
    const uint16_t back = Kga::unpack_error(q);
    if (v < 32U) {
      ASSERT_EQ(back, fixed);
    } else {
      ASSERT_NEAR(static_cast<double>(back), static_cast<double>(v), 0.032 * static_cast<double>(v)) << v;
    }
    ASSERT_GE(back, last) << "monotone at " << v;
    last = back;
  }
  EXPECT_LE(Kga::pack_error(65535U), 207U);
}

TEST(RegionTree, EachChildTakesOverTheErrorsOfItsOwnPart) {
  // The parent's model was poor in the bright half (errors 80) and good in
  // the dim half (errors 10), appended in random order. After the split each
  // child's KGA history is that of its own exemplars: mean error 80 on the
  // bright side and 10 on the dim side, not the parent's mix for both.
  auto f = std::make_unique<TreeFixture>(10.0f, 1.0f);
  Prng prng(4);
  for (int i = 0; i < 60; ++i) {
    const float m = prng.uniform(0.0f, 100.0f);
    f->append(prng.uniform(0.0f, 4095.0f), m, m < 50.0f ? 100.0f : 3000.0f, m < 50.0f ? 10.0f : 80.0f);
  }
  const float parent_mean = f->tree.region(0).kga.mean_error;
  ASSERT_GT(parent_mean, 10.0f);
  ASSERT_LT(parent_mean, 80.0f);
  ASSERT_EQ(f->tree.split(0, f->p, SplitSearch::kExactSweep, f->prng, 60), SplitOutcome::kSplit);
  const Region& root = f->tree.region(0);
  ASSERT_EQ(root.split_dim, 1U) << "cut on M";
  const Region& dim = f->tree.region(root.left);
  const Region& bright = f->tree.region(root.right);
  // (Each exemplar's error is kept to within 3.1 %: Kga::pack_error.)
  EXPECT_NEAR(dim.kga.mean_error, 10.0f, 0.32f);
  EXPECT_NEAR(bright.kga.mean_error, 80.0f, 2.5f);
  // Steady errors in each part: the replayed rewards, and so the children's
  // action values, are 0 (nothing learned or lost in either half yet).
  EXPECT_FLOAT_EQ(dim.action_value, 0.0f);
  EXPECT_FLOAT_EQ(bright.action_value, 0.0f);
  // A child's new model does better than the parent's did on its part: a
  // fall in error, a positive reward, on its own history.
  const float s[] = {1000.0f}, m_high[] = {90.0f}, next_high[] = {3000.0f};
  EXPECT_GT(f->tree.append(root.right, s, m_high, next_high, 5.0f, f->p), 0.0f);
}

TEST(RegionTree, UselessSplitIsRetracted) {
  auto f = std::make_unique<TreeFixture>(10.0f, 1.0f);
  // S(t+1) is the same everywhere: no cut reduces its variance.
  for (int i = 0; i < 50; ++i)
    f->append(static_cast<float>(i), static_cast<float>(i * 2), 777.0f + static_cast<float>(i % 2), 50.0f);
  EXPECT_EQ(f->tree.split(0, f->p, SplitSearch::kExactSweep, f->prng, 50), SplitOutcome::kRetracted);
  EXPECT_EQ(f->tree.count(), 1);
  EXPECT_TRUE(f->tree.region(0).is_leaf());
  EXPECT_EQ(f->tree.region(0).exemplars.count, 50);
  EXPECT_EQ(f->tree.counters().retractions, 1U);
}

TEST(RegionTree, CapacityNeverExceededUnder100kAppends) {
  auto f = std::make_unique<TreeFixture>(20.0f, 0.5f);
  Prng prng(21);
  uint32_t max_used = 0;
  for (uint32_t i = 0; i < 100000; ++i) {
    const float m = prng.uniform(0.0f, 100.0f);
    const float s = prng.uniform(0.0f, 4095.0f);
    const float sm[] = {s, m};
    const uint8_t leaf = f->tree.find_leaf(sm);
    const float sv[] = {s}, mv[] = {m}, nv[] = {m * 30.0f + (m > 50.0f ? 600.0f : 0.0f) + 20.0f * prng.gaussian()};
    f->tree.append(leaf, sv, mv, nv, 30.0f, f->p);
    if (f->tree.wants_split(leaf, f->p, i)) f->tree.split(leaf, f->p, SplitSearch::kExactSweep, prng, i);
    max_used = std::max<uint32_t>(max_used, f->tree.pool().used());
    ASSERT_LE(f->tree.count(), f->tree.capacity());
  }
  EXPECT_EQ(max_used, 600U);
  EXPECT_EQ(f->tree.exemplars_in_leaves(), 600U);
  EXPECT_GT(f->tree.counters().evictions, 99000U);
  EXPECT_GT(f->tree.count(), 1);
}

TEST(RegionTree, SplittingStopsCleanlyAtRegionCap) {
  cbla_test::Memory<EngineStorage<1, 1, 3, 600, 16, 40>> mem;
  RegionTree tree;
  EngineParams p = EngineParams::protocell_defaults();
  p.split_threshold = 10.0f;
  p.split_threshold_growth = 1.0f;
  p.split_error_threshold = 0.0f;
  ASSERT_TRUE(tree.init(led_spec(), mem.get(), p, 0));
  Prng prng(2);
  for (int i = 0; i < 2000; ++i) {
    const float m = prng.uniform(0.0f, 100.0f);
    const float sm[] = {0.0f, m};
    const uint8_t leaf = tree.find_leaf(sm);
    const float sv[] = {0.0f}, mv[] = {m}, nv[] = {m * 40.0f};
    tree.append(leaf, sv, mv, nv, 10.0f, p);
    if (tree.wants_split(leaf, p, static_cast<uint32_t>(i)))
      tree.split(leaf, p, SplitSearch::kExactSweep, prng, static_cast<uint32_t>(i));
  }
  EXPECT_EQ(tree.count(), 3);
  EXPECT_GT(tree.counters().splits_refused_full, 0U);
}

// ---------------------------------------------------------------- selector
TEST(ActionSelector, EpsilonAdaptsLinearlyToBestValue) {
  const EngineParams p = EngineParams::protocell_defaults();  // [-50, 10] → [0.8, 0.05]
  EXPECT_FLOAT_EQ(ActionSelector::epsilon(p, -100.0f), 0.8f);
  EXPECT_FLOAT_EQ(ActionSelector::epsilon(p, -50.0f), 0.8f);
  EXPECT_FLOAT_EQ(ActionSelector::epsilon(p, 10.0f), 0.05f);
  EXPECT_NEAR(ActionSelector::epsilon(p, -20.0f), 0.425f, 1e-6f);
  EXPECT_FLOAT_EQ(ActionSelector::epsilon(p, 50.0f), 0.05f);
}

TEST(ActionSelector, ExploresWithProbabilityEpsilonAndBreaksTiesEvenly) {
  const EngineParams p = EngineParams::protocell_defaults();
  Prng prng(4);
  const float values[4] = {-20.0f, -30.0f, -20.0f, -40.0f};  // best −20 (twice) → ε = 0.425
  int explored = 0, picks[4] = {};
  const int n = 20000;
  for (int i = 0; i < n; ++i) {
    const Selection s = ActionSelector::select(p, values, 4, Policy::kCbla, prng);
    explored += s.explored;
    ++picks[s.index];
    EXPECT_TRUE(s.best_index == 0 || s.best_index == 2);
  }
  EXPECT_NEAR(explored / static_cast<double>(n), 0.425, 0.02);
  // Greedy picks split evenly between the two tied candidates.
  EXPECT_NEAR(picks[0] / static_cast<double>(picks[2]), 1.0, 0.08);
  EXPECT_GT(picks[1], 0);  // exploration reaches the others
}

TEST(ActionSelector, RandomPolicyIgnoresValues) {
  const EngineParams p = EngineParams::protocell_defaults();
  Prng prng(8);
  const float values[2] = {100.0f, -100.0f};
  int second = 0;
  for (int i = 0; i < 10000; ++i) second += ActionSelector::select(p, values, 2, Policy::kRandom, prng).index == 1;
  EXPECT_NEAR(second / 10000.0, 0.5, 0.03);
}

// ---------------------------------------------------------------- idle mode
struct IdleFixture {
  EngineParams p = EngineParams::protocell_defaults();
  IdleMode idle;
  uint32_t t = 0;
  IdleFixture() {
    p.idle_window = 2;
    p.idle_enter_threshold = 5.0f;
    p.idle_exit_threshold = 35.0f;
    p.idle_exit_change_threshold = 60.0f;
    p.idle_min_active_steps = 3;
    idle.reset(0);
  }
  IdleEvent feed(float v) { return idle.update(p, v, t++); }
};

TEST(IdleMode, EntersAfterMinimumActiveTimeWhenValueLow) {
  IdleFixture f;
  EXPECT_EQ(f.feed(0), IdleEvent::kNone);     // t0: window not full
  EXPECT_EQ(f.feed(0), IdleEvent::kNone);     // t1: low but active only 1 step
  EXPECT_EQ(f.feed(0), IdleEvent::kNone);     // t2
  EXPECT_EQ(f.feed(0), IdleEvent::kEntered);  // t3: 3 steps active
  EXPECT_TRUE(f.idle.idle());
}

TEST(IdleMode, ExitsWhenWindowedValueHigh) {
  IdleFixture f;
  for (int i = 0; i < 4; ++i) f.feed(0);
  ASSERT_TRUE(f.idle.idle());
  EXPECT_EQ(f.feed(40), IdleEvent::kNone);    // windowed (0 + 40) / 2 = 20
  EXPECT_EQ(f.feed(40), IdleEvent::kExited);  // windowed 40 > 35
}

TEST(IdleMode, ExitsOnChange) {
  IdleFixture f;
  f.p.idle_enter_threshold = 5.0f;
  for (int i = 0; i < 6; ++i) f.feed(-50);
  ASSERT_TRUE(f.idle.idle());
  EXPECT_EQ(f.feed(20), IdleEvent::kNone);    // windowed −15, change 35
  EXPECT_EQ(f.feed(20), IdleEvent::kExited);  // windowed 20 < 35 but change 70 > 60
  EXPECT_LT(f.idle.windowed_value(), f.p.idle_exit_threshold);
}

TEST(IdleMode, ExitsOnALargeDropToo) {
  // 2015 code: |Δ| > threshold. A person stepping in first makes every
  // prediction worse: the value drops before it rises, and the drop can come
  // a loop period earlier (a Tentacle's period is 12.5 s).
  IdleFixture f;
  f.p.idle_enter_threshold = 5.0f;
  for (int i = 0; i < 6; ++i) f.feed(0);
  ASSERT_TRUE(f.idle.idle());
  EXPECT_EQ(f.feed(-100), IdleEvent::kNone);    // windowed −50, change −50
  EXPECT_EQ(f.feed(-100), IdleEvent::kExited);  // windowed −100, change −100: |−100| > 60
}

TEST(IdleMode, StaysActiveForMinimumTimeAfterExit) {
  IdleFixture f;
  for (int i = 0; i < 4; ++i) f.feed(0);
  ASSERT_EQ(f.feed(100), IdleEvent::kExited);  // t4: windowed 50
  EXPECT_EQ(f.feed(0), IdleEvent::kNone);      // t5: windowed 50
  EXPECT_EQ(f.feed(0), IdleEvent::kNone);      // t6: windowed 0, but only 2 steps since exit
  EXPECT_EQ(f.feed(0), IdleEvent::kEntered);   // t7: 3 steps
}

TEST(IdleMode, DisabledNeverIdles) {
  IdleFixture f;
  f.p.idle_enabled = false;
  for (int i = 0; i < 50; ++i) EXPECT_EQ(f.feed(-100), IdleEvent::kNone);
  EXPECT_FALSE(f.idle.idle());
}

TEST(IdleMode, AProtocellWakesOnARewardTransientAsLongAsItsKgaWindow) {
  // An entry is a short burst of prediction errors, which the KGA returns
  // τ steps later as a reward of its size for δ steps. With the defaults'
  // idle window (0.6 s, the 2015 code's: 2δ steps) a transient of 2.5 times
  // the exit threshold (the +87..+90 of exp2 `step25`, seed 9), δ steps
  // long, must wake a resting Protocell; over the 1.0 s window used before
  // it weighed only δ / 20 of itself and did not.
  const EngineParams p = EngineParams::protocell_defaults();
  IdleMode idle;
  idle.reset(0);
  uint32_t t = 0;
  // Rest: small values, well inside the entry threshold, alternating sign.
  for (; t < p.idle_min_active_steps + 4U * p.idle_window; ++t) {
    const float v = (t % 2U == 0U ? 1.0f : -1.0f) * 0.5f * p.idle_enter_threshold;
    (void)idle.update(p, v, t);
  }
  ASSERT_TRUE(idle.idle());
  for (uint32_t k = 0; k < 500U; ++k, ++t) {  // 25 s more of rest never wakes it
    const float v = (t % 2U == 0U ? 1.0f : -1.0f) * 0.5f * p.idle_enter_threshold;
    ASSERT_NE(idle.update(p, v, t), IdleEvent::kExited) << "woke at rest, step " << t;
  }
  bool woke = false;
  for (uint8_t k = 0; k < p.kga_window && !woke; ++k, ++t) {
    woke = idle.update(p, 2.5f * p.idle_exit_threshold, t) == IdleEvent::kExited;
  }
  EXPECT_TRUE(woke) << "windowed " << idle.windowed_value() << " change " << idle.windowed_change();
}

// ---------------------------------------------------------------- params
TEST(Params, DefaultsValidateAndBadValuesAreRejectedWithReason) {
  EXPECT_EQ(validate(EngineParams::protocell_defaults()), ParamError::kOk);
  EXPECT_EQ(validate(EngineParams::tentacle_defaults()), ParamError::kOk);
  EngineParams p = EngineParams::protocell_defaults();
  const EngineParams before = p;
  bool known = false;
  EXPECT_EQ(param_set(p, ParamId::kKgaWindow, 0.0f, &known), ParamError::kKgaWindow);
  EXPECT_TRUE(known);
  EXPECT_EQ(param_set(p, ParamId::kEpsilonMax, 1.5f, &known), ParamError::kEpsilonRange);
  EXPECT_EQ(param_set(p, ParamId::kSplitLockSteps, 2.5f, &known), ParamError::kSplitLockSteps);
  EXPECT_EQ(param_set(p, ParamId::kRidge, NAN, &known), ParamError::kNotFinite);
  EXPECT_EQ(std::memcmp(&p, &before, sizeof(p)), 0) << "rejected sets change nothing";
  EXPECT_EQ(param_set(p, ParamId::kKgaDelay, 12.0f, &known), ParamError::kOk);
  EXPECT_EQ(p.kga_delay, 12);
  EXPECT_EQ(param_set(p, static_cast<ParamId>(99), 1.0f, &known), ParamError::kOk);
  EXPECT_FALSE(known);
  EXPECT_STRNE(describe(ParamError::kKgaWindow), "");
}

TEST(Params, TableNamesRoundTrip) {
  const EngineParams p = EngineParams::tentacle_defaults();
  for (const ParamRow& row : kParamRows) {
    ParamId id;
    ASSERT_TRUE(param_id_from_name(row.name, &id)) << row.name;
    EXPECT_EQ(id, row.id);
    float v;
    EXPECT_TRUE(param_get(p, id, &v));
  }
  ParamId id;
  EXPECT_FALSE(param_id_from_name("no_such_param", &id));
}

// ---------------------------------------------------------------- prng
TEST(Prng, SameSeedSameSequenceDifferentSeedDiffers) {
  Prng a(42), b(42), c(43);
  int same_c = 0;
  for (int i = 0; i < 1000; ++i) {
    const uint32_t x = a.next_u32();
    EXPECT_EQ(x, b.next_u32());
    same_c += x == c.next_u32();
  }
  EXPECT_LT(same_c, 3);
}

TEST(Params, WriteChecksOnlyTheFieldSetValidatesTheWhole) {
  EngineParams p = EngineParams::protocell_defaults();  // epsilon_max 0.8
  bool known = false;
  EngineParams q = p;
  EXPECT_EQ(param_set(q, ParamId::kEpsilonMin, 0.9f, &known), ParamError::kEpsilonRange);
  EXPECT_EQ(q.epsilon_min, p.epsilon_min);
  // Written together, then validated once: consistent as a whole.
  EXPECT_EQ(param_write(q, ParamId::kEpsilonMin, 0.9f, &known), ParamError::kOk);
  EXPECT_EQ(param_write(q, ParamId::kEpsilonMax, 0.95f, &known), ParamError::kOk);
  EXPECT_EQ(validate(q), ParamError::kOk);
  EXPECT_EQ(param_write(q, ParamId::kKgaWindow, 2.5f, &known), ParamError::kKgaWindow) << "integers stay whole";
  EXPECT_EQ(q.kga_window, p.kga_window);
  EXPECT_EQ(param_write(q, static_cast<ParamId>(99), 1.0f, &known), ParamError::kOk);
  EXPECT_FALSE(known);
}

// ------------------------------------------ fidelity to the paper / 2015 code

TEST(RegionTree, EmptyRegionPredictsTheCurrentState) {
  // 2015 code: an untrained expert predicts S(t+1) = S(t). Predicting 0 made
  // the first error the whole reading (~1000 counts) and the first reward huge.
  auto f = std::make_unique<TreeFixture>();
  const float sm[] = {1234.0f, 40.0f};
  float pred[1] = {0.0f};
  f->tree.predict(0, sm, f->p.ridge, pred);
  EXPECT_FLOAT_EQ(pred[0], 1234.0f);
}

TEST(RegionTree, AQueryBeyondTheRegionsDataIsAnsweredAtItsEdge) {
  // A resting Protocell's region: the light sits at 1320 ± 1 count with the
  // LED off and its next reading is noise around the same level, so the
  // slope on light(t) is fitted on noise. One of the engine's own excursions
  // then asks this region about light(t) = 1790, 470 counts beyond anything
  // it holds; extrapolating that slope gave errors of hundreds of counts (582
  // in exp2, seed 2) and, as rewards τ steps later, woke the resting engine.
  auto f = std::make_unique<TreeFixture>(1000.0f, 1.0f);
  Prng prng(3);
  float lo = 4095.0f, hi = 0.0f;
  for (int i = 0; i < 60; ++i) {
    const float s_next = std::nearbyint(1320.0f + prng.gaussian());
    lo = std::min(lo, s_next);
    hi = std::max(hi, s_next);
    f->append(std::nearbyint(1320.0f + prng.gaussian()), 0.0f, s_next, 1.0f);
  }
  ASSERT_EQ(f->tree.count(), 1U);
  float pred[1] = {0.0f};
  const float far[] = {1790.0f, 0.0f};
  f->tree.predict(0, far, f->p.ridge, pred);
  EXPECT_GE(pred[0], lo);
  EXPECT_LE(pred[0], hi) << "a slope fitted on ±1 count of noise, taken 470 counts further";

  // A real slope: 41 readings spread evenly over 1000..2000 (mean 1500,
  // σ 296, so no sample can lie farther than 296 · √40 = 1 870 from the
  // mean). Within that bound the fitted slope is used, also a little past
  // the data; beyond it the prediction is the one at the data's edge.
  auto g = std::make_unique<TreeFixture>(1000.0f, 1.0f);
  for (int i = 0; i <= 40; ++i) {
    const float s = 1000.0f + 25.0f * static_cast<float>(i);
    g->append(s, 0.0f, 100.0f + 0.5f * s, 1.0f);
  }
  const float inside[] = {1500.0f, 0.0f}, past[] = {2500.0f, 0.0f};
  const float beyond[] = {4000.0f, 0.0f}, edge[] = {2000.0f, 0.0f};
  float at_inside[1] = {0.0f}, at_past[1] = {0.0f}, at_beyond[1] = {0.0f}, at_edge[1] = {0.0f};
  g->tree.predict(0, inside, g->p.ridge, at_inside);
  g->tree.predict(0, past, g->p.ridge, at_past);
  g->tree.predict(0, beyond, g->p.ridge, at_beyond);
  g->tree.predict(0, edge, g->p.ridge, at_edge);
  EXPECT_NEAR(at_inside[0], 850.0f, 1.0f);
  EXPECT_NEAR(at_past[0], 1350.0f, 1.0f);
  EXPECT_NEAR(at_edge[0], 1100.0f, 1.0f);
  EXPECT_FLOAT_EQ(at_beyond[0], at_edge[0]);
}

TEST(RegionTree, ALearnedLeafKeepsTheActionsItHasTried) {
  // A resting Protocell's dark region: the idle action (LED off) on 99 % of
  // steps, a probe at 40 % duty on every 100th. The leaf is learned (error
  // below τ2), so it gives up exemplars once the pool is full. Forgetting the
  // oldest first left it only the idle action within 600 steps of a probe:
  // every probe was then answered at the idle action's edge and erred by its
  // whole response. Now an action rarer than an even spread of the leaf's
  // actions would make it (beyond √3 σ of their mean) stays; the idle
  // exemplars still go oldest first and follow a changed world.
  auto f = std::make_unique<TreeFixture>(100000.0f, 5.0f);
  const float probe[] = {1320.0f, 40.0f}, idle[] = {1320.0f, 0.0f};
  float pred[1] = {0.0f};
  auto run = [&](int steps, float dark_next) {
    for (int i = 1; i <= steps; ++i) {
      const bool probing = i % 100 == 0 && i <= steps - 700;  // the last probe 700 appends back
      f->append(1320.0f, probing ? 40.0f : 0.0f, probing ? dark_next + 400.0f : dark_next, 1.0f);
    }
  };
  run(3000, 1320.0f);
  ASSERT_EQ(f->tree.count(), 1U);
  ASSERT_TRUE(f->tree.pool().full()) << "the leaf has been giving up exemplars";
  f->tree.predict(0, probe, f->p.ridge, pred);
  EXPECT_NEAR(pred[0], 1720.0f, 5.0f) << "the probe's response, 700 appends after the last probe";
  f->tree.predict(0, idle, f->p.ridge, pred);
  EXPECT_NEAR(pred[0], 1320.0f, 1.0f);
  run(3000, 1360.0f);  // the room brightens: the idle reading moves by 40 counts
  f->tree.predict(0, idle, f->p.ridge, pred);
  EXPECT_NEAR(pred[0], 1360.0f, 3.0f) << "the idle exemplars of the old room are forgotten";

  // Actions spread evenly over the range: none is rare, so the leaf forgets
  // its oldest, and a changed response is learned whole once the pool has
  // turned over.
  auto g = std::make_unique<TreeFixture>(100000.0f, 5.0f);
  for (int i = 0; i < 3000; ++i) {
    const float m = static_cast<float>(i % 100);
    g->append(1320.0f, m, 1000.0f + 10.0f * m, 1.0f);
  }
  for (int i = 0; i < 700; ++i) {
    const float m = static_cast<float>(i % 100);
    g->append(1320.0f, m, 1100.0f + 10.0f * m, 1.0f);
  }
  const float mid[] = {1320.0f, 50.0f}, top[] = {1320.0f, 99.0f};
  g->tree.predict(0, mid, g->p.ridge, pred);
  EXPECT_NEAR(pred[0], 1600.0f, 1.0f);
  g->tree.predict(0, top, g->p.ridge, pred);
  EXPECT_NEAR(pred[0], 2090.0f, 1.0f) << "no exemplar of the old response is left at the range's edge";
}

TEST(LinearModel, NarrowRegionKeepsItsSlope) {
  // A region 2 % of the input range wide (normalised x in [0.90, 0.92]) with
  // slope 3200 counts per unit and noise σ = 2: the default ridge must not
  // flatten it, and the residual must be the noise.
  constexpr uint8_t F = 2, O = 1;
  float st[linear_model::stats_size(F, O)];
  linear_model::clear(st, F, O);
  Prng prng(11);
  float xs[300], ys[300];
  for (int i = 0; i < 300; ++i) {
    xs[i] = prng.uniform(0.90f, 0.92f);
    ys[i] = 400.0f + 3200.0f * xs[i] + 2.0f * prng.gaussian();
    const float x[] = {1.0f, xs[i]}, y[] = {ys[i]};
    linear_model::accumulate(st, F, O, x, y, 1.0f);
  }
  float w[F * O];
  ASSERT_TRUE(linear_model::solve(st, F, O, EngineParams::protocell_defaults().ridge, w));
  EXPECT_NEAR(w[1], 3200.0f, 0.05f * 3200.0f);
  float sq = 0.0f;
  for (int i = 0; i < 300; ++i) {
    const float x[] = {1.0f, xs[i]};
    float p[1];
    linear_model::predict(w, F, O, x, p);
    sq += (ys[i] - p[0]) * (ys[i] - p[0]);
  }
  EXPECT_LT(std::sqrt(sq / 300.0f), 2.0f * 1.1f) << "RMS residual should be the noise";
}

namespace {
// Two leaves split at M = 50; the left one is pure noise (its cuts explain
// nothing), the right one a clean step at M = 75.
void two_leaves_one_useless(TreeFixture& f, Prng& prng) {
  for (int i = 0; i < 100; ++i) {
    const float m = prng.uniform(0.0f, 100.0f);
    f.append(0.0f, m, m < 50.0f ? 100.0f : 3000.0f, 50.0f);
  }
  ASSERT_EQ(f.tree.split(0, f.p, SplitSearch::kExactSweep, f.prng, 100), SplitOutcome::kSplit);
  for (int i = 0; i < 200; ++i) {
    const float m = prng.uniform(0.0f, 100.0f);
    const float s_next = m < 50.0f ? 100.0f + 30.0f * prng.gaussian() : (m < 75.0f ? 2000.0f : 3500.0f);
    f.append(0.0f, m, s_next, 50.0f);
  }
}
}  // namespace

TEST(RegionTree, RetractionLocksOnlyTheRegionThatFailed) {
  // 2015 code: a cancelled split locks that expert alone; before, one
  // retraction stopped splitting in the whole engine.
  auto f = std::make_unique<TreeFixture>(10.0f, 1.0f);
  f->p.split_quality_threshold = 0.3f;
  f->p.split_lock_steps = 250;
  Prng prng(3);
  two_leaves_one_useless(*f, prng);
  const Region& root = f->tree.region(0);
  const uint8_t noisy = root.left, clean = root.right;
  ASSERT_TRUE(f->tree.wants_split(noisy, f->p, 300));
  EXPECT_EQ(f->tree.split(noisy, f->p, SplitSearch::kExactSweep, f->prng, 300), SplitOutcome::kRetracted);
  EXPECT_FALSE(f->tree.wants_split(noisy, f->p, 301)) << "the failed region is locked";
  EXPECT_FALSE(f->tree.wants_split(noisy, f->p, 550));
  EXPECT_TRUE(f->tree.wants_split(noisy, f->p, 551)) << "for split_lock_steps only";
  ASSERT_TRUE(f->tree.wants_split(clean, f->p, 301)) << "the other region is not";
  EXPECT_EQ(f->tree.split(clean, f->p, SplitSearch::kExactSweep, f->prng, 301), SplitOutcome::kSplit);
}

TEST(RegionTree, SplitLockSurvivesAWrapOfTheStepCounter) {
  auto f = std::make_unique<TreeFixture>(10.0f, 1.0f);
  f->p.split_quality_threshold = 0.3f;
  f->p.split_lock_steps = 250;
  Prng prng(3);
  two_leaves_one_useless(*f, prng);
  const uint8_t noisy = f->tree.region(0).left;
  const uint32_t near_wrap = 0xFFFFFFF0U;
  EXPECT_EQ(f->tree.split(noisy, f->p, SplitSearch::kExactSweep, f->prng, near_wrap), SplitOutcome::kRetracted);
  EXPECT_FALSE(f->tree.wants_split(noisy, f->p, 5U)) << "21 steps later, after the wrap: still locked";
  EXPECT_TRUE(f->tree.wants_split(noisy, f->p, near_wrap + 251U));
}

TEST(RegionTree, ChildMustExplainHalfOfWhatItsParentsSplitDid) {
  auto f = std::make_unique<TreeFixture>(10.0f, 1.0f);
  f->p.split_quality_threshold = 0.0f;  // only the region's own bar can refuse
  Prng prng(3);
  two_leaves_one_useless(*f, prng);
  const Region& root = f->tree.region(0);
  const Region& left = f->tree.region(root.left);
  EXPECT_GT(left.split_quality_bar, 0.45f) << "the first split explained almost everything";
  EXPECT_FLOAT_EQ(left.split_quality_bar, f->tree.region(root.right).split_quality_bar);
  // The noisy half's best cut explains something, but far less than its bar.
  uint32_t scratch[600];
  Prng probe(1);
  const SplitCandidate cut =
      Splitter::find(f->tree.pool(), left.exemplars, scratch, 600, 3, SplitSearch::kExactSweep, probe);
  ASSERT_TRUE(cut.found);
  EXPECT_GT(cut.quality(), 0.0f);
  EXPECT_LT(cut.quality(), left.split_quality_bar);
  EXPECT_EQ(f->tree.split(root.left, f->p, SplitSearch::kExactSweep, f->prng, 300), SplitOutcome::kRetracted);
}

TEST(RegionTree, ExperienceCountsBeyondWhatThePoolHolds) {
  // τ1 larger than the whole pool: the region still splits once it has seen
  // more than τ1 exemplars (it keeps the most recent ones).
  cbla_test::Memory<EngineStorage<1, 1, 15, 64, 16, 40>> mem;
  RegionTree tree;
  EngineParams p = EngineParams::protocell_defaults();
  p.split_threshold = 100.0f;
  p.split_error_threshold = 1.0f;
  ASSERT_TRUE(tree.init(led_spec(), mem.get(), p, 0));
  Prng prng(4);
  for (int i = 0; i < 101; ++i) {
    const float m = prng.uniform(0.0f, 100.0f);
    const float sv[] = {0.0f}, mv[] = {m}, nv[] = {m < 50.0f ? 100.0f : 3000.0f};
    tree.append(0, sv, mv, nv, 50.0f, p);
    if (i == 99) {
      EXPECT_FALSE(tree.wants_split(0, p, i)) << "N = 100 is not > τ1";
    }
  }
  EXPECT_EQ(tree.region(0).exemplars.count, 64);
  EXPECT_TRUE(tree.wants_split(0, p, 101));
  EXPECT_EQ(tree.split(0, p, SplitSearch::kExactSweep, prng, 101), SplitOutcome::kSplit);
}

namespace {

// 400 exemplars of S = [a, b], M with S(t+1) from `next` (prng, s0, m).
template <typename Next>
SplitCandidate cut_of(const NodeSpec& spec, Next next) {
  static int16_t values[400 * 5];
  static uint16_t links[400];
  static uint32_t scratch[400];
  ExemplarPool pool;
  EXPECT_TRUE(pool.init(spec, values, links, 400));
  ExemplarList all;
  Prng prng(8);
  for (int i = 0; i < 400; ++i) {
    const float s0 = prng.uniform(-100.0f, 100.0f);
    const float m = prng.uniform(0.0f, 100.0f);
    const float s[] = {s0, 2000.0f};
    const float mv[] = {m};
    float out[2];
    next(prng, s0, m, out);
    pool.push_back(all, pool.store(s, mv, out));
  }
  return Splitter::find(pool, all, scratch, 400, 4, SplitSearch::kExactSweep, prng);
}

}  // namespace

TEST(Splitter, OutputsAreMeasuredInUnitsOfTheirRanges) {
  // Both outputs step by 100 raw units, `a` at M = 50, `b` at S0 = 0. In raw
  // units the two cuts tie; `a` is an accelerometer (range 1024) and `b` IR
  // counts (range 4096), so `a`'s step is four times larger in its range and
  // the cut on M must win.
  NodeSpec spec;
  spec.n_s = 2;
  spec.n_m = 1;
  spec.s[0] = {"accel", -512.0f, 511.0f};
  spec.s[1] = {"ir", 0.0f, 4095.0f};
  spec.m[0] = {"m", 0.0f, 100.0f};
  const SplitCandidate c = cut_of(spec, [](Prng& prng, float s0, float m, float* out) {
    out[0] = (m < 50.0f ? 0.0f : 100.0f) + prng.gaussian();
    out[1] = 2000.0f + (s0 < 0.0f ? 0.0f : 100.0f) + prng.gaussian();
  });
  ASSERT_TRUE(c.found);
  EXPECT_EQ(c.dim, 2) << "cut on M";
  EXPECT_NEAR(c.value, 50.0f, 3.0f);
}

TEST(Splitter, AnOutputThatBarelyVariesCannotDecideTheCut) {
  // The empty room: `ir` moves by 8 counts with S0 and is otherwise steady
  // (noise 1), perfectly predictable but tiny; `light` steps by 400 counts at
  // M = 50 under noise 200. Measured against each output's own variance, the
  // IR step explains 94 % and the light step 50 %, and a cut on S0 won (the
  // Protocell's tree split on IR noise in an empty room and ran out of
  // regions). In the outputs' common range the light's step is what matters.
  NodeSpec spec;
  spec.n_s = 2;
  spec.n_m = 1;
  spec.s[0] = {"light", 0.0f, 4095.0f};
  spec.s[1] = {"ir", 0.0f, 4095.0f};
  spec.m[0] = {"m", 0.0f, 100.0f};
  const SplitCandidate c = cut_of(spec, [](Prng& prng, float s0, float m, float* out) {
    out[0] = 1500.0f + (m < 50.0f ? 0.0f : 400.0f) + 200.0f * prng.gaussian();
    out[1] = 300.0f + (s0 < 0.0f ? 0.0f : 8.0f) + prng.gaussian();
  });
  ASSERT_TRUE(c.found);
  EXPECT_EQ(c.dim, 2) << "cut on M";
  EXPECT_NEAR(c.value, 50.0f, 5.0f);
  EXPECT_GT(c.quality(), 0.3f);
}

TEST(RegionTreeDeathTest, ABadRegionIdIsABrokenInvariantNotTheRoot) {
  // Before, region(200) quietly returned the root; now the program stops
  // with the condition, as on the board (a trap, then the watchdog).
  auto f = std::make_unique<TreeFixture>();
  EXPECT_DEATH((void)f->tree.region(200), "invariant failed: id < mem_.region_capacity");
}

// The ranges in proto/cbla.proto (kParamRows) are the ones the engine
// enforces: just outside a bound is refused and changes nothing, the bound
// itself (when inclusive) is accepted unless a rule between two parameters
// refuses it.
TEST(Params, SchemaRangesAreTheEnginesRanges) {
  const auto between_params = [](ParamError e) {
    return e == ParamError::kEpsilonRange || e == ParamError::kEpsilonValueRange || e == ParamError::kIdleThresholds;
  };
  int bounds_checked = 0;
  for (const ParamRow& row : kParamRows) {
    const float step = row.type == ParamType::kReal ? 1e-3f * (1.0f + std::fabs(row.max)) : 1.0f;
    struct Probe {
      bool has;
      float bound;
      bool exclusive;
      float outside;
    };
    const Probe probes[] = {{row.has_min, row.min, row.min_exclusive, row.min - step},
                            {row.has_max, row.max, row.max_exclusive, row.max + step}};
    for (const Probe& probe : probes) {
      if (!probe.has) continue;
      ++bounds_checked;
      EngineParams p = EngineParams::tentacle_defaults();
      const EngineParams before = p;
      bool known = false;
      const ParamError outside = param_set(p, row.id, probe.outside, &known);
      EXPECT_TRUE(known);
      EXPECT_NE(outside, ParamError::kOk) << row.name << " = " << probe.outside;
      EXPECT_EQ(std::memcmp(&p, &before, sizeof(p)), 0) << row.name;
      const ParamError at = param_set(p, row.id, probe.bound, &known);
      if (probe.exclusive) {
        EXPECT_NE(at, ParamError::kOk) << row.name << " = " << probe.bound << " (open bound)";
      } else {
        EXPECT_TRUE(at == ParamError::kOk || between_params(at)) << row.name << " = " << probe.bound;
      }
    }
  }
  EXPECT_GE(bounds_checked, 28);
  EXPECT_STREQ(describe(ParamError::kKgaWindow), "kga_window: an integer in [1, 16]");
  EXPECT_EQ(param_of(ParamError::kKgaWindow), ParamId::kKgaWindow);
  EXPECT_EQ(param_of(ParamError::kKgaWindowCapacity), ParamId::kKgaWindow);
  EXPECT_EQ(param_of(ParamError::kKgaDelayCapacity), ParamId::kKgaDelay);
  EXPECT_EQ(param_of(ParamError::kEpsilonRange), ParamId::kEpsilonMax);
  EXPECT_EQ(param_row(static_cast<ParamId>(0)), nullptr);
  EXPECT_EQ(param_row(static_cast<ParamId>(kParamCount + 1U)), nullptr);
}

TEST(Params, AWindowWithinTheSchemaButAboveTheRingsIsRefusedNamingTheCapacity) {
  // kga_window 5 is inside the schema's [1, 16] but a Tentacle's rings hold 4:
  // the refusal must not answer with the schema's range, which 5 is in.
  auto mem = std::make_unique<cbla_test::Memory<TentacleStorage>>();
  Engine e;
  EngineParams p = EngineParams::tentacle_defaults();
  ASSERT_TRUE(e.init(cbla_test::led_spec(), p, mem->get(), EngineOptions{}));
  p.kga_window = TentacleStorage::kKgaWindow + 1U;
  EXPECT_EQ(validate(p), ParamError::kOk);
  EXPECT_EQ(e.check(p), ParamError::kKgaWindowCapacity);
  EXPECT_EQ(e.set_params(p), ParamError::kKgaWindowCapacity);
  EXPECT_NE(std::strstr(describe(e.check(p)), "4 (Tentacle)"), nullptr) << describe(e.check(p));
  p = EngineParams::tentacle_defaults();
  p.kga_delay = TentacleStorage::kKgaDelay + 1U;
  EXPECT_EQ(e.check(p), ParamError::kKgaDelayCapacity);
  EXPECT_NE(std::strstr(describe(e.check(p)), "6 (Tentacle)"), nullptr) << describe(e.check(p));
  // Both reasons fit the ConfigReply's reason_text (48 bytes, proto/cbla.options).
  EXPECT_LE(std::strlen(describe(ParamError::kKgaWindowCapacity)), 48U);
  EXPECT_LE(std::strlen(describe(ParamError::kKgaDelayCapacity)), 48U);
}
