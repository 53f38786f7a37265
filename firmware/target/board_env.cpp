#include "board_env.h"

#include <cstring>

#include "board/board.h"
#include "bus/messages.h"
#include "bus/transfer.h"
#include "cbla/prng.h"
#include "link/board_link.h"
#include "memory_config_store.h"

namespace target {
namespace {

float clampf(float v, float lo, float hi) { return v < lo ? lo : (v > hi ? hi : v); }

float triangle(uint64_t t_ms, uint32_t period_ms, float lo, float hi) {
  const uint32_t half = period_ms / 2U;
  const uint32_t p = static_cast<uint32_t>(t_ms % period_ms);
  const uint32_t up = p < half ? p : period_ms - p;
  return lo + (hi - lo) * (static_cast<float>(up) / static_cast<float>(half));
}

uint16_t to_adc(float v) { return static_cast<uint16_t>(clampf(v, 0.0f, 4095.0f) + 0.5f); }

int16_t to_counts(float v) { return static_cast<int16_t>(clampf(v, -512.0f, 512.0f)); }

uint32_t fnv1a(uint32_t h, float v) {
  uint32_t bits = 0;
  std::memcpy(&bits, &v, sizeof(bits));
  for (int i = 0; i < 4; ++i) {
    h ^= (bits >> (8 * i)) & 0xFFU;
    h *= 16777619U;
  }
  return h;
}

class EmulatedHal final : public board::Hal {
 public:
  uint64_t t_us = 0U;
  uint64_t now_us() override { return t_us; }
  uint16_t read_ambient_light() override {
    const float own = led_ < 80.0f ? 28.0f * led_ : 2240.0f + 5.0f * (led_ - 80.0f);
    return to_adc(triangle(t_us / 1000U, 50000U, 200.0f, 700.0f) + own + 12.0f * noise_.gaussian());
  }
  uint16_t read_ir() override {
    return to_adc(triangle(t_us / 1000U, 30000U, 300.0f, 2600.0f) + 20.0f * noise_.gaussian());
  }
  void set_led_duty(float duty_pct) override { led_ = duty_pct; }
  void set_sma(uint8_t tentacle, uint8_t wire, bool on) override {
    if (tentacle < board::kTentacles && wire < board::kWiresPerTentacle) wires_[tentacle][wire] = on;
  }
  // Pose from the wires actually driven: left, right, both (centre) or rest.
  bool read_accel(uint8_t tentacle, board::AccelCounts* out) override {
    if (tentacle >= board::kTentacles || out == nullptr) return false;
    const bool l = wires_[tentacle][0];
    const bool r = wires_[tentacle][1];
    const float x = l && !r ? -90.0f : (r && !l ? 90.0f : 0.0f);
    const float y = l && r ? 60.0f : (l ? 20.0f : (r ? -20.0f : 0.0f));
    const float z = l || r ? 244.0f : 256.0f;
    out->x = to_counts(x + 6.0f * noise_.gaussian());
    out->y = to_counts(y + 6.0f * noise_.gaussian());
    out->z = to_counts(z + 6.0f * noise_.gaussian());
    return true;
  }

