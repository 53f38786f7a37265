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
  }
  void on_ir_sample(uint16_t, uint64_t) override {}
};

// A neighbour's single-frame message as it arrives on the wire, encoded with
// the real bus layer, so the image runs the receive path too.
template <typename Message>
bool neighbour_frame(bus::Kind kind, const Message& msg, uint8_t source, uint8_t seq, bus::CanFrame* f) {
  size_t len = 0U;
  bus::CanId id;
  id.priority = bus::default_priority(kind);
  id.kind = kind;
  id.source = source;
  if (!bus::encode(msg, f->data, bus::kMaxFrameData - 1U, &len) || !bus::make_id(id, &f->id)) return false;
  f->data[len] = bus::make_tail(true, true, true, static_cast<uint8_t>(seq & 0x1FU));
  f->len = static_cast<uint8_t>(len + 1U);
  return true;
}

// The neighbour's IR share.
bool ir_share_frame(uint8_t source, uint16_t value, uint8_t seq, bus::CanFrame* f) {
  cbla_IrShare msg = cbla_IrShare_init_zero;
  msg.value = value;
  msg.seq = seq;
  return neighbour_frame(bus::Kind::kIrShare, msg, source, seq, f);
}

// The neighbour's ActivityShare (virtual inputs, once a second), with a
// value that walks through the byte's range.
bool activity_share_frame(uint8_t source, uint8_t value, uint8_t seq, bus::CanFrame* f) {
  cbla_ActivityShare msg = cbla_ActivityShare_init_zero;
  msg.value = value;
  msg.seq = seq;
  return neighbour_frame(bus::Kind::kActivityShare, msg, source, seq, f);
}
bool neighbour_shares_activity = false;

board::Board the_board;
boardlink::BoardLink the_link;
cbla_test::MemoryConfigStore store;
EmulatedHal hal;
DigestSink sink;

// Splits and retractions so far, and whether a split job is pending, over
// every engine of the board.
uint32_t split_events() {
  uint32_t n = 0U;
  for (uint8_t node = 0U; node < board::kNodesPerBoard; ++node) {
    const cbla::Engine* e = the_board.engine(node);
    if (e != nullptr) n += e->tree().counters().splits + e->tree().counters().retractions;
  }
  return n;
}
bool split_pending() {
  for (uint8_t node = 0U; node < board::kNodesPerBoard; ++node) {
    const cbla::Engine* e = the_board.engine(node);
    if (e != nullptr && e->split_pending()) return true;
  }
  return false;
}

// The host's side of the bus: its requests become the frames the board's
// bus service receives.
constexpr uint8_t kHostId = 127U;
#if defined(__arm__)
// The host's frames are the environment's, not the board's: kept out of
// ram_static_bytes (sections.ld's measurement-only .bench section).
__attribute__((section(".bench")))
#endif
bus::CanFrame host_frames[bus::kMaxTransferFrames];
bus::TxQueue host_queue;
bus::Sender host;

// Delivers the host's queued frames to the board at `now_us`.
void deliver_host_frames(uint64_t now_us) {
  while (const bus::CanFrame* f = host_queue.peek()) {
    const bus::CanFrame copy = *f;
    host_queue.pop();
    the_link.on_frame(copy, now_us);
  }
}

// A ConfigSet of one node from the host.
bool config_set(uint8_t node, const cbla::ParamId* ids, const float* values, uint8_t n) {
  cbla_ConfigSet m = cbla_ConfigSet_init_zero;
  m.node = node;
  for (uint8_t i = 0U; i < n; ++i) {
    m.values[i].id = static_cast<uint8_t>(ids[i]);
    m.values[i].value = values[i];
  }
  m.values_count = n;
  return bus::send(host, the_board.config().board_id, m);
}

