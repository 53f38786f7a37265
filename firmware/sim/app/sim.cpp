// The run loop: boots the scenario's boards on their simulated Hals, steps
// the physics and the boards in virtual time, runs the simulated CAN bus
// (and the socketcand endpoint), injects power cuts, and writes the run
// folder (steps.csv, bus.log, trees/, summary.json: docs/simulator.md)
// through the writers of this folder.
#include "sim.h"

#include <sys/stat.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <stdexcept>
#include <thread>
#include <vector>

#include "board/board.h"
#include "bus/can_id.h"
#include "bus/messages.h"
#include "bus_log.h"
#include "endpoint.h"
#include "file_config_store.h"
#include "link/board_link.h"
#include "node_stats.h"
#include "run_folder.h"
#include "sim_board.h"
#include "sim_hal.h"
#include "simbus/sim_bus.h"
#include "simbus/socketcand_bridge.h"
#include "simbus/socketcand_server.h"
#include "steps_writer.h"
#include "summary.h"
#include "tree_json.h"

namespace cbla::sim {

namespace {

constexpr uint32_t kHostMailboxDepth = 64U;  // socketcand clients' frames on their way to the bus
// A round takes one tick per Tentacle (three, or one Protocell period at
// most each); a bound so a board that never closes its round cannot hold
// the run open.
constexpr uint64_t kRoundCompletionMaxUs = 1000000U;
// Bus events run after the last tick to empty the controllers' mailboxes
// (Runner::drain_bus): far more than 32 frames per port of a scenario need.
constexpr int kDrainMaxEvents = 1000000;

// A board's store is its EEPROM: written in place, so it must be a file of
// the run folder, never a link to somewhere else (it would be overwritten).
void check_store_file(const std::string& path) {
  struct stat st;
  if (::lstat(path.c_str(), &st) != 0) return;  // missing: created erased at the first write
  if (S_ISLNK(st.st_mode))
    throw std::runtime_error(path + " is a symbolic link: refused (a board's store is written in place; remove it)");
  if (!S_ISREG(st.st_mode) || st.st_nlink > 1)
    throw std::runtime_error(path + " is not a plain file of the run folder (a folder, or a file with other hard " +
                             "links): refused (a board's store is written in place; remove it)");
}

class Runner final : public BoardEvents {
 public:
  Runner(const Scenario& sc, const std::string& path, const RunOptions& opt) : sc_(sc), path_(path), opt_(opt) {}

  RunResult run();
  void on_step(size_t bi, const board::StepEvent& ev) override;
  void on_ir(size_t bi, uint16_t ir, uint64_t t_us) override;

 private:
  void write_trees(const std::string& suffix) const {
    sim::write_trees(opt_.out_dir, boards_, static_cast<double>(clock_us_) * 1e-6, suffix);
  }
  void boot_board(size_t i, bool with_bus);
  void power_off(size_t i, float off_s);
  void apply_power_cycles();
  void setup_bus();
  void bus_tick();
  void drain_bus();
  void write_summary(const RunResult& r) const;
  NodeStats& stats(size_t bi, uint8_t node) { return stats_[bi * board::kNodesPerBoard + node]; }
  bool round_open() const {
    return std::any_of(boards_.begin(), boards_.end(),
                       [](const SimBoard& b) { return b.powered && b.board->tentacle_round_open(); });
  }

