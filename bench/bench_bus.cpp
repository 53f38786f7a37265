// Bus budget of the board-side bus service: real board::Boards on a simple
// deterministic environment, their real BoardLinks (default telemetry: IR
// share every Protocell step = 20 Hz, Protocell telemetry every 10th step,
// Tentacle telemetry every step, 1 Hz heartbeat), frames through the real
// encoder and transfer layer onto the SimBus (1 Mbit/s, exact bit times).
//
// Figures (one per line):
//   bus_load_per_board_pct, bus_frames_per_s_per_board   one board, 100 s window
//   boards_under_50pct_load   largest N whose measured total load is < 50 %
//   ir_latency_mean_us, ir_latency_max_us   IrShare latency with that many
//     boards: from the sample (Board's on_ir_sample) to the end of its frame
//     at the receivers, i.e. queueing in BoardLink + controller + arbitration
//     + transmission.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include "../test/native/support/env_hal.h"
#include "board/board.h"
#include "bus/can_id.h"
#include "bus/messages.h"
#include "cbla/prng.h"
#include "link/board_link.h"
#include "simbus/sim_bus.h"

namespace {

constexpr uint64_t kTickUs = 10000U;
// The controller model: two TX mailboxes for ordinary traffic, and one
// mailbox kept for IrShare (FlexCAN has 16 message buffers; a dedicated one
// means an IrShare never waits behind a low-priority frame of its own board
// that keeps losing arbitration). Each is a SimBus port of the board.
constexpr uint32_t kMailboxes = 2U;
constexpr uint32_t kIrMailboxes = 1U;

bool is_ir(const bus::CanFrame& f) {
  return ((f.id >> bus::kKindShift) & bus::kKindMask) == static_cast<uint32_t>(bus::Kind::kIrShare);
}

using cbla_test::EnvHal;

// Records when each IrShare was sampled (its seq is the count of samples so far).
class IrClock final : public board::BoardSink {
 public:
  uint64_t sampled_us[256] = {};
  uint32_t n = 0;
  void on_step(const board::StepEvent&) override {}
  void on_ir_sample(uint16_t, uint64_t t_us) override { sampled_us[n++ & 0xFFU] = t_us; }
};

struct Node {
  uint64_t clock = 0;
  std::unique_ptr<EnvHal> hal;
  std::unique_ptr<board::Board> board;
  std::unique_ptr<boardlink::BoardLink> link;
  IrClock ir;
  int port = -1, ir_port = -1;
  uint64_t start = 0;
  bool started = false;
  uint64_t next_tick = 0;
};

struct Result {
  double load_pct = 0.0;
  double frames_per_s = 0.0;
  double ir_mean_us = 0.0;
  double ir_max_us = 0.0;
  uint64_t ir_count = 0;
  uint64_t tx_overflow = 0;
};

// spread_s: boards power up at deterministic phases spread over this
// interval (0 = every board starts at t = 0, all groups synchronised).
Result run(int n_boards, double warmup_s, double window_s, double spread_s) {
  cbla::simbus::SimBus bus;
  std::vector<std::unique_ptr<Node>> nodes;
  for (int i = 0; i < n_boards; ++i) {
    auto nd = std::make_unique<Node>();
    const uint8_t id = static_cast<uint8_t>(i + 1);
    // Golden-ratio spacing spreads the start phases evenly for any N.
    const double frac = std::fmod(static_cast<double>(i) * 0.6180339887, 1.0);
    nd->start = static_cast<uint64_t>(frac * spread_s * 1e6);
    nd->next_tick = nd->start;
    nd->port = bus.attach("board" + std::to_string(id), kMailboxes);
    nd->ir_port = bus.attach("board" + std::to_string(id) + ".ir", kIrMailboxes, 4U);
    nodes.push_back(std::move(nd));
  }
  auto boot = [&](Node& nd, uint8_t id, int i) {
    nd.clock = nd.start;
    nd.hal = std::make_unique<EnvHal>(1000U + id, &nd.clock);
    nd.board = std::make_unique<board::Board>();
    nd.link = std::make_unique<boardlink::BoardLink>();
    boardlink::LinkConfig lc;
    lc.node_id = id;
    if (!nd.link->init(lc, nullptr, &nd.ir)) std::abort();
    board::BoardConfig cfg;
    cfg.board_id = id;
    cfg.seed = id;
    cfg.neighbour_count = 0;
    if (id > 1) cfg.neighbours[cfg.neighbour_count++] = static_cast<uint8_t>(id - 1);
    if (i + 1 < n_boards) cfg.neighbours[cfg.neighbour_count++] = static_cast<uint8_t>(id + 1);
    if (!nd.board->init(nd.hal.get(), nd.link->sink(), cfg)) std::abort();
    if (nd.link->attach(nd.board.get(), nd.clock) != boardlink::LoadResult::kNoStore) std::abort();  // no store given
    nd.started = true;
  };
  const uint64_t warm_us = static_cast<uint64_t>(warmup_s * 1e6);
  const uint64_t end_us = warm_us + static_cast<uint64_t>(window_s * 1e6);
  cbla::simbus::LatencyStats ir_lat;
  bool measuring = false;
  bus.add_listener([&](const cbla::simbus::Delivery& d) {
    bus::CanId id;
    if (!measuring || bus::parse_id(d.frame.id, &id) != bus::IdError::kOk || id.kind != bus::Kind::kIrShare) return;
    if (d.frame.len < 2 || id.source < 1 || id.source > nodes.size()) return;
    cbla_IrShare m;
    if (bus::decode(d.frame.data, d.frame.len - 1U, &m) != bus::DecodeStatus::kOk) return;
    const uint64_t t0 = nodes[id.source - 1]->ir.sampled_us[m.seq & 0xFFU];
    if (d.timestamp_us >= t0) ir_lat.add((d.timestamp_us - t0) * 1000U);
  });
  uint64_t now = 0;
  while (now < end_us) {
    if (!measuring && now >= warm_us) {
      bus.reset_stats();
      measuring = true;
    }
    uint64_t next = end_us;
    for (auto& nd : nodes) next = std::min(next, nd->next_tick);
    next = std::min(next, bus.next_event_us());
    if (next <= now) next = now + 1U;  // advance_to(now) would be a no-op
    bus.advance_to(next);
    now = next;
    for (size_t i = 0; i < nodes.size(); ++i) {
      auto& nd = nodes[i];
      if (!nd->started && nd->start <= now) boot(*nd, static_cast<uint8_t>(i + 1), static_cast<int>(i));
      if (nd->started && nd->next_tick <= now) {
        nd->clock = now;
        nd->board->tick();
        nd->link->poll(now);
        nd->next_tick += kTickUs;
      }
      if (!nd->started) continue;
      cbla::simbus::Delivery d;
      while (bus.receive(nd->port, &d)) nd->link->on_frame(d.frame, d.timestamp_us);
      while (bus.receive(nd->ir_port, &d)) {}  // the IR mailbox's port only transmits
      while (const bus::CanFrame* f = nd->link->peek()) {
        const int port = is_ir(*f) ? nd->ir_port : nd->port;
        if (bus.tx_pending(port) >= (is_ir(*f) ? kIrMailboxes : kMailboxes)) break;
        if (!bus.send(port, *f)) break;
        nd->link->pop_frame(nullptr);
      }
    }
  }
  Result r;
  const cbla::simbus::BusStats s = bus.bus_stats();
  r.load_pct = s.load_pct();
  r.frames_per_s = static_cast<double>(s.frames) / window_s;
  r.ir_mean_us = ir_lat.mean_us();
  r.ir_max_us = ir_lat.max_us();
  r.ir_count = ir_lat.count;
  for (auto& nd : nodes) r.tx_overflow += nd->started ? nd->link->tx_counters().overflow : 0U;
  return r;
}

}  // namespace

