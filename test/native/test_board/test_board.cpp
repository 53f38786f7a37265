// Board application: safety limits, synchronisation groups, neighbour IR
// staleness, runtime configuration.
#include <gtest/gtest.h>

#include <algorithm>
#include <memory>
#include <vector>

#include "board/board.h"

namespace {

// Scripted hardware: constant sensors, records actuator commands.
class TestHal final : public board::Hal {
 public:
  uint64_t t_us = 0;
  uint16_t ir = 300, light = 400;
  bool accel_ok = true;
  float led = -1.0f;
  bool wire[3][2] = {};
  uint32_t ir_reads = 0, accel_reads = 0;
  uint64_t now_us() override { return t_us; }
  uint16_t read_ambient_light() override { return light; }
  uint16_t read_ir() override {
    ++ir_reads;
    return ir;
  }
  void set_led_duty(float d) override { led = d; }
  void set_sma(uint8_t t, uint8_t w, bool on) override { wire[t][w] = on; }
  bool read_accel(uint8_t, board::AccelCounts* a) override {
    ++accel_reads;
    a->x = 0;
    a->y = 0;
    a->z = 256;
    return accel_ok;
  }
};

class RecordingSink final : public board::BoardSink {
 public:
  std::vector<board::StepEvent> steps;
  std::vector<cbla::StepRecord> records;
  uint32_t ir_samples = 0;
  void on_step(const board::StepEvent& ev) override {
    steps.push_back(ev);
    records.push_back(*ev.record);
  }
  void on_ir_sample(uint16_t, uint64_t) override { ++ir_samples; }
};

void run_until(board::Board& b, TestHal& hal, uint64_t end_us, uint64_t tick_us = 10000) {
  while (hal.t_us < end_us) {
    hal.t_us += tick_us;
    b.tick();
  }
}

// ------------------------------------------------------------ safety layer

TEST(SmaGuard, CutsAnActivationAtMaxOnTime) {
  board::SafetyLimits lim;  // 4 s max on
  board::SafetyCounters c;
  board::SmaGuard g;
  EXPECT_FALSE(g.update(false, 0, lim, &c));  // boot: the first cool-down runs from here
  uint64_t t = 8000000;
  uint64_t on_us = 0;
  for (; t <= 18000000; t += 10000) {  // asks for 10 s continuously
    if (g.update(true, t, lim, &c)) on_us += 10000;
  }
  EXPECT_LE(on_us, 4000000u + 10000u);
  EXPECT_GE(on_us, 3990000u);
  EXPECT_EQ(c.sma_on_time_clips, 1u);  // counted once, not once per tick
  EXPECT_FALSE(g.on());
}

TEST(SmaGuard, RefusesReactivationDuringCooldown) {
  board::SafetyLimits lim;  // 8 s cool-down
  board::SafetyCounters c;
  board::SmaGuard g;
  EXPECT_FALSE(g.update(false, 0, lim, &c));
  EXPECT_TRUE(g.update(true, 8000000, lim, &c));
  EXPECT_FALSE(g.update(false, 10000000, lim, &c));
  EXPECT_FALSE(g.update(true, 13000000, lim, &c));  // 3 s after release
  EXPECT_EQ(c.sma_cooldown_clips, 1u);
  EXPECT_FALSE(g.update(true, 14000000, lim, &c));  // same request stays refused, not recounted
  EXPECT_EQ(c.sma_cooldown_clips, 1u);
  EXPECT_FALSE(g.update(false, 14500000, lim, &c));
  EXPECT_TRUE(g.update(true, 18000000, lim, &c));  // 8 s after release
}

// A guard knows nothing of its wire before it was created (a reset may have
// cut an activation short): the first activation waits a whole cool-down.
TEST(SmaGuard, FirstActivationAfterBootWaitsACooldown) {
  board::SafetyLimits lim;  // 8 s cool-down
  board::SafetyCounters c;
  board::SmaGuard g;
  EXPECT_FALSE(g.update(true, 300000, lim, &c));  // boot at 0.3 s, asked at once
  EXPECT_EQ(c.sma_cooldown_clips, 1u);
  EXPECT_FALSE(g.update(false, 5000000, lim, &c));
  EXPECT_FALSE(g.update(true, 8000000, lim, &c));  // 7.7 s after boot
  EXPECT_FALSE(g.update(false, 8100000, lim, &c));
  EXPECT_TRUE(g.update(true, 8300000, lim, &c));  // 8 s after boot
}

TEST(SmaGuard, RollingDutyCapLimitsOnTime) {
  board::SafetyLimits lim;
  lim.sma_max_on_s = 4.0f;
  lim.sma_min_cooldown_s = 1.0f;
  lim.sma_duty_cap = 0.2f;  // 12 s of 60 s
  lim.sma_duty_window_s = 60.0f;
  ASSERT_EQ(lim.validate(), nullptr);
  board::SafetyCounters c;
  board::SmaGuard g;
  // Ask for 4 s on / 1 s off, for 60 s: 48 s requested, the cap allows ~12 s.
  uint64_t on_us = 0;
  for (uint64_t t = 0; t < 60000000; t += 10000) {
    const bool want = (t % 5000000) < 4000000;
    if (g.update(want, t, lim, &c)) on_us += 10000;
  }
  EXPECT_LE(on_us, 12000000u + 4000000u / 16u + 20000u);  // bucket resolution
  EXPECT_GT(c.sma_duty_clips, 0u);
}

TEST(SafetyLimits, ValidateRejectsUnsafeValues) {
  board::SafetyLimits ok;
  EXPECT_EQ(ok.validate(), nullptr);
  board::SafetyLimits a = ok;
  a.sma_max_on_s = 30.0f;
  EXPECT_NE(a.validate(), nullptr);
  board::SafetyLimits b = ok;
  b.sma_duty_cap = 0.9f;
  EXPECT_NE(b.validate(), nullptr);
  board::SafetyLimits c = ok;
  c.led_duty_cap_pct = 150.0f;
  EXPECT_NE(c.validate(), nullptr);
}

TEST(Led, CapClipsAndCounts) {
  board::SafetyLimits lim;  // 90 %
  board::SafetyCounters c;
  EXPECT_FLOAT_EQ(board::limit_led(50.0f, lim, &c), 50.0f);
  EXPECT_FLOAT_EQ(board::limit_led(100.0f, lim, &c), 90.0f);
  EXPECT_FLOAT_EQ(board::limit_led(-3.0f, lim, &c), 0.0f);
  EXPECT_EQ(c.led_clips, 1u);
}

// ---------------------------------------------------------------- board

board::BoardConfig config() {
  board::BoardConfig cfg;
  cfg.board_id = 1;
  cfg.seed = 3;
  return cfg;
}

TEST(Board, RandomPolicyNeverDrivesWiresBeyondLimitsOrLedAboveCap) {
  auto b = std::make_unique<board::Board>();
  TestHal hal;
  RecordingSink sink;
  board::BoardConfig cfg = config();
  cfg.policy = cbla::Policy::kRandom;
  cfg.sma_activation_s = 6.0f;    // asks for more than the 4 s limit
  cfg.tentacle_period_s = 10.0f;  // and for reactivation after 4 s of cool-down
  ASSERT_TRUE(b->init(&hal, &sink, cfg));
  uint64_t on_since[3][2] = {}, off_since[3][2] = {};
  bool prev[3][2] = {};
  float max_led = 0.0f;
  while (hal.t_us < 300000000) {
    hal.t_us += 10000;
    b->tick();
    max_led = std::max(max_led, hal.led);
    for (int k = 0; k < 3; ++k)
      for (int w = 0; w < 2; ++w) {
        if (hal.wire[k][w] && !prev[k][w]) {
          if (off_since[k][w] != 0) {
            EXPECT_GE(hal.t_us - off_since[k][w], 8000000u) << "cool-down";
          }
          on_since[k][w] = hal.t_us;
        }
        if (!hal.wire[k][w] && prev[k][w]) off_since[k][w] = hal.t_us;
        if (hal.wire[k][w]) {
          EXPECT_LE(hal.t_us - on_since[k][w], 4000000u + 10000u) << "max on-time";
        }
        prev[k][w] = hal.wire[k][w];
      }
  }
  EXPECT_LE(max_led, 90.0f);
  const auto& c = b->safety_counters();
  EXPECT_GT(c.sma_on_time_clips, 0u);
  EXPECT_GT(c.sma_cooldown_clips, 0u);
  // Candidates stay below the LED cap, so the limit never had to clip: what
  // the engine chose is what the LED got, and what it learned from.
  EXPECT_EQ(c.led_clips, 0u);
}

TEST(Board, SyncGroupsRunAtTheirPeriods) {
  auto b = std::make_unique<board::Board>();
  TestHal hal;
  RecordingSink sink;
  ASSERT_TRUE(b->init(&hal, &sink, config()));
  // 100 s, and the three ticks after it in which the Tentacles of the
  // period ending at 100 s step (one per tick, none with the Protocell).
  run_until(*b, hal, 100040000);
  int protocell = 0, tentacle[3] = {};
  for (const auto& s : sink.steps) {
    if (s.kind == board::NodeKind::kProtocell) {
      ++protocell;
      if (s.t_select_us > 10000u) {  // the first period starts at the first tick
        EXPECT_EQ(s.t_us - s.t_select_us, 50000u);
      }
    } else {
      ++tentacle[s.node - 1];
      // Periods sit on a 12.5 s grid from init; the first one starts at the first tick.
      EXPECT_NEAR(static_cast<double>(s.t_us - s.t_select_us), 12.5e6, 10000.0);
      EXPECT_EQ(s.t_us % 12500000u, 0u);
    }
  }
  EXPECT_NEAR(protocell, 2000, 1);                        // 100 s / 0.05 s (first boundary only sets S(0))
  for (int k = 0; k < 3; ++k) EXPECT_EQ(tentacle[k], 8);  // 100 s / 12.5 s
  // The accelerometers were sampled every 0.1 s during the tentacle periods.
  EXPECT_NEAR(static_cast<double>(hal.accel_reads) / 3.0, 1000.0, 15.0);
  EXPECT_EQ(b->counters().step_overruns, 0u);
}

TEST(Board, TentaclesStepOnePerTickAwayFromTheProtocellAndMoveTogether) {
  // A Tentacle period's three engine steps are spread over the three ticks
  // after its boundary (which steps the Protocell), one each; the wires of
  // the new motions switch on only when the round is complete.
  auto b = std::make_unique<board::Board>();
  TestHal hal;
  RecordingSink sink;
  ASSERT_TRUE(b->init(&hal, &sink, config()));
  b->tick();  // the first tick, at 0
  int tentacle_steps = 0, wires_on_at_round_end = 0;
  while (hal.t_us < 100040000u) {
    hal.t_us += 10000u;
    const size_t before = sink.steps.size();
    b->tick();
    ASSERT_LE(sink.steps.size() - before, 1u) << "at " << hal.t_us << " us: more than one engine step in a tick";
    const uint64_t since_boundary = hal.t_us % 12500000u;
    bool any_wire = false;
    for (const auto& t : hal.wire) any_wire = any_wire || t[0] || t[1];
    if (since_boundary <= 20000u) {
      EXPECT_FALSE(any_wire) << "a wire on before its round completed, at " << hal.t_us;
    }
    if (since_boundary == 30000u && any_wire) ++wires_on_at_round_end;
    if (sink.steps.size() == before || sink.steps.back().kind != board::NodeKind::kTentacle) continue;
    const board::StepEvent& ev = sink.steps.back();
    ++tentacle_steps;
    // Tentacle k steps k ticks after the boundary; its record is its period's.
    EXPECT_EQ(hal.t_us - ev.t_us, 10000u * ev.node) << "tentacle " << int{ev.node};
    EXPECT_EQ(ev.t_us % 12500000u, 0u);
    EXPECT_EQ(ev.t_us - ev.t_select_us, 12500000u);
  }
  EXPECT_EQ(tentacle_steps, 24);  // 8 periods of 3 Tentacles
  EXPECT_GT(wires_on_at_round_end, 0);
}

TEST(Board, NoWireIsDrivenWhileATentacleRoundIsOpen) {
  // An activation window as long as the period would reach into the next
  // round; it ends at the boundary, and the new motions start when the
  // round completes, 30 ms later.
  auto b = std::make_unique<board::Board>();
  TestHal hal;
  RecordingSink sink;
  board::BoardConfig cfg = config();
  cfg.policy = cbla::Policy::kRandom;
  cfg.tentacle_period_s = 4.0f;
  cfg.sma_activation_s = 3.99f;
  ASSERT_TRUE(b->init(&hal, &sink, cfg));
  b->tick();
  int on_in_window = 0;
  while (hal.t_us < 100000000u) {
    hal.t_us += 10000u;
    b->tick();
    bool any_wire = false;
    for (const auto& t : hal.wire) any_wire = any_wire || t[0] || t[1];
    const uint64_t since_boundary = hal.t_us % 4000000u;
    if (since_boundary <= 20000u) {
      EXPECT_FALSE(any_wire) << "a wire on while the round is open, at " << hal.t_us;
    } else if (any_wire) {
      ++on_in_window;
    }
  }
  EXPECT_GT(on_in_window, 0);
}

TEST(Board, LateTickCountsAnOverrun) {
  auto b = std::make_unique<board::Board>();
  TestHal hal;
  ASSERT_TRUE(b->init(&hal, nullptr, config()));
  run_until(*b, hal, 1000000);
  hal.t_us += 500000;  // a 0.5 s stall
  b->tick();
  EXPECT_GE(b->counters().step_overruns, 1u);
}

TEST(Board, StaleNeighbourIrIsFlaggedNotFrozen) {
  auto b = std::make_unique<board::Board>();
  TestHal hal;
  RecordingSink sink;
  board::BoardConfig cfg = config();
  cfg.tentacles = 0;
  cfg.neighbours[0] = 2;
  cfg.neighbour_count = 1;
  cfg.neighbour_timeout_s = 0.5f;
  ASSERT_TRUE(b->init(&hal, &sink, cfg));
  // Neighbour 2 shares 1500 every 50 ms for 2 s, then goes silent.
  while (hal.t_us < 4000000) {
    hal.t_us += 10000;
    if (hal.t_us <= 2000000 && hal.t_us % 50000 == 0) b->on_remote_ir(2, 1500, hal.t_us);
    b->tick();
  }
  int fresh = 0, flagged = 0;
  for (size_t i = 0; i < sink.steps.size(); ++i) {
    const auto& ev = sink.steps[i];
    const float irn = sink.records[i].s_next[2];
    if (ev.t_us > 200000 && ev.t_us <= 2000000) {
      EXPECT_FALSE(ev.neighbours_stale);
      EXPECT_FLOAT_EQ(irn, 1500.0f);
      ++fresh;
    }
    if (ev.t_us > 2600000) {  // > 0.5 s after the last share
      EXPECT_TRUE(ev.neighbours_stale);
      EXPECT_FLOAT_EQ(irn, 300.0f);  // own IR, not the old 1500
      ++flagged;
    }
  }
  EXPECT_GT(fresh, 30);
  EXPECT_GT(flagged, 20);
  EXPECT_GT(b->counters().stale_neighbour_samples, 20u);
  // Readings from boards that are not neighbours are ignored and counted.
  b->on_remote_ir(9, 4000, hal.t_us);
  EXPECT_EQ(b->counters().remote_ir_ignored, 1u);
}

TEST(Board, ConfigSetRejectsOutOfRangeAndKeepsOldConfig) {
  auto b = std::make_unique<board::Board>();
  TestHal hal;
  ASSERT_TRUE(b->init(&hal, nullptr, config()));
  float before = 0.0f;
  ASSERT_TRUE(b->get_param(0, cbla::ParamId::kKgaWindow, &before));
  const uint32_t v0 = b->config_version();
  const board::ConfigResult out_of_range = b->set_param(0, cbla::ParamId::kKgaWindow, 200.0f);
  EXPECT_EQ(out_of_range.status, board::ConfigStatus::kRejected);
  EXPECT_NE(out_of_range.param_error, cbla::ParamError::kOk);
  float after = 0.0f;
  ASSERT_TRUE(b->get_param(0, cbla::ParamId::kKgaWindow, &after));
  EXPECT_FLOAT_EQ(after, before);
  EXPECT_EQ(b->config_version(), v0);
  EXPECT_EQ(b->counters().config_rejected, 1u);
  // Unknown node, unknown parameter: the board's own errors, not an engine
  // verdict on the values (it used to say kNotFinite for both).
  const board::ConfigResult no_node = b->set_param(7, cbla::ParamId::kKgaWindow, 5.0f);
  EXPECT_EQ(no_node.status, board::ConfigStatus::kNoSuchNode);
  EXPECT_EQ(b->set_params(7, b->engine(0)->params()).status, board::ConfigStatus::kNoSuchNode);
  EXPECT_EQ(b->set_param(0, static_cast<cbla::ParamId>(200), 1.0f).status, board::ConfigStatus::kUnknownParam);
  EXPECT_EQ(b->counters().config_rejected, 4u);
  // A valid set applies and bumps the version.
  EXPECT_TRUE(b->set_param(1, cbla::ParamId::kKgaWindow, 2.0f).ok());
  ASSERT_TRUE(b->get_param(1, cbla::ParamId::kKgaWindow, &after));
  EXPECT_FLOAT_EQ(after, 2.0f);
  EXPECT_EQ(b->config_version(), v0 + 1);
  // Safety limits: invalid rejected, old kept.
  board::SafetyLimits bad = b->config().safety;
  bad.sma_max_on_s = 60.0f;
  EXPECT_FALSE(b->set_safety(bad));
  EXPECT_FLOAT_EQ(b->config().safety.sma_max_on_s, 4.0f);
}

TEST(Board, InitRejectsBadConfig) {
  auto b = std::make_unique<board::Board>();
  TestHal hal;
  board::BoardConfig cfg = config();
  cfg.tentacles = 4;
  const char* why = nullptr;
  EXPECT_FALSE(b->init(&hal, nullptr, cfg, &why));
  ASSERT_NE(why, nullptr);
  cfg = config();
  cfg.sma_activation_s = 20.0f;
  EXPECT_FALSE(b->init(&hal, nullptr, cfg, &why));
  cfg = config();
  cfg.neighbours[0] = 1;  // itself
  cfg.neighbour_count = 1;
  EXPECT_FALSE(b->init(&hal, nullptr, cfg, &why));
}

TEST(Board, AccelFailuresAreCounted) {
  auto b = std::make_unique<board::Board>();
  TestHal hal;
  hal.accel_ok = false;
  ASSERT_TRUE(b->init(&hal, nullptr, config()));
  run_until(*b, hal, 13000000);
  EXPECT_GT(b->counters().accel_failures, 300u);
}

}  // namespace

