// Behaviour of a whole engine on a synthetic LED → light environment whose
// noise grows with brightness (the pattern of the paper's Figures 9-11).
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "../support/engine_test_support.h"
#include "cbla/engine.h"

using namespace cbla;

namespace {

class LedEnvironment : public Node {
 public:
  explicit LedEnvironment(uint64_t seed) : prng_(seed, 99) { spec_ = cbla_test::led_spec(); }
  const NodeSpec& spec() const override { return spec_; }
  uint16_t possible_actions(const float*, float* out, uint16_t max) override {
    return grid_candidates(0.0f, 100.0f, 101, out, max);
  }
  void idle_action(float* m) const override { m[0] = 0.0f; }
  void actuate(const float* m) override { led_ = m[0]; }
  void report(float* s) override {
    // Brighter LED: more light and much more noise (σ from ~1 to ~80 counts).
    const float sigma = 1.0f + 0.008f * led_ * led_;
    s[0] = 300.0f + 30.0f * led_ + sigma * prng_.gaussian();
  }

 private:
  NodeSpec spec_;
  Prng prng_;
  float led_ = 0.0f;
};

struct EngineRun {
  std::vector<StepRecord> records;
  std::vector<RegionSnapshot> leaves;
};

EngineRun run_engine(uint64_t seed, int steps, Policy policy = Policy::kCbla) {
  auto mem = std::make_unique<cbla_test::Memory<cbla_test::SmallStorage>>();
  EngineParams p = EngineParams::protocell_defaults();
  p.idle_enabled = false;
  Engine engine;
  EngineOptions opt;
  opt.seed = seed;
  opt.policy = policy;
  LedEnvironment env(seed);
  const char* why = nullptr;
  EXPECT_TRUE(engine.init(env.spec(), p, mem->get(), opt, &why)) << (why ? why : "");
  const float s0[] = {300.0f};
  engine.start(s0);
  EngineRun run;
  for (int i = 0; i < steps; ++i) {
    StepRecord rec;
    EXPECT_TRUE(engine.step(env, &rec));
    run.records.push_back(rec);
  }
  for (uint8_t id = 0; id < engine.tree().capacity(); ++id) {
    RegionSnapshot snap;
    if (engine.snapshot(id, &snap) && snap.leaf) run.leaves.push_back(snap);
  }
  return run;
}

double mean_action(const EngineRun& r, size_t from, size_t to) {
  double sum = 0;
  for (size_t i = from; i < to; ++i) sum += static_cast<double>(r.records[i].m[0]);
  return sum / static_cast<double>(to - from);
}

}  // namespace

TEST(EngineBehaviour, ExploresLowNoiseFirstAndSplitsByNoise) {
  int passed = 0;
  const int seeds = 10;
  for (int seed = 1; seed <= seeds; ++seed) {
    const int steps = 2500;
    const EngineRun run = run_engine(static_cast<uint64_t>(seed), steps);
    // Until the root has seen τ1 = 100 exemplars there is one region and
    // every candidate ties, so choices are uniform; after the first split the
    // engine should prefer the dim, predictable half.
    const double early = mean_action(run, 200, 1000);
    const double uniform_start = mean_action(run, 0, 95);
    // The leaf that holds the dimmest actions.
    const RegionSnapshot* low = nullptr;
    float low_error = 1e30f;
    for (const RegionSnapshot& leaf : run.leaves) low_error = std::min(low_error, leaf.mean_error);
    std::vector<float> leaf_errors;
    const uint8_t final_regions = run.records.back().region_count;
    // Find the leaf the engine uses for LED = 0 in the final records.
    for (auto it = run.records.rbegin(); it != run.records.rend(); ++it) {
      if (it->m[0] <= 10.0f) {
        for (const RegionSnapshot& leaf : run.leaves)
          if (leaf.id == it->region) low = &leaf;
        break;
      }
    }
    const bool ok = early < 42.0 && uniform_start > 40.0 && final_regions >= 3 && low != nullptr &&
                    low->mean_error <= low_error + 1e-3f;
    if (!ok) {
      ADD_FAILURE() << "seed " << seed << ": early " << early << " start " << uniform_start << " regions "
                    << int(final_regions) << " low-region error " << (low ? low->mean_error : -1.0f) << " lowest "
                    << low_error;
    }
    passed += ok;
  }
  EXPECT_GE(passed, seeds - 1) << "at most one seed may miss";
}

TEST(EngineBehaviour, SameSeedReproducesRunBitForBit) {
  const EngineRun a = run_engine(77, 600);
  const EngineRun b = run_engine(77, 600);
  const EngineRun c = run_engine(78, 600);
  ASSERT_EQ(a.records.size(), b.records.size());
  int differ = 0;
  for (size_t i = 0; i < a.records.size(); ++i) {
    EXPECT_EQ(std::memcmp(&a.records[i].m, &b.records[i].m, sizeof(a.records[i].m)), 0);
    EXPECT_EQ(a.records[i].error, b.records[i].error);
    differ += a.records[i].m[0] != c.records[i].m[0];
  }
  EXPECT_GT(differ, 100) << "another seed gives another run";
}