 private:
  cbla::Prng noise_{0xb0a2dULL, 0x7a12ULL};
  float led_ = 0.0f;
  bool wires_[board::kTentacles][board::kWiresPerTentacle] = {};
};

class DigestSink final : public board::BoardSink {
 public:
  BoardResult* r = nullptr;
  bool split_this_tick = false;
  bool tentacle_this_tick = false;
  bool protocell_this_tick = false;
  void on_step(const board::StepEvent& ev) override {
    if (ev.record == nullptr) return;
    for (uint8_t i = 0; i < ev.record->n_m && i < cbla::kMaxMotors; ++i) r->digest = fnv1a(r->digest, ev.record->m[i]);
    if (ev.kind == board::NodeKind::kProtocell) {
      ++r->protocell_steps;
      protocell_this_tick = true;
    } else {
      ++r->tentacle_steps;
      tentacle_this_tick = true;
    }
    if (ev.record->split == cbla::SplitOutcome::kSplit) ++r->splits;
    if (ev.record->split != cbla::SplitOutcome::kNone) split_this_tick = true;
  }
  void on_ir_sample(uint16_t, uint64_t) override {}
};

// The neighbour's IR share as it arrives on the wire: one frame, encoded
// with the real bus layer, so the image runs the receive path too.
bool ir_share_frame(uint8_t source, uint16_t value, uint8_t seq, bus::CanFrame* f) {
  cbla_IrShare msg = cbla_IrShare_init_zero;
  msg.value = value;
  msg.seq = seq;
  size_t len = 0U;
  bus::CanId id;
  id.priority = bus::default_priority(bus::Kind::kIrShare);
  id.kind = bus::Kind::kIrShare;
  id.source = source;
  if (!bus::encode(msg, f->data, bus::kMaxFrameData - 1U, &len) || !bus::make_id(id, &f->id)) return false;
  f->data[len] = bus::make_tail(true, true, true, static_cast<uint8_t>(seq & 0x1FU));
  f->len = static_cast<uint8_t>(len + 1U);
  return true;
}

board::Board the_board;
boardlink::BoardLink the_link;
cbla_test::MemoryConfigStore store;
EmulatedHal hal;
DigestSink sink;

}  // namespace

BoardResult run_board(const StepProbe& probe) {
  BoardResult r;
  r.digest = 2166136261U;
  r.board_bytes = static_cast<uint32_t>(sizeof(board::Board));
  sink.r = &r;
  board::BoardConfig cfg;
  cfg.board_id = 1U;
  cfg.seed = 7U;
  cfg.neighbours[0] = 2U;  // the emulated neighbour board
  cfg.neighbour_count = 1U;
  boardlink::LinkConfig lc;
  lc.node_id = cfg.board_id;
  if (!the_link.init(lc, &store, &sink) || !the_board.init(&hal, the_link.sink(), cfg)) return r;
  (void)the_link.attach(&the_board, 0U);
  r.board_bytes = static_cast<uint32_t>(sizeof(board::Board) + sizeof(boardlink::BoardLink));
  for (uint32_t i = 0; i < kBoardTicks; ++i) {
    hal.t_us = static_cast<uint64_t>(i) * kBoardTickUs;
    if (i % 5U == 0U) {  // the neighbour shares its IR every 50 ms
      bus::CanFrame f;
      if (ir_share_frame(2U, to_adc(triangle(hal.t_us / 1000U + 7000U, 45000U, 200.0f, 1800.0f)),
                         static_cast<uint8_t>(i / 5U), &f)) {
        the_link.on_frame(f, hal.t_us);
      }
    }
    sink.split_this_tick = false;
    sink.tentacle_this_tick = false;
    sink.protocell_this_tick = false;
    const uint32_t t0 = probe.now != nullptr ? probe.now() : 0U;
    the_board.tick();
    the_link.poll(hal.t_us);
    const uint32_t dt = probe.now != nullptr ? probe.now() - t0 : 0U;
    bus::CanFrame out;
    while (the_link.pop_frame(&out)) {  // what the board would put on the bus
      ++r.tx_frames;
      r.digest = fnv1a(r.digest, static_cast<float>(out.id & 0xFFFFU));
    }
    if (probe.on_step != nullptr && (sink.tentacle_this_tick || sink.protocell_this_tick)) {
      probe.on_step(sink.tentacle_this_tick ? StepKind::kTentacle : StepKind::kProtocell, dt, sink.split_this_tick);
    }
    ++r.ticks;
  }
  r.safety_clips = the_board.safety_counters().total();
  r.engine_errors = the_board.counters().engine_errors;
  r.remote_ir = the_link.counters().remote_ir;
  r.ok =
      r.engine_errors == 0U && r.protocell_steps > 0U && r.tentacle_steps > 0U && r.remote_ir > 0U && r.tx_frames > 0U;
  return r;
}

}  // namespace target
