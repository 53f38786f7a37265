// Virtual inputs (docs/engine.md, "Virtual inputs"): each input's value from
// a known actuator history, on the real Board with its real engines; the
// neighbours' activity and its staleness; the memory of both configurations.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <vector>

#include "board/board.h"

namespace {

// A Tentacle's actuator output as the activity values take it: its wires
// driven, in their range (rest none, left or right one of two, centre both).
float wires_driven(float motion) {
  const int m = static_cast<int>(motion);
  return m == 0 ? 0.0f : (m == 3 ? 1.0f : 0.5f);
}

// Scripted hardware: constant sensors; the LED's duty as each Tentacle
// sample of the period saw it (read_accel of Tentacle 0 is called by the
// board's Tentacle sampling only).
class ScriptHal final : public board::Hal {
 public:
  struct Sample {
    uint64_t t_us;
    float led;
  };
  uint64_t t_us = 0;
  float led = 0.0f;
  std::vector<Sample> samples;
  uint64_t now_us() override { return t_us; }
  uint16_t read_ambient_light() override { return 400; }
  uint16_t read_ir() override { return 300; }
  void set_led_duty(float d) override { led = d; }
  void set_sma(uint8_t, uint8_t, bool) override {}
  bool read_accel(uint8_t t, board::AccelCounts* a) override {
    if (t == 0U) samples.push_back({t_us, led});
    a->x = 0;
    a->y = 0;
    a->z = 256;
    return true;
  }
};

class Steps final : public board::BoardSink {
 public:
  struct Step {
    board::StepEvent ev;
    cbla::StepRecord rec;
  };
  std::vector<Step> steps;
  void on_step(const board::StepEvent& ev) override { steps.push_back({ev, *ev.record}); }
  void on_ir_sample(uint16_t, uint64_t) override {}
};

board::BoardConfig vi_config() {
  board::BoardConfig cfg;
  cfg.board_id = 1;
  cfg.seed = 5;
  cfg.policy = cbla::Policy::kRandom;  // a varied actuator history
  cfg.protocell_params.virtual_inputs = true;
  cfg.tentacle_params.virtual_inputs = true;
  return cfg;
}

void run(board::Board& b, ScriptHal& hal, uint64_t end_us) {
  while (hal.t_us < end_us) {
    hal.t_us += 10000;
    b.tick();
  }
}

TEST(VirtualInputs, OffKeepsThePapersInputsAndMemory) {
  auto b = std::make_unique<board::Board>();
  ScriptHal hal;
  board::BoardConfig cfg = vi_config();
  cfg.protocell_params.virtual_inputs = false;
  cfg.tentacle_params.virtual_inputs = false;
  cfg.neighbours[0] = 2;
  cfg.neighbour_count = 1;
  ASSERT_TRUE(b->init(&hal, nullptr, cfg));
  EXPECT_EQ(b->engine(0)->spec().n_s, 3);
  EXPECT_EQ(b->engine(1)->spec().n_s, 5);
  EXPECT_EQ(b->engine(0)->tree().pool().capacity(), 384);
  EXPECT_EQ(b->engine(1)->tree().pool().capacity(), 96);
  EXPECT_EQ(b->engine(0)->tree().capacity(), 15);
  EXPECT_EQ(b->engine(1)->tree().capacity(), 11);
}

TEST(VirtualInputs, OnAddsTheirDimensionsInTheSameBytes) {
  auto b = std::make_unique<board::Board>();
  ScriptHal hal;
  board::BoardConfig cfg = vi_config();
  cfg.neighbours[0] = 2;
  cfg.neighbour_count = 1;
  ASSERT_TRUE(b->init(&hal, nullptr, cfg));
  const cbla::NodeSpec& p = b->engine(0)->spec();
  ASSERT_EQ(p.n_s, 4);
  EXPECT_STREQ(p.s[3].name, "neighbours_activity");
  EXPECT_FLOAT_EQ(p.s[3].hi, 4095.0f);  // the ADC's full scale
  const cbla::NodeSpec& t = b->engine(1)->spec();
  ASSERT_EQ(t.n_s, 6);
  EXPECT_STREQ(t.s[4].name, "ir_neighbours");
  EXPECT_STREQ(t.s[5].name, "cluster_activity");
  EXPECT_FLOAT_EQ(t.s[5].hi, 4095.0f);
  // Fewer, longer exemplars in the same arena.
  EXPECT_EQ(b->engine(0)->tree().pool().capacity(), 298);
  EXPECT_EQ(b->engine(1)->tree().pool().capacity(), 81);
  EXPECT_EQ(b->engine(1)->tree().capacity(), 7);
  // A lone board: no neighbours' activity; the Tentacles still see the cluster.
  auto lone = std::make_unique<board::Board>();
  ASSERT_TRUE(lone->init(&hal, nullptr, vi_config()));
  EXPECT_EQ(lone->engine(0)->spec().n_s, 2);
  EXPECT_EQ(lone->engine(1)->spec().n_s, 5);
  EXPECT_STREQ(lone->engine(1)->spec().s[4].name, "cluster_activity");
  EXPECT_EQ(lone->engine(1)->tree().pool().capacity(), 96);  // 5 inputs: the plain memory
  // A Tentacle alone on its board has no cluster to see.
  board::BoardConfig single = vi_config();
  single.protocell = false;
  single.tentacles = 1;
  auto one = std::make_unique<board::Board>();
  ASSERT_TRUE(one->init(&hal, nullptr, single));
  EXPECT_EQ(one->engine(1)->spec().n_s, 4);
}

TEST(VirtualInputs, ClusterActivityIsTheOtherNodesMeanActionInItsRange) {
  auto b = std::make_unique<board::Board>();
  ScriptHal hal;
  Steps sink;
  ASSERT_TRUE(b->init(&hal, &sink, vi_config()));
  run(*b, hal, 200100000);  // 16 Tentacle periods, and the last round's ticks (one Tentacle per tick)
  // The motion of every Tentacle per period (keyed by the period's start).
  int checked = 0;
  for (const Steps::Step& s : sink.steps) {
    if (s.ev.kind != board::NodeKind::kTentacle) continue;
    const uint64_t t0 = s.ev.t_select_us, t1 = s.ev.t_us;
    float led_sum = 0.0f;
    int n = 0;
    for (const ScriptHal::Sample& x : hal.samples) {
      if (x.t_us > t0 && x.t_us < t1) {
        led_sum += x.led / 100.0f;
        ++n;
      }
    }
    ASSERT_GT(n, 100);
    float others = led_sum / static_cast<float>(n);
    for (const Steps::Step& o : sink.steps) {
      if (o.ev.kind == board::NodeKind::kTentacle && o.ev.node != s.ev.node && o.ev.t_select_us == t0)
        others += wires_driven(o.ev.applied_m);
    }
    const float expected = others / 3.0f * 4095.0f;
    EXPECT_NEAR(s.rec.s_next[4], expected, 0.05f) << "node " << int(s.ev.node) << " at " << t1;
    ++checked;
  }
  EXPECT_EQ(checked, 3 * 16);  // 200 s / 12.5 s; the first boundary only sets S(0)
  // Its S(t+1) is predicted like any sensor.
  EXPECT_EQ(b->engine(1)->spec().n_s, 5);
}

TEST(VirtualInputs, BoardActivityIsTheMeanOfItsNodesActions) {
  auto b = std::make_unique<board::Board>();
  ScriptHal hal;
  Steps sink;
  ASSERT_TRUE(b->init(&hal, &sink, vi_config()));
  run(*b, hal, 30000000);  // inside the Tentacle period 25 .. 37.5 s
  const float led = b->led_duty() / 100.0f;
  const uint8_t act = b->activity();
  run(*b, hal, 37600000);  // its end and the round after it: the steps report the period's motions
  float sum = led;
  int seen = 0;
  for (const Steps::Step& s : sink.steps) {
    if (s.ev.kind == board::NodeKind::kTentacle && s.ev.t_us == 37500000U) {
      EXPECT_EQ(s.ev.t_select_us, 25000000U);
      sum += wires_driven(s.ev.applied_m);
      ++seen;
    }
  }
  ASSERT_EQ(seen, 3);
  EXPECT_EQ(act, static_cast<uint8_t>(std::lround(sum / 4.0f * 255.0f)));
}

TEST(VirtualInputs, NeighboursActivityIsFreshOrTheBoardsOwnAndCounted) {
  auto b = std::make_unique<board::Board>();
  ScriptHal hal;
  Steps sink;
  board::BoardConfig cfg = vi_config();
  cfg.tentacles = 0;
  cfg.neighbours[0] = 2;
  cfg.neighbours[1] = 3;
  cfg.neighbour_count = 2;
  cfg.activity_timeout_s = 3.5f;
  ASSERT_TRUE(b->init(&hal, &sink, cfg));
  // Board 2 shares 200 and board 3 shares 100 once a second for 5 s; board 3
  // stops at 2 s.
  while (hal.t_us < 12000000) {
    hal.t_us += 10000;
    if (hal.t_us % 1000000 == 0 && hal.t_us <= 5000000) b->on_remote_activity(2, 200, hal.t_us);
    if (hal.t_us % 1000000 == 0 && hal.t_us <= 2000000) b->on_remote_activity(3, 100, hal.t_us);
    b->tick();
  }
  int both = 0, one = 0, own = 0;
  for (const Steps::Step& s : sink.steps) {
    const float v = s.rec.s_next[3];
    const uint64_t t = s.ev.t_us;
    if (t > 2000000 && t <= 5000000) {
      EXPECT_NEAR(v, 150.0f / 255.0f * 4095.0f, 0.01f) << t;  // both fresh
      ++both;
    } else if (t > 5600000 && t <= 8500000) {
      EXPECT_NEAR(v, 200.0f / 255.0f * 4095.0f, 0.01f) << t;  // board 3 aged out at 5.5 s
      ++one;
    } else if (t > 8600000) {
      // Both stale: the board's own activity (its LED, the only node), the
      // duty of the period that just ended, never an old value.
      const float own_activity = std::round(s.ev.applied_m / 100.0f * 255.0f) / 255.0f * 4095.0f;
      EXPECT_NEAR(v, own_activity, 0.01f) << t;
      ++own;
    }
  }
  EXPECT_GT(both, 50);
  EXPECT_GT(one, 50);
  EXPECT_GT(own, 50);
  EXPECT_GE(b->counters().stale_activity_samples, static_cast<uint32_t>(own));
  b->on_remote_activity(9, 10, hal.t_us);
  EXPECT_EQ(b->counters().remote_activity_ignored, 1u);
}

TEST(VirtualInputs, ConfigValidatesTheActivityTimeout) {
  board::BoardConfig cfg = vi_config();
  cfg.activity_timeout_s = 0.0f;
  EXPECT_NE(cfg.validate(), nullptr);
  cfg.activity_timeout_s = NAN;
  EXPECT_NE(cfg.validate(), nullptr);
  cfg.activity_timeout_s = 3.5f;
  EXPECT_EQ(cfg.validate(), nullptr);
}

}  // namespace