TEST(EngineBehaviour, InputsOutsideRangeAreClampedAndCounted) {
  auto mem = std::make_unique<cbla_test::Memory<cbla_test::SmallStorage>>();
  Engine engine;
  ASSERT_TRUE(engine.init(cbla_test::led_spec(), EngineParams::protocell_defaults(), mem->get(), EngineOptions{}));
  const float s0[] = {NAN};
  engine.start(s0);
  const float cands[] = {0.0f, 50.0f};
  float m[1];
  ASSERT_TRUE(engine.select(cands, 2, nullptr, m));
  const float s1[] = {1e9f};
  StepRecord rec;
  ASSERT_TRUE(engine.learn(s1, &rec));
  EXPECT_EQ(engine.counters().inputs_clamped, 2U);
  EXPECT_EQ(rec.s_next[0], 4095.0f);
  EXPECT_FALSE(engine.learn(s1, &rec)) << "learn without select is refused";
  EXPECT_EQ(engine.counters().bad_calls, 1U);
}

TEST(EngineBehaviour, InitRejectsParamsBeyondMemoryWithReason) {
  auto mem = std::make_unique<cbla_test::Memory<EngineStorage<1, 1, 15, 100, 4, 4>>>();
  Engine engine;
  EngineParams p = EngineParams::protocell_defaults();  // δ = 10 > window capacity 4
  const char* why = nullptr;
  EXPECT_FALSE(engine.init(cbla_test::led_spec(), p, mem->get(), EngineOptions{}, &why));
  ASSERT_NE(why, nullptr);
  EXPECT_NE(std::string(why).find("kga_window"), std::string::npos);
}

namespace {
// S(t+1) is pure noise, independent of S and M: every split attempt is
// useless and must be retracted, then splitting stays locked.
class NoiseNode : public Node {
 public:
  NoiseNode() : prng_(5, 1) { spec_ = cbla_test::led_spec(); }
  const NodeSpec& spec() const override { return spec_; }
  uint16_t possible_actions(const float*, float* out, uint16_t max) override {
    return grid_candidates(0.0f, 100.0f, 11, out, max);
  }
  void idle_action(float* m) const override { m[0] = 0.0f; }
  void actuate(const float*) override {}
  void report(float* s) override { s[0] = 2000.0f + 100.0f * prng_.gaussian(); }

 private:
  NodeSpec spec_;
  Prng prng_;
};

uint32_t retractions_after(uint16_t lock_steps, int steps) {
  auto mem = std::make_unique<cbla_test::Memory<cbla_test::SmallStorage>>();
  EngineParams p = EngineParams::protocell_defaults();
  p.split_threshold = 10.0f;
  p.split_error_threshold = 1.0f;
  p.split_quality_threshold = 0.5f;
  p.split_lock_steps = lock_steps;
  p.idle_enabled = false;
  NoiseNode node;
  Engine engine;
  EXPECT_TRUE(engine.init(node.spec(), p, mem->get(), EngineOptions{}));
  const float s0[] = {2000.0f};
  engine.start(s0);
  for (int i = 0; i < steps; ++i) EXPECT_TRUE(engine.step(node, nullptr));
  EXPECT_EQ(engine.tree().count(), 1) << "no useless split survives";
  return engine.tree().counters().retractions;
}
}  // namespace

TEST(EngineBehaviour, SplitIsLockedAfterARetraction) {
  // The root first holds 11 > τ1 = 10 exemplars after the append of step 10.
  // lock 50: attempts at steps 10, 61, 112, 163, 214, 265 → 6 retractions.
  EXPECT_EQ(retractions_after(50, 300), 6U);
  // lock 0: an attempt at every step from 10 to 299 → 290.
  EXPECT_EQ(retractions_after(0, 300), 290U);
}

TEST(EngineBehaviour, NewSplitThresholdRescalesTheWholeTree) {
  auto mem = std::make_unique<cbla_test::Memory<cbla_test::SmallStorage>>();
  EngineParams p = EngineParams::protocell_defaults();
  p.split_threshold = 10.0f;
  p.split_threshold_growth = 1.5f;
  p.idle_enabled = false;
  LedEnvironment env(3);
  Engine engine;
  ASSERT_TRUE(engine.init(env.spec(), p, mem->get(), EngineOptions{}));
  const float s0[] = {300.0f};
  engine.start(s0);
  for (int i = 0; i < 400 && engine.tree().count() < 3; ++i) ASSERT_TRUE(engine.step(env, nullptr));
  ASSERT_GE(engine.tree().count(), 3) << "the tree should have split";
  const float child_tau1 = engine.tree().region(engine.tree().region(0).left).tau1;
  EXPECT_FLOAT_EQ(child_tau1, 15.0f);  // 10 × growth 1.5
  p.split_threshold = 40.0f;
  ASSERT_EQ(engine.set_params(p), ParamError::kOk);
  EXPECT_FLOAT_EQ(engine.tree().region(0).tau1, 40.0f);
  EXPECT_FLOAT_EQ(engine.tree().region(engine.tree().region(0).left).tau1, 60.0f);
  p.kga_window = 0;  // rejected: nothing changes
  EXPECT_NE(engine.set_params(p), ParamError::kOk);
  EXPECT_FLOAT_EQ(engine.tree().region(0).tau1, 40.0f);
}
