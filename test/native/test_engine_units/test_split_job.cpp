// Region splits as resumable jobs (RegionTree::start_split / continue_split,
// Engine::work): the same split however the work is sliced, each child's
// statistics from integer sums equal to a float refit, and the
// leaves along M (RegionTree::slices) equal to find_leaf's.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <memory>
#include <vector>

#include "../support/engine_test_support.h"
#include "cbla/engine.h"
#include "cbla/prng.h"
#include "cbla/region_tree.h"

using namespace cbla;

namespace {

// Two sensors with ranges that do not start on a fixed-point step (so the
// refit's offset terms matter), one actuator.
NodeSpec offset_spec() {
  NodeSpec spec;
  spec.n_s = 2;
  spec.n_m = 1;
  spec.s[0] = {"tilt", -512.3f, 511.7f};
  spec.s[1] = {"light", 0.0f, 4095.0f};
  spec.m[0] = {"duty", 0.0f, 100.0f};
  return spec;
}

using OffsetStorage = EngineStorage<2, 1, 15, 400, 16, 40>;

struct Tree {
  cbla_test::Memory<OffsetStorage> mem;
  RegionTree tree;
  EngineParams p = EngineParams::protocell_defaults();
  Tree() {
    p.split_threshold = 1000.0f;  // nothing splits while the test fills the root
    p.split_quality_threshold = 0.0f;
    EXPECT_TRUE(tree.init(offset_spec(), mem.get(), p, 0));
  }
  // 300 exemplars: S(t+1) steps with M at 60 and leans with the tilt.
  void fill(uint64_t seed) {
    Prng prng(seed);
    for (int i = 0; i < 300; ++i) {
      const float s[] = {prng.uniform(-512.0f, 511.0f), prng.uniform(0.0f, 4095.0f)};
      const float m[] = {prng.uniform(0.0f, 100.0f)};
      const float next[] = {s[0] * 0.5f + 3.0f * prng.gaussian(), (m[0] < 60.0f ? 500.0f : 2500.0f) + s[0]};
      const float sm[] = {s[0], s[1], m[0]};
      tree.append(tree.find_leaf(sm), s, m, next, 100.0f, p);
    }
  }
};

std::vector<float> weights_of(const RegionTree& tree, uint8_t id, float ridge) {
  std::vector<float> w(kMaxFeatures * kMaxSensors, 0.0f);
  EXPECT_TRUE(tree.weights(id, ridge, w.data()));
  return w;
}

}  // namespace

TEST(SplitJob, SlicedSplitGivesTheTreeOfOneWholeSplit) {
  auto whole = std::make_unique<Tree>();
  auto sliced = std::make_unique<Tree>();
  whole->fill(4);
  sliced->fill(4);
  Prng prng_a(1), prng_b(1);
  ASSERT_EQ(whole->tree.split(0, whole->p, SplitSearch::kExactSweep, prng_a, 7), SplitOutcome::kSplit);

  uint32_t budget = 3000;
  SplitOutcome outcome = sliced->tree.start_split(0, sliced->p, SplitSearch::kExactSweep, prng_b, 7, &budget);
  int slices = 1;
  while (sliced->tree.split_pending()) {
    EXPECT_EQ(outcome, SplitOutcome::kNone);
    EXPECT_EQ(sliced->tree.count(), 1) << "the tree stays as it was until the split commits";
    budget = 3000;
    outcome = sliced->tree.continue_split(sliced->p, &budget);
    ++slices;
  }
  EXPECT_EQ(outcome, SplitOutcome::kSplit);
  EXPECT_GT(slices, 20) << "a 300-exemplar split is far more than 3000 units of work";

  const Region& a = whole->tree.region(0);
  const Region& b = sliced->tree.region(0);
  EXPECT_EQ(a.split_dim, b.split_dim);
  EXPECT_EQ(a.split_value, b.split_value);
  for (uint8_t child : {a.left, a.right}) {
    EXPECT_EQ(whole->tree.region(child).exemplars.count, sliced->tree.region(child).exemplars.count);
    EXPECT_EQ(weights_of(whole->tree, child, 1e-3f), weights_of(sliced->tree, child, 1e-3f)) << "child " << +child;
  }
}