// One whole tick of the board as the Teensy's loop() runs it: the frames that
// arrived, Board::tick(), the bus service; timed by the probe.
uint32_t timed_tick(const StepProbe& probe, uint32_t i, BoardResult* r) {
  hal.t_us = static_cast<uint64_t>(i) * kBoardTickUs;
  sink.split_this_tick = false;
  sink.tentacle_this_tick = false;
  sink.protocell_this_tick = false;
  bus::CanFrame f;
  const bool share = i % 5U == 0U &&  // the neighbour shares its IR every 50 ms
                     ir_share_frame(2U, to_adc(triangle(hal.t_us / 1000U + 7000U, 45000U, 200.0f, 1800.0f)),
                                    static_cast<uint8_t>(i / 5U), &f);
  bus::CanFrame activity;
  const uint32_t second = i / 100U;
  const bool activity_share =
      neighbour_shares_activity && i % 100U == 50U &&
      activity_share_frame(2U, static_cast<uint8_t>((second * 37U) & 0xFFU), static_cast<uint8_t>(second), &activity);
  const uint32_t t0 = probe.now != nullptr ? probe.now() : 0U;
  if (share) the_link.on_frame(f, hal.t_us);
  if (activity_share) the_link.on_frame(activity, hal.t_us);
  deliver_host_frames(hal.t_us);
  the_board.tick();
  the_link.poll(hal.t_us);
  const uint32_t dt = probe.now != nullptr ? probe.now() - t0 : 0U;
  bus::CanFrame out;
  while (the_link.pop_frame(&out)) {  // what the board would put on the bus
    ++r->tx_frames;
    r->digest = fnv1a(r->digest, static_cast<float>(out.id & 0xFFFFU));
  }
  ++r->ticks;
  return dt;
}

}  // namespace

BoardResult run_board(const StepProbe& probe, bool virtual_inputs) {
  BoardResult r;
  r.digest = 2166136261U;
  r.board_bytes = static_cast<uint32_t>(sizeof(board::Board));
  sink.r = &r;
  board::BoardConfig cfg;
  cfg.board_id = 1U;
  cfg.seed = 7U;
  cfg.neighbours[0] = 2U;  // the emulated neighbour board
  cfg.neighbour_count = 1U;
  // Virtual inputs on every node: the Protocell gets the neighbour's
  // activity, the Tentacles the cluster's (the longest input vectors).
  cfg.protocell_params.virtual_inputs = virtual_inputs;
  cfg.tentacle_params.virtual_inputs = virtual_inputs;
  neighbour_shares_activity = virtual_inputs;
  store.erase();  // a fresh board (a previous run's stored configuration would apply)
  hal.t_us = 0U;
  boardlink::LinkConfig lc;
  lc.node_id = cfg.board_id;
  if (!the_link.init(lc, &store, &sink) || !the_board.init(&hal, the_link.sink(), cfg)) return r;
  (void)the_link.attach(&the_board, 0U);
  r.board_bytes = static_cast<uint32_t>(sizeof(board::Board) + sizeof(boardlink::BoardLink));
  if (!host_queue.init(host_frames, bus::kMaxTransferFrames) || !host.init(&host_queue, kHostId)) return r;
  for (uint32_t i = 0; i < kBoardTicks; ++i) {
    const uint32_t events = split_events();
    const bool pending = split_pending();
    const uint32_t dt = timed_tick(probe, i, &r);
    if (split_events() != events || pending) sink.split_this_tick = true;
    if (probe.on_step != nullptr && (sink.tentacle_this_tick || sink.protocell_this_tick || pending)) {
      const bool tentacle = sink.tentacle_this_tick;
      probe.on_step(tentacle ? StepKind::kTentacle : StepKind::kProtocell, dt, sink.split_this_tick);
    }
  }
  r.safety_clips = the_board.safety_counters().total();
  r.engine_errors = the_board.counters().engine_errors;
  r.remote_ir = the_link.counters().remote_ir;
  r.ok =
      r.engine_errors == 0U && r.protocell_steps > 0U && r.tentacle_steps > 0U && r.remote_ir > 0U && r.tx_frames > 0U;
  return r;
}

}  // namespace target