  const Scenario& sc_;
  std::string path_;
  RunOptions opt_;
  uint64_t seed_ = 1;
  double duration_ = 0.0;
  uint64_t clock_us_ = 0;
  physics::Occupants room_;
  std::vector<SimBoard> boards_;
  std::vector<NodeStats> stats_;
  std::unique_ptr<StepsWriter> steps_;
  std::unique_ptr<BusLog> bus_log_;
  // The IrShares the bus itself lost (dropped, or delivered corrupted), seen
  // by a listener with the boards' own rule (boardlink::BoardLink::note_ir_seq):
  // the truth the boards' ir_shares_missed is checked against (tools/soak.py).
  struct IrWatch {
    bool seen = false;
    uint8_t last_seq = 0U;
    uint64_t last_us = 0U;
    uint64_t lost = 0U;
  };
  IrWatch ir_watch_[128] = {};
  uint64_t ir_lost_on_bus_ = 0U;
  void watch_ir_share(const simbus::Delivery& d);
  uint64_t step_count_ = 0;
  std::unique_ptr<simbus::SimBus> bus_;
  std::unique_ptr<simbus::SocketcandServer> server_;
  int host_port_ = simbus::kInvalidPort;
  size_t next_light_event_ = 0;    // scenario light_events applied so far
  std::vector<bool> cycle_done_;   // per scenario power cycle
  std::vector<bool> cycle_armed_;  // during_config_write cycles waiting for the write
};

void Runner::setup_bus() {
  simbus::SimBusConfig bc;
  bc.bitrate = sc_.bitrate;
  bus_ = std::make_unique<simbus::SimBus>(bc);
  simbus::SimBusFaults f;
  f.seed = seed_ * 7919ULL + 17ULL;
  f.drop_probability = sc_.drop_probability;
  f.bitflip_probability = sc_.bitflip_probability;
  f.error_frame_probability = sc_.error_frame_probability;
  bus_->set_faults(f);
  for (SimBoard& b : boards_) {
    b.port = bus_->attach("board" + std::to_string(b.spec.id));
    if (b.port == simbus::kInvalidPort)
      throw std::runtime_error("bus: cannot attach board " + std::to_string(b.spec.id));
  }
  bus_->add_listener([this](const simbus::Delivery& d) { watch_ir_share(d); });
  if (opt_.bus_log) {
    bus_log_ = std::make_unique<BusLog>(opt_.out_dir + "/bus.log");
    bus_->add_listener([this](const simbus::Delivery& d) { bus_log_->write(d); });
  }
  if (!opt_.socketcand.empty()) {
    simbus::SocketcandServerConfig sc;
    if (!parse_host_port(opt_.socketcand, &sc.host, &sc.port))
      throw ScenarioError("--socketcand needs IPV4:PORT (port 0..65535), got '" + opt_.socketcand + "'");
    server_ = std::make_unique<simbus::SocketcandServer>(sc);
    std::string err;
    if (!server_->start(&err)) throw std::runtime_error("socketcand: " + err);
    // Deep enough for a whole 56-frame transfer in one tick; what does not
    // fit waits in the server's inbox (socketcand_bridge.h).
    host_port_ = bus_->attach("host", kHostMailboxDepth);
    simbus::bridge_bus_to_server(*bus_, *server_, host_port_);
    std::fprintf(stderr, "cbla-sim: socketcand endpoint %s:%u channel can0\n", sc.host.c_str(),
                 static_cast<unsigned>(server_->port()));
  }
}

void Runner::bus_tick() {
  for (SimBoard& b : boards_) {
    if (!b.powered) continue;
    b.link->poll(clock_us_);  // heartbeat, reassembly timeouts, paced tree dumps
    // Hand frames to the controller mailbox while it has room.
    while (const bus::CanFrame* f = b.link->peek()) {
      if (bus_->tx_pending(b.port) >= 32U || !bus_->send(b.port, *f)) break;
      b.link->pop_frame(nullptr);
    }
  }
  if (server_) simbus::inject_client_frames(*server_, *bus_, host_port_);
  bus_->advance_to(clock_us_);
  for (size_t i = 0; i < boards_.size(); ++i) {
    SimBoard& b = boards_[i];
    simbus::Delivery d;
    while (b.powered && bus_->receive(b.port, &d)) {
      b.link->on_frame(d.frame, d.timestamp_us);
      if (b.store && b.store->medium().power_lost()) {
        // An injected cut hit the store write this frame caused: the board
        // dies here, before it can answer.
        float off_s = 1.0f;
        for (size_t c = 0; c < sc_.power_cycles.size(); ++c) {
          if (cycle_armed_[c] && !cycle_done_[c] && sc_.power_cycles[c].board == b.spec.id) {
            cycle_done_[c] = true;
            off_s = sc_.power_cycles[c].off_s;
          }
        }
        ++b.power_cuts_mid_write;
        power_off(i, off_s);
      }
    }
  }
}

// The frames the boards (and the host) handed to their CAN controllers by
// the last tick are on the wire within milliseconds, whatever ended the
// run: the bus runs on until every mailbox is empty, so bus.log, a
// socketcand client and the summary's bus counters have every frame sent.
// The boards tick no more, so what they would receive is never read and
// no step, record or counter of theirs changes (docs/simulator.md, "The end of a run").
void Runner::drain_bus() {
  // Bounded: every iteration completes a delivery, an error frame or an
  // intermission, and the mailboxes hold a few hundred frames at most.
  for (int i = 0; i < kDrainMaxEvents; ++i) {
    const uint64_t next = bus_->next_event_us();
    if (next == std::numeric_limits<uint64_t>::max()) return;
    bus_->advance_to(std::max(next, bus_->now_us() + 1U));
  }
}

void Runner::power_off(size_t i, float off_s) {
  SimBoard& b = boards_[i];
  b.powered = false;
  ++b.power_cuts;
  b.back_on_us = clock_us_ + static_cast<uint64_t>(std::llround(static_cast<double>(off_s) * 1e6));
  if (bus_) bus_->set_online(b.port, false);  // its mailbox is lost with it
  // Unpowered outputs: LED dark, wires cold.
  b.hal->set_led_duty(0.0f);
  for (uint8_t t = 0; t < board::kTentacles; ++t) {
    for (uint8_t w = 0; w < board::kWiresPerTentacle; ++w) b.hal->set_sma(t, w, false);
  }
  std::fprintf(stderr, "cbla-sim: board %u: power off at %.2f s%s\n", static_cast<unsigned>(b.spec.id),
               static_cast<double>(clock_us_) * 1e-6,
               b.store && b.store->medium().power_lost() ? " (in the middle of a configuration write)" : "");
}

void Runner::apply_power_cycles() {
  for (size_t c = 0; c < sc_.power_cycles.size(); ++c) {
    const PowerCycle& pc = sc_.power_cycles[c];
    if (cycle_done_[c] || cycle_armed_[c] || static_cast<double>(clock_us_) < static_cast<double>(pc.at_s) * 1e6)
      continue;
    for (size_t i = 0; i < boards_.size(); ++i) {
      SimBoard& b = boards_[i];
      if (b.spec.id != pc.board) continue;
      if (!pc.during_config_write) {
        cycle_done_[c] = true;
        if (b.powered) power_off(i, pc.off_s);
      } else if (b.store) {
        cycle_armed_[c] = true;  // bus_tick cuts the power when the write happens
        b.store->medium().cut_next_write_after(pc.cut_after_bytes);
      } else {
        cycle_done_[c] = true;  // no store (no bus): nothing is ever written
      }
    }
  }
  for (size_t i = 0; i < boards_.size(); ++i) {
    SimBoard& b = boards_[i];
    if (b.powered || clock_us_ < b.back_on_us) continue;
    boot_board(i, bus_ != nullptr);
    if (bus_) bus_->set_online(b.port, true);
    std::fprintf(stderr, "cbla-sim: board %u: power on at %.2f s\n", static_cast<unsigned>(b.spec.id),
                 static_cast<double>(clock_us_) * 1e-6);
  }
}

void Runner::on_ir(size_t bi, uint16_t ir, uint64_t t_us) {
  if (boards_[bi].link) return;  // BoardLink shares it on the bus
  // Direct delivery to every other board (the simulated CAN bus replaces
  // this when attached; see docs/simulator.md).
  const uint8_t src = boards_[bi].spec.id;
  for (size_t j = 0; j < boards_.size(); ++j) {
    if (j == bi) continue;
    for (uint8_t n : boards_[j].spec.neighbours) {
      if (n == src && boards_[j].powered) boards_[j].board->on_remote_ir(src, ir, t_us);
    }
  }
}

void Runner::on_step(size_t bi, const board::StepEvent& ev) {
  ++step_count_;
  const physics::ProtocellParams& pp = sc_.protocell_physics;
  NodeStats& ns = stats(bi, ev.node);
  const float m0 = ev.record->m[0];
  ns.record(ev, ns.protocell && pp.band_enabled && m0 >= pp.band_lo_duty && m0 <= pp.band_hi_duty);
  if (steps_) steps_->write({ev, static_cast<unsigned>(boards_[bi].spec.id), kNodeNames[ev.node]});
}

void Runner::watch_ir_share(const simbus::Delivery& d) {
  bus::CanId id;
  if (bus::parse_id(d.frame.id, &id) != bus::IdError::kOk || id.kind != bus::Kind::kIrShare) return;
  if (d.corrupted || d.frame.len < 2U || id.source >= 128U) return;  // a corrupted share counts as lost
  cbla_IrShare m = cbla_IrShare_init_zero;
  // One frame: the payload, then the tail byte.
  if (bus::decode(d.frame.data, d.frame.len - 1U, &m) != bus::DecodeStatus::kOk) return;
  IrWatch& w = ir_watch_[id.source];
  const uint8_t seq = static_cast<uint8_t>(m.seq & 0xFFU);
  if (w.seen) {
    const int gap = boardlink::BoardLink::ir_seq_gap(w.last_seq, seq, d.timestamp_us - w.last_us);
    if (gap > 0) {
      ir_lost_on_bus_ += static_cast<uint64_t>(gap);
      w.lost += static_cast<uint64_t>(gap);
    }
    if (gap < 0 && d.timestamp_us - w.last_us < boardlink::BoardLink::kIrRestartUs) return;
  }
  w.seen = true;
  w.last_seq = seq;
  w.last_us = d.timestamp_us;
}

void Runner::write_summary(const RunResult& res) const {
  const SummaryInput in{sc_,     path_,  seed_, opt_.policy, res,           static_cast<double>(clock_us_) * 1e-6,
                        boards_, stats_, room_, bus_.get(),  server_.get(), host_port_};
  nlohmann::json summary = summary_json(in);
  if (bus_ != nullptr) {
    summary["bus"]["ir_shares_lost"] = ir_lost_on_bus_;
    nlohmann::json by = nlohmann::json::object();
    for (size_t src = 1U; src < 128U; ++src)
      if (ir_watch_[src].seen) by[std::to_string(src)] = ir_watch_[src].lost;
    summary["bus"]["ir_shares_lost_by_source"] = by;
    // Every frame handed to a controller (the host's included) is
    // transmitted (`frames`), lost with its board's power (`flushed`) or
    // still in a mailbox when the run ended (`unsent`: 0, drain_bus).
    uint64_t queued = 0U, flushed = 0U, unsent = 0U;
    for (int p = 0; p < bus_->port_count(); ++p) {
      const simbus::PortStats ps = bus_->port_stats(p);
      queued += ps.tx_queued;
      flushed += ps.tx_flushed;
      unsent += bus_->tx_pending(p);
    }
    summary["bus"]["frames_queued"] = queued;
    summary["bus"]["frames_flushed"] = flushed;
    summary["bus"]["frames_unsent"] = unsent;
  }
  if (opt_.progress) print_wake_order(summary);
  write_json(opt_.out_dir + "/summary.json", summary);
}

// (Re)starts board i: a fresh Board (and BoardLink on the board's store),
// as after power-on. The physics and the store outlive it.
void Runner::boot_board(size_t i, bool with_bus) {
  SimBoard& b = boards_[i];
  b.board = std::make_unique<board::Board>();
  b.powered = true;
  ++b.boots;
  board::BoardConfig cfg;
  cfg.board_id = b.spec.id;
  cfg.protocell = b.spec.protocell;
  cfg.tentacles = b.spec.tentacles;
  cfg.policy = opt_.policy;
  cfg.seed = seed_;
  // The scenario's "virtual_inputs" is every node's default; a node's own
  // "virtual_inputs" in "params" overrides it, --virtual-inputs overrides both.
  cbla::EngineParams protocell_base = cbla::EngineParams::protocell_defaults();
  cbla::EngineParams tentacle_base = cbla::EngineParams::tentacle_defaults();
  protocell_base.virtual_inputs = tentacle_base.virtual_inputs = sc_.virtual_inputs;
  cfg.protocell_params =
      build_params(protocell_base, sc_.idle, sc_.protocell_params, b.spec.protocell_params, "params.protocell");
  cfg.tentacle_params =
      build_params(tentacle_base, sc_.idle, sc_.tentacle_params, b.spec.tentacle_params, "params.tentacle");
  cfg.safety = sc_.safety;
  cfg.sma_activation_s = sc_.sma_activation_s;
  cfg.neighbour_timeout_s = sc_.neighbour_timeout_s;
  cfg.protocell_candidate_span = sc_.protocell_candidate_span;
  cfg.protocell_inputs = sc_.protocell_inputs;
  if (opt_.virtual_inputs >= 0)
    cfg.protocell_params.virtual_inputs = cfg.tentacle_params.virtual_inputs = opt_.virtual_inputs == 1;
  cfg.neighbour_count = static_cast<uint8_t>(b.spec.neighbours.size());
  for (size_t k = 0; k < b.spec.neighbours.size() && k < board::kMaxNeighbours; ++k)
    cfg.neighbours[k] = b.spec.neighbours[k];
  board::BoardSink* sink = b.sink.get();
  if (with_bus) {
    // The board's bus service; what it hears from the board it passes on
    // to the Sink (CSV, metrics). Config persists in DIR/config/.
    if (!b.store) {
      make_dir(opt_.out_dir + "/config");
      const std::string store = opt_.out_dir + "/config/board" + std::to_string(b.spec.id) + ".bin";
      check_store_file(store);
      b.store = std::make_unique<FileConfigStore>(store);
    }
    b.store->medium().restore_power();
    b.link = std::make_unique<boardlink::BoardLink>();
    boardlink::LinkConfig lc;
    lc.node_id = b.spec.id;
    // Commissioned over the bus (InstallationSet): the stored id, nodes,
    // neighbours and seed replace the scenario's, as on a Teensy; the run
    // folder still names the board by its scenario id (its place).
    boardlink::Installation inst;
    if (boardlink::load_installation(b.store.get(), &inst)) {
      boardlink::apply_installation(inst, &cfg);
      lc.node_id = inst.board_id;
      std::fprintf(stderr, "cbla-sim: board %u: installation from %s (id %u%s%s)\n", static_cast<unsigned>(b.spec.id),
                   b.store->path().c_str(), static_cast<unsigned>(inst.board_id), inst.name[0] != '\0' ? ", " : "",
                   inst.name);
    }
    lc.decimation[0] = static_cast<uint16_t>(std::min(sc_.telemetry_every, 65535));
    // decimated: the bus is shared (proto/README.md, "Bus load")
    lc.write_defaults_on_missing = false;  // the folder holds only configs set over the bus
    if (!b.link->init(lc, b.store.get(), b.sink.get()))
      throw ScenarioError("board " + std::to_string(b.spec.id) + ": bad CAN node id");
    sink = b.link->sink();
  }
  const char* why = nullptr;
  if (!b.board->init(b.hal.get(), sink, cfg, &why))
    throw ScenarioError("board " + std::to_string(b.spec.id) + ": " + (why ? why : "init failed"));
  if (b.link) {
    const boardlink::LoadResult lr = b.link->attach(b.board.get(), clock_us_);
    if (lr == boardlink::LoadResult::kOk)
      std::fprintf(stderr, "cbla-sim: board %u: configuration from %s\n", static_cast<unsigned>(b.spec.id),
                   b.store->path().c_str());
    else if (lr == boardlink::LoadResult::kOlder)
      std::fprintf(stderr,
                   "cbla-sim: board %u: the newest configuration in %s is damaged; the one before it is loaded "
                   "(FAULT_CONFIG_CORRUPT)\n",
                   static_cast<unsigned>(b.spec.id), b.store->path().c_str());
    else if (lr == boardlink::LoadResult::kCorrupt || lr == boardlink::LoadResult::kRefused)
      std::fprintf(stderr, "cbla-sim: board %u: %s is corrupt, defaults used (FAULT_CONFIG_CORRUPT)\n",
                   static_cast<unsigned>(b.spec.id), b.store->path().c_str());
  }
}

RunResult Runner::run() {
  seed_ = opt_.seed_given ? opt_.seed : sc_.seed;
  duration_ = opt_.duration_s > 0 ? opt_.duration_s : sc_.duration_s;
  const bool with_bus = sc_.bus_enabled || !opt_.socketcand.empty();  // --socketcand implies the bus
  make_dir(opt_.out_dir);
  for (const auto& p : sc_.occupants) {
    if (const char* e = room_.add(p)) throw ScenarioError(std::string("occupant: ") + e);
  }
  boards_.resize(sc_.boards.size());
  stats_.resize(sc_.boards.size() * board::kNodesPerBoard);
  cycle_done_.assign(sc_.power_cycles.size(), false);
  cycle_armed_.assign(sc_.power_cycles.size(), false);
  for (size_t i = 0; i < sc_.boards.size(); ++i) {
    SimBoard& b = boards_[i];
    b.spec = sc_.boards[i];
    b.hal = std::make_unique<SimHal>(sc_, b.spec, seed_, &clock_us_);
    b.sink = std::make_unique<Sink>(this, i);
    boot_board(i, with_bus);
    for (uint8_t n = 0; n < board::kNodesPerBoard; ++n) {
      NodeStats& ns = stats(i, n);
      ns.protocell = n == 0;
    }
  }
  if (with_bus) setup_bus();
  if (opt_.write_steps) steps_ = std::make_unique<StepsWriter>(opt_.out_dir + "/steps.csv", opt_.steps_every);
  const uint64_t tick_us = static_cast<uint64_t>(std::lround(sc_.tick_s * 1e6));
  const uint64_t end_us = static_cast<uint64_t>(std::llround(duration_ * 1e6));
  const uint64_t tree_us = sc_.tree_every_s > 0 ? static_cast<uint64_t>(sc_.tree_every_s * 1e6) : 0;
  uint64_t next_tree = tree_us;
  const auto wall0 = std::chrono::steady_clock::now();
  RunResult res;
  uint64_t tick = 0;
  int last_pct = -1;
  const float dt = static_cast<float>(tick_us) * 1e-6f;
  for (;;) {
    clock_us_ = tick * tick_us;
    // A Tentacle round opened at or before the end (its period ended within
    // the run) completes in the next ticks, so its steps are learned and
    // recorded (docs/simulator.md, "The end of a run").
    if (clock_us_ > end_us && (!round_open() || clock_us_ - end_us > kRoundCompletionMaxUs)) break;
    if (opt_.stop != nullptr && opt_.stop->load()) {
      res.interrupted = true;  // a round still open stays unrecorded: the run stops now
      break;
    }
    const float t = static_cast<float>(static_cast<double>(clock_us_) * 1e-6);
    while (next_light_event_ < sc_.light_events.size() && sc_.light_events[next_light_event_].at_s <= t) {
      for (SimBoard& b : boards_) b.hal->set_room_lux(sc_.light_events[next_light_event_].room_lux);
      ++next_light_event_;
    }
    if (tick > 0) {
      for (SimBoard& b : boards_) b.hal->advance(t, dt, &room_, b.spec.tentacles);
    }
    if (!sc_.power_cycles.empty()) apply_power_cycles();
    for (SimBoard& b : boards_) {
      if (b.powered) b.board->tick();
    }
    if (bus_) bus_tick();
    if (tree_us && clock_us_ >= next_tree) {
      write_trees("_t" + std::to_string(clock_us_ / 1000000));
      next_tree += tree_us;
    }
    if (opt_.realtime) {
      std::this_thread::sleep_until(wall0 + std::chrono::microseconds(clock_us_));
    }
    if (opt_.progress && duration_ >= 60.0) {
      const int pct = static_cast<int>(100 * std::min(clock_us_, end_us) / (end_us ? end_us : 1));
      if (pct / 10 != last_pct / 10) {
        std::fprintf(stderr, "\r[cbla-sim] %3d%%  t=%.0f s", pct, static_cast<double>(t));
        std::fflush(stderr);
        last_pct = pct;
      }
    }
    ++tick;
  }
  if (opt_.progress && duration_ >= 60.0) std::fputc('\n', stderr);
  if (bus_) drain_bus();
  res.simulated_s = static_cast<double>(clock_us_ > end_us ? end_us : clock_us_) * 1e-6;
  res.last_tick_s = static_cast<double>(tick > 0 ? (tick - 1U) * tick_us : 0U) * 1e-6;
  res.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  res.steps = step_count_;
  // A full disk shows only now, when the buffered rest is written.
  if (steps_ && !steps_->close()) throw std::runtime_error("cannot write " + opt_.out_dir + "/steps.csv");
  if (bus_log_ && !bus_log_->close()) throw std::runtime_error("cannot write " + opt_.out_dir + "/bus.log");
  if (server_) {
    server_->stop();
    const simbus::SocketcandStats st = server_->stats();
    std::fprintf(
        stderr,
        "cbla-sim: socketcand: %llu clients (%llu turned away: table full, %llu closed: no handshake, %llu "
        "closed: not reading, %llu closed: idle out of raw mode, %llu evicted: idle while the table was full), "
        "%llu frames from clients, %llu refused (inbox full)\n",
        static_cast<unsigned long long>(st.clients_accepted), static_cast<unsigned long long>(st.clients_rejected),
        static_cast<unsigned long long>(st.clients_reaped_handshake),
        static_cast<unsigned long long>(st.clients_reaped_stalled),
        static_cast<unsigned long long>(st.clients_reaped_idle), static_cast<unsigned long long>(st.clients_evicted),
        static_cast<unsigned long long>(st.frames_from_clients), static_cast<unsigned long long>(st.inbox_overflow));
  }
  write_trees("");
  write_summary(res);
  return res;
}

}  // namespace

RunResult run(const Scenario& scenario, const std::string& scenario_path, const RunOptions& options) {
  Runner r(scenario, scenario_path, options);
  return r.run();
}

}  // namespace cbla::sim