TEST(SplitJob, SmallerChildStatisticsFromIntegerSumsEqualAFloatRefit) {
  auto t = std::make_unique<Tree>();
  t->fill(8);
  Prng prng(2);
  ASSERT_EQ(t->tree.split(0, t->p, SplitSearch::kExactSweep, prng, 1), SplitOutcome::kSplit);
  const Region& root = t->tree.region(0);
  const uint8_t small =
      t->tree.region(root.left).exemplars.count < t->tree.region(root.right).exemplars.count ? root.left : root.right;
  const uint8_t big = small == root.left ? root.right : root.left;
  // Predictions of both children at points of their own halves, from the
  // split's statistics and from a float refit of each child.
  Prng points(12);
  float sm[20][3];
  float before[20][2];
  for (int i = 0; i < 20; ++i) {
    sm[i][0] = points.uniform(-512.0f, 511.0f);
    sm[i][1] = points.uniform(0.0f, 4095.0f);
    sm[i][2] = points.uniform(0.0f, 100.0f);
    t->tree.predict(t->tree.find_leaf(sm[i]), sm[i], 1e-3f, before[i]);
  }
  t->tree.refit(small);  // float accumulation over the child's exemplars
  t->tree.refit(big);
  int in_small = 0;
  for (int i = 0; i < 20; ++i) {
    float after[2];
    const uint8_t leaf = t->tree.find_leaf(sm[i]);
    if (leaf == small) ++in_small;
    t->tree.predict(leaf, sm[i], 1e-3f, after);
    for (int o = 0; o < 2; ++o) EXPECT_NEAR(before[i][o], after[o], 0.05f + 1e-4f * std::fabs(after[o])) << i;
  }
  EXPECT_GT(in_small, 0);
  EXPECT_LT(in_small, 20);
}

TEST(SplitJob, ALargerChildFarNarrowerThanItsParentKeepsItsModel) {
  // 210 exemplars of a resting node (light 1323 ± 1 count, LED off, the next
  // light following the light by 0.8) and 90 of an active one (LED 60-100 %,
  // light 1500-2600): the cut separates them, and the resting side, the
  // larger, is a thousand times narrower in light than the parent. Its
  // statistics taken as parent − smaller kept almost nothing of its spread.
  auto t = std::make_unique<Tree>();
  Prng prng(17);
  float light = 1323.0f;
  for (int i = 0; i < 300; ++i) {
    const bool rest = i % 10 < 7;
    const float m[] = {rest ? 0.0f : prng.uniform(60.0f, 100.0f)};
    const float s[] = {prng.uniform(-2.0f, 2.0f), rest ? light : prng.uniform(1500.0f, 2600.0f)};
    const float next_light =
        rest ? 1323.0f + 0.8f * (light - 1323.0f) + 1.1f * prng.gaussian() : 1400.0f + 12.0f * m[0];
    const float next[] = {s[0], next_light};
    if (rest) light = next_light;
    const float sm[] = {s[0], s[1], m[0]};
    t->tree.append(t->tree.find_leaf(sm), s, m, next, 100.0f, t->p);
  }
  Prng cut(3);
  ASSERT_EQ(t->tree.split(0, t->p, SplitSearch::kExactSweep, cut, 1), SplitOutcome::kSplit);
  const float at_rest[] = {0.0f, 1326.0f, 0.0f};
  const uint8_t leaf = t->tree.find_leaf(at_rest);
  ASSERT_EQ(t->tree.region(leaf).exemplars.count, 210U) << "the cut separates the resting side, the larger child";
  float from_split[2], refitted[2];
  t->tree.predict(leaf, at_rest, 1e-3f, from_split);
  const std::vector<float> w_split = weights_of(t->tree, leaf, 1e-3f);
  EXPECT_NEAR(w_split[2 * 2 + 1] / 4095.0f, 0.8f, 0.2f) << "the light's slope per count from the split's statistics";
  t->tree.refit(leaf);
  t->tree.predict(leaf, at_rest, 1e-3f, refitted);
  EXPECT_NEAR(from_split[1], 1323.0f + 0.8f * 3.0f, 3.0f);
  EXPECT_NEAR(from_split[1], refitted[1], 0.5f);
  // The light's slope (per count; row 2 of the weights: bias, tilt, light).
  const std::vector<float> w = weights_of(t->tree, leaf, 1e-3f);
  EXPECT_NEAR(w[2 * 2 + 1] / 4095.0f, 0.8f, 0.2f) << "the light's slope per count after a float refit";
}