namespace target {

WorstTickResult run_worst_tick(const StepProbe& probe, bool virtual_inputs) {
  WorstTickResult w;
  BoardResult r;
  r.digest = 2166136261U;
  sink.r = &r;
  // A board whose every engine has a full pool in one region: the split
  // threshold at its maximum, so nothing splits while the pools fill.
  // Tentacles every second (the shortest period allowed), so their 96
  // exemplars fill in 100 s.
  board::BoardConfig cfg;
  cfg.board_id = 1U;
  cfg.seed = 11U;
  cfg.neighbours[0] = 2U;
  cfg.neighbour_count = 1U;
  cfg.tentacle_period_s = 1.0f;
  cfg.sma_activation_s = 0.5f;
  cfg.protocell_params.split_threshold = 4096.0f;
  cfg.tentacle_params.split_threshold = 4096.0f;
  // With virtual inputs: the longer exemplars (and smaller pools) of every
  // node, and the neighbour's activity arriving once a second.
  cfg.protocell_params.virtual_inputs = virtual_inputs;
  cfg.tentacle_params.virtual_inputs = virtual_inputs;
  neighbour_shares_activity = virtual_inputs;
  boardlink::LinkConfig lc;
  lc.node_id = cfg.board_id;
  store.erase();
  hal.t_us = 0U;  // the board's clock starts again
  if (!the_link.init(lc, &store, &sink) || !the_board.init(&hal, the_link.sink(), cfg)) return w;
  (void)the_link.attach(&the_board, 0U);
  constexpr uint32_t kTicksPerTentacle = 100U;
  if (!host_queue.init(host_frames, bus::kMaxTransferFrames) || !host.init(&host_queue, kHostId)) return w;
  for (uint32_t i = 0; i < kWorstTickAt - 1U; ++i) (void)timed_tick(probe, i, &r);
  // The tick before: every node's split criteria are lowered to their
  // minimum over the bus (applied at once), so each engine splits its whole
  // pool at its next step: all four in the round from tick kWorstTickAt,
  // where a Tentacle period starts with a Protocell step (the Tentacles
  // step in the three ticks after it).
  const cbla::ParamId ids[] = {cbla::ParamId::kSplitThreshold, cbla::ParamId::kSplitErrorThreshold,
                               cbla::ParamId::kSplitLockSteps, cbla::ParamId::kSplitQualityThreshold};
  const float lowest[] = {2.0f, 0.0f, 0.0f, 0.0f};
  bool sent = true;
  for (uint8_t node = 0U; node < board::kNodesPerBoard; ++node) sent = sent && config_set(node, ids, lowest, 4U);
  (void)timed_tick(probe, kWorstTickAt - 1U, &r);
  for (uint8_t node = 0U; node < board::kNodesPerBoard; ++node) {
    const cbla::Engine* e = the_board.engine(node);
    if (e != nullptr && e->tree().count() == 1U && e->tree().region(0).exemplars.count == e->tree().pool().capacity())
      ++w.full_pools;
  }
  // The tick itself, with a configuration write arriving in it.
  const uint32_t writes = store.writes();
  uint32_t pending_before[board::kNodesPerBoard] = {};
  const cbla::ParamId ridge_id[] = {cbla::ParamId::kRidge};
  const float ridge[] = {the_board.engine(0U)->params().ridge * 2.0f};
  sent = sent && config_set(0U, ridge_id, ridge, 1U);
  for (uint8_t node = 0U; node < board::kNodesPerBoard; ++node) {
    pending_before[node] = the_board.engine(node)->tree().counters().splits;
  }
  for (uint32_t i = kWorstTickAt; i < kWorstTickAt + kWorstRoundTicks; ++i) {
    const uint32_t dt = timed_tick(probe, i, &r);
    if (dt > w.tick_instr) w.tick_instr = dt;
  }
  w.config_writes = store.writes() - writes;
  for (uint8_t node = 0U; node < board::kNodesPerBoard; ++node) {
    const cbla::Engine* e = the_board.engine(node);
    if (e->split_pending() || e->tree().counters().splits != pending_before[node]) ++w.splitting_engines;
  }
  // Every tick after it, until two Tentacle periods later (the children
  // split again, the Protocell's every few steps).
  w.max_instr = w.tick_instr;
  for (uint32_t i = kWorstTickAt + kWorstRoundTicks; i <= kWorstTickAt + 2U * kTicksPerTentacle; ++i) {
    const uint32_t dt = timed_tick(probe, i, &r);
    if (dt > w.max_instr) w.max_instr = dt;
  }
  for (uint8_t node = 0U; node < board::kNodesPerBoard; ++node) w.splits += the_board.engine(node)->split_count();
  w.digest = r.digest;
  w.ok = sent && the_board.counters().engine_errors == 0U;
  return w;
}

}  // namespace target