// ------------------------------------------------- what the engines learn from

TEST(Board, EnginesLearnOnlyActionsTheLedReallyApplied) {
  // With the LED capped at 50 %, no exemplar may record a duty above it: the
  // candidates stay under the cap, and the duty the LED had is what is learned.
  auto b = std::make_unique<board::Board>();
  TestHal hal;
  board::BoardConfig cfg = config();
  cfg.policy = cbla::Policy::kRandom;
  cfg.safety.led_duty_cap_pct = 50.0f;
  ASSERT_TRUE(b->init(&hal, nullptr, cfg));
  run_until(*b, hal, 20000000);
  const cbla::RegionTree& tree = b->engine(0)->tree();
  const cbla::ExemplarPool& pool = tree.pool();
  const uint8_t led = b->engine(0)->spec().n_s;  // M follows S in an exemplar
  uint32_t seen = 0;
  float max_duty = 0.0f;
  for (uint8_t id = 0; id < tree.capacity(); ++id) {
    if (!tree.valid(id) || !tree.region(id).is_leaf()) continue;
    for (uint16_t e = tree.region(id).exemplars.head; e != cbla::kNoExemplar; e = pool.next(e)) {
      max_duty = std::max(max_duty, pool.value(e, led));
      ++seen;
    }
  }
  EXPECT_GT(seen, 300u);
  EXPECT_LE(max_duty, 50.0f);
  EXPECT_GT(max_duty, 45.0f) << "the whole allowed range is still explored";
}

TEST(Board, LoneBoardDoesNotCountItsOwnIrTwice) {
  // Without neighbours the paper's inputs: Protocell [light, IR], Tentacle
  // [accel x, y, z, IR]. The neighbours' IR is added only where there are some.
  for (const uint8_t neighbours : {0, 1}) {
    auto b = std::make_unique<board::Board>();
    TestHal hal;
    board::BoardConfig cfg = config();
    cfg.neighbour_count = neighbours;
    cfg.neighbours[0] = 2;
    ASSERT_TRUE(b->init(&hal, nullptr, cfg));
    EXPECT_EQ(b->engine(0)->spec().n_s, neighbours ? 3 : 2) << neighbours << " neighbours";
    EXPECT_EQ(b->engine(1)->spec().n_s, neighbours ? 5 : 4) << neighbours << " neighbours";
  }
}