TEST(SplitJob, EngineWithABudgetLearnsWhatTheWholeSplitEngineLearns) {
  // Two engines on the same stream of states: one splits inside learn(), the
  // other in slices of work() between steps; both choose the same actions.
  const NodeSpec spec = cbla_test::led_spec();
  auto mem_a = std::make_unique<cbla_test::Memory<cbla_test::SmallStorage>>();
  auto mem_b = std::make_unique<cbla_test::Memory<cbla_test::SmallStorage>>();
  EngineParams p = EngineParams::protocell_defaults();
  p.split_threshold = 40.0f;
  p.split_error_threshold = 10.0f;  // below the stream's noise (15): it keeps splitting
  EngineOptions whole_opt;
  whole_opt.seed = 3;
  EngineOptions sliced_opt = whole_opt;
  sliced_opt.split_budget = 20000;
  Engine whole, sliced;
  ASSERT_TRUE(whole.init(spec, p, mem_a->get(), whole_opt));
  ASSERT_TRUE(sliced.init(spec, p, mem_b->get(), sliced_opt));
  float candidates[101];
  const uint16_t n = grid_candidates(0.0f, 100.0f, 101, candidates, 101);
  const float idle[] = {0.0f};
  Prng noise(11);
  float s[] = {0.0f};
  whole.start(s);
  sliced.start(s);
  uint32_t pending_after_learn = 0, splits_reported = 0, work_calls_finishing = 0;
  for (int t = 0; t < 3000; ++t) {
    float m_a[1], m_b[1];
    ASSERT_TRUE(whole.select(candidates, n, idle, m_a));
    ASSERT_TRUE(sliced.select(candidates, n, idle, m_b));
    ASSERT_EQ(m_a[0], m_b[0]) << "step " << t;
    s[0] = (m_a[0] < 50.0f ? 30.0f * m_a[0] : 1500.0f + 5.0f * m_a[0]) + 15.0f * noise.gaussian();
    StepRecord rec_a, rec_b;
    ASSERT_TRUE(whole.learn(s, &rec_a));
    ASSERT_TRUE(sliced.learn(s, &rec_b));
    if (rec_b.split != SplitOutcome::kNone) ++splits_reported;
    if (sliced.split_pending()) ++pending_after_learn;
    for (int k = 0; k < 16 && sliced.split_pending(); ++k) {
      if (sliced.work() != SplitOutcome::kNone) ++work_calls_finishing;
    }
  }
  EXPECT_GE(whole.split_count(), 3U);
  EXPECT_EQ(whole.split_count(), sliced.split_count());
  EXPECT_GE(pending_after_learn, whole.split_count()) << "learn() only starts a split when it has a budget";
  EXPECT_EQ(work_calls_finishing, pending_after_learn) << "work() finished every one";
  EXPECT_GE(splits_reported + 1U, work_calls_finishing) << "each is reported with the next step";
}

TEST(RegionTree, SlicesAlongMGiveFindLeafsLeaves) {
  auto t = std::make_unique<Tree>();
  t->p.split_threshold = 30.0f;
  t->p.split_threshold_growth = 1.0f;
  t->p.split_error_threshold = 0.0f;
  t->p.split_lock_steps = 0;
  Prng prng(5);
  for (uint32_t i = 0; i < 3000; ++i) {
    const float s[] = {prng.uniform(-512.0f, 511.0f), prng.uniform(0.0f, 4095.0f)};
    const float m[] = {prng.uniform(0.0f, 100.0f)};
    const float next[] = {s[0] * (m[0] < 30.0f ? 0.2f : 0.9f), (m[0] < 60.0f ? 500.0f : 2500.0f) + s[1] * 0.1f};
    const float sm[] = {s[0], s[1], m[0]};
    const uint8_t leaf = t->tree.find_leaf(sm);
    t->tree.append(leaf, s, m, next, 100.0f, t->p);
    if (t->tree.wants_split(leaf, t->p, i)) t->tree.split(leaf, t->p, SplitSearch::kExactSweep, prng, i);
  }
  ASSERT_GE(t->tree.count(), 5) << "a tree split along S and M";
  bool split_on_s = false, split_on_m = false;
  for (uint8_t id = 0; id < t->tree.capacity(); ++id) {
    if (!t->tree.valid(id) || t->tree.region(id).is_leaf()) continue;
    (t->tree.region(id).split_dim == 2 ? split_on_m : split_on_s) = true;
  }
  ASSERT_TRUE(split_on_s && split_on_m);
  for (int trial = 0; trial < 200; ++trial) {
    float sm[] = {prng.uniform(-512.0f, 511.0f), prng.uniform(0.0f, 4095.0f), 0.0f};
    RegionTree::Slice slices[kMaxRegions];
    const uint8_t k = t->tree.slices(sm, 2, slices, kMaxRegions);
    ASSERT_GE(k, 1);
    for (int c = -2; c <= 102; ++c) {
      sm[2] = c == -2 ? -0.0f : static_cast<float>(c) + 0.25f * static_cast<float>(trial % 4);
      const int64_t key = RegionTree::key(sm[2]);
      int found = -1;
      for (uint8_t i = 0; i < k; ++i) {
        if (key >= slices[i].lo && key < slices[i].hi) {
          EXPECT_EQ(found, -1) << "slices overlap";
          found = slices[i].leaf;
        }
      }
      EXPECT_EQ(found, t->tree.find_leaf(sm)) << "m = " << sm[2];
    }
  }
}

TEST(RegionTree, KeyOrdersFloatsAsFloatComparisonDoes) {
  const float values[] = {-INFINITY, -1e30f, -2.5f, -1e-40f, -0.0f, 0.0f, 1e-40f, 1.0f, 1.0000001f, 3e38f, INFINITY};
  for (float a : values) {
    for (float b : values) EXPECT_EQ(RegionTree::key(a) < RegionTree::key(b), a < b) << a << " < " << b;
  }
  EXPECT_FALSE(RegionTree::key(NAN) < RegionTree::key(1.0f)) << "NaN < v is false";
}