int main() {
  // Boards power up at phases spread over one Tentacle period (12.5 s), as
  // boards switched on by hand do; the measurement starts once all run.
  constexpr double kSpread = 12.5, kWarm = 14.0;
  // One board: 100 s = 8 Tentacle periods.
  const Result one = run(1, 5.0, 100.0, 0.0);
  std::printf("bus_load_per_board_pct=%.3f %%\n", one.load_pct);
  std::printf("bus_frames_per_s_per_board=%.1f frames/s\n", one.frames_per_s);
  // Largest N with a measured total load < 50 %: bisection over the node-id
  // space (1..126; 127 is the host's), 50 s windows (four Tentacle periods).
  constexpr double kWindow = 50.0;
  auto load_of = [&](int n) { return run(n, kWarm, kWindow, kSpread).load_pct; };
  int lo = 1, hi = 126;
  if (load_of(hi) < 50.0) {
    lo = hi;
  } else {
    while (hi - lo > 1) {
      const int mid = (lo + hi) / 2;
      if (load_of(mid) < 50.0)
        lo = mid;
      else
        hi = mid;
    }
  }
  const Result loaded = run(lo, kWarm, kWindow, kSpread);
  std::printf("boards_under_50pct_load=%d boards (measured load %.2f %%, tx_overflow %llu)\n", lo, loaded.load_pct,
              static_cast<unsigned long long>(loaded.tx_overflow));
  std::printf("ir_latency_mean_us=%.1f us\n", loaded.ir_mean_us);
  std::printf("ir_latency_max_us=%.1f us\n", loaded.ir_max_us);
  std::printf("ir_latency_samples=%llu\n", static_cast<unsigned long long>(loaded.ir_count));
  // Worst case for comparison: the same boards all powered up together, so
  // every Tentacle group's telemetry lands in the same instant.
  const Result sync = run(lo, 2.0, kWindow, 0.0);
  std::printf("ir_latency_max_us_synchronised_start=%.1f us (load %.2f %%)\n", sync.ir_max_us, sync.load_pct);
  return 0;
}