namespace {

TEST(VirtualInputs, AParameterChangeRestartsOnlyThatNodeWithItsNewInputs) {
  auto b = std::make_unique<board::Board>();
  ScriptHal hal;
  Steps sink;
  board::BoardConfig cfg = vi_config();
  cfg.protocell_params.virtual_inputs = false;
  cfg.tentacle_params.virtual_inputs = false;
  ASSERT_TRUE(b->init(&hal, &sink, cfg));
  EXPECT_FALSE(b->shares_activity());
  run(*b, hal, 50000000);
  const uint32_t protocell_steps = b->engine(0)->steps();
  const uint32_t t2_steps = b->engine(2)->steps();
  const uint32_t version = b->config_version();
  // Out of its range (a bool) is refused and changes nothing.
  EXPECT_EQ(b->set_param(1, cbla::ParamId::kVirtualInputs, 2.0f).status, board::ConfigStatus::kRejected);
  EXPECT_EQ(b->engine(1)->spec().n_s, 4);
  ASSERT_TRUE(b->set_param(1, cbla::ParamId::kVirtualInputs, 1.0f).ok());
  float v = 0.0f;
  ASSERT_TRUE(b->get_param(1, cbla::ParamId::kVirtualInputs, &v));
  EXPECT_EQ(v, 1.0f);
  EXPECT_EQ(b->config_version(), version + 1U);
  EXPECT_TRUE(b->shares_activity());
  // Tentacle 1 learns a new sensory space from scratch; the others go on.
  EXPECT_EQ(b->engine(1)->spec().n_s, 5);
  EXPECT_EQ(b->engine(1)->steps(), 0u);
  EXPECT_EQ(b->engine(2)->spec().n_s, 4);
  EXPECT_EQ(b->engine(2)->steps(), t2_steps);
  EXPECT_EQ(b->engine(0)->steps(), protocell_steps);
  const size_t before = sink.steps.size();
  run(*b, hal, 100000000);
  int t1 = 0;
  for (size_t i = before; i < sink.steps.size(); ++i) {
    if (sink.steps[i].ev.node == 1) ++t1;
  }
  EXPECT_EQ(t1, 3);  // 4 boundaries in 50 s: the first starts it with S(0)
  EXPECT_EQ(b->counters().engine_errors, 0u);
  // Off again: back to the paper's inputs, again from scratch.
  ASSERT_TRUE(b->set_param(1, cbla::ParamId::kVirtualInputs, 0.0f).ok());
  EXPECT_EQ(b->engine(1)->spec().n_s, 4);
  EXPECT_FALSE(b->shares_activity());
}

}  // namespace
