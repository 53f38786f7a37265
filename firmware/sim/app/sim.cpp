#include "sim.h"
#include "thinned_series.h"

#include <arpa/inet.h>
#include <sys/stat.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <algorithm>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <thread>
#include <vector>

#include "board/board.h"
#include "file_config_store.h"
#include "link/board_link.h"
#include "bus/messages.h"
#include "bus/transfer.h"
#include "simbus/sim_bus.h"
#include "simbus/socketcand_bridge.h"
#include "simbus/socketcand_server.h"

namespace cbla::sim {

using nlohmann::json;

namespace {

void make_dir(const std::string& p) {
  std::string cur;
  for (size_t i = 0; i <= p.size(); ++i) {
    if (i == p.size() || p[i] == '/') {
      if (!cur.empty()) ::mkdir(cur.c_str(), 0755);
    }
    if (i < p.size()) cur += p[i];
  }
  struct stat st;
  if (stat(p.c_str(), &st) != 0 || !S_ISDIR(st.st_mode)) throw std::runtime_error("cannot create directory " + p);
}

const char* kNodeNames[board::kNodesPerBoard] = {"protocell", "tentacle1", "tentacle2", "tentacle3"};
constexpr uint32_t kHostMailboxDepth = 64U;  // socketcand clients' frames on their way to the bus

// Hal on the physical models of one cluster.
class SimHal final : public board::Hal {
 public:
  SimHal(const Scenario& sc, const BoardSpec& b, uint64_t seed, const uint64_t* clock_us)
      : clock_(clock_us),
        protocell_(protocell_params(sc, b), seed * 1000 + b.id * 10 + 0),
        ir_(ir_params(sc, b), seed * 1000 + b.id * 10 + 1) {
    for (uint8_t k = 0; k < board::kTentacles; ++k)
      tentacles_.emplace_back(sc.tentacle_physics, seed * 1000 + b.id * 10 + 2 + k);
  }
  static physics::ProtocellParams protocell_params(const Scenario& sc, const BoardSpec& b) {
    physics::ProtocellParams p = sc.protocell_physics;
    p.x_m = b.x_m;
    p.y_m = b.y_m;
    return p;
  }
  static physics::IrParams ir_params(const Scenario& sc, const BoardSpec& b) {
    physics::IrParams p = sc.ir_physics;
    p.x_m = b.x_m;
    p.y_m = b.y_m;
    p.facing_deg = b.facing_deg;
    return p;
  }
  void advance(float t, float dt, const physics::Occupants* room, uint8_t n_tentacles) {
    float dist = 0.0f;
    for (uint8_t k = 0; k < n_tentacles; ++k) {
      tentacles_[k].update(t, dt);
      dist += tentacles_[k].ir_disturbance_counts();
    }
    ir_.set_disturbance_counts(dist);
    ir_.update(t, dt, room);
    protocell_.update(t, dt, room);
  }
  uint64_t now_us() override { return *clock_; }
  uint16_t read_ambient_light() override { return protocell_.read_counts(); }
  uint16_t read_ir() override { return ir_.read_counts(); }
  void set_led_duty(float d) override { protocell_.set_duty(d); }
  void set_sma(uint8_t t, uint8_t w, bool on) override {
    if (t >= board::kTentacles || w >= board::kWiresPerTentacle) return;
    wires_[t][w] = on;
    tentacles_[t].set_drive(wires_[t][0] ? 1.0f : 0.0f, wires_[t][1] ? 1.0f : 0.0f);
  }
  bool read_accel(uint8_t t, board::AccelCounts* out) override {
    if (t >= board::kTentacles) return false;
    const physics::AccelCounts a = tentacles_[t].read_accel();
    out->x = a.x;
    out->y = a.y;
    out->z = a.z;
    return true;
  }
  float wire_temp(uint8_t t, uint8_t w) const {
    return tentacles_[t].wire_temp_c(w == 0 ? physics::SmaWire::kLeft : physics::SmaWire::kRight);
  }

 private:
  const uint64_t* clock_;
  physics::ProtocellModel protocell_;
  physics::IrModel ir_;
  std::vector<physics::TentacleModel> tentacles_;
  bool wires_[board::kTentacles][2] = {};
};

struct RegionStats {
  uint64_t n = 0;
  double sum_m = 0.0;
  ThinnedSeries value, error;  // per step in this region
  double first_t = 0.0, last_t = 0.0;
};

struct NodeStats {
  std::string key;
  bool protocell = false;
  ThinnedSeries m;  // M(t) per step, for the quarter/half metrics
  std::vector<std::pair<double, double>> idle_intervals;
  bool in_idle = false;
  double idle_start = 0.0;
  uint64_t idle_steps = 0, stale_steps = 0, band_steps = 0;
  uint8_t last_region_count = 1;
  std::map<int, RegionStats> regions;
};

class Runner;

class Sink final : public board::BoardSink {
 public:
  Sink(Runner* r, size_t index) : runner_(r), index_(index) {}
  void on_step(const board::StepEvent& ev) override;
  void on_ir_sample(uint16_t ir, uint64_t t_us) override;

 private:
  Runner* runner_;
  size_t index_;
};

struct SimBoard {
  BoardSpec spec;
  // On the simulated bus: the portable bus service (the same BoardLink as on
  // the Teensy) on its port, with its config stored in the run folder.
  std::unique_ptr<boardlink::BoardLink> link;
  std::unique_ptr<FileConfigStore> store;
  int port = simbus::kInvalidPort;
  std::unique_ptr<SimHal> hal;
  std::unique_ptr<board::Board> board;
  std::unique_ptr<Sink> sink;
  // Power-cycle fault injection (scenario "power_cycles").
  bool powered = true;
  uint64_t back_on_us = 0;
  uint32_t boots = 0;
  uint32_t power_cuts = 0, power_cuts_mid_write = 0;
};

class Runner {
 public:
  Runner(const Scenario& sc, const std::string& path, const RunOptions& opt) : sc_(sc), path_(path), opt_(opt) {}

  RunResult run();
  void on_step(size_t bi, const board::StepEvent& ev);
  void on_ir(size_t bi, uint16_t ir, uint64_t t_us);

 private:
  void write_trees(const std::string& suffix);
  void boot_board(size_t i, bool with_bus);
  void power_off(size_t i, float off_s);
  void apply_power_cycles();
  void setup_bus();
  void bus_tick();
  void write_summary(const RunResult& r);
  NodeStats& stats(size_t bi, uint8_t node) { return stats_[bi * board::kNodesPerBoard + node]; }

  const Scenario& sc_;
  std::string path_;
  RunOptions opt_;
  uint64_t seed_ = 1;
  float duration_ = 0.0f;
  uint64_t clock_us_ = 0;
  physics::Occupants room_;
  std::vector<SimBoard> boards_;
  std::vector<NodeStats> stats_;
  std::FILE* steps_ = nullptr;
  std::FILE* buslog_ = nullptr;
  uint64_t step_count_ = 0;
  std::unique_ptr<simbus::SimBus> bus_;
  std::unique_ptr<simbus::SocketcandServer> server_;
  int host_port_ = simbus::kInvalidPort;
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
    if (b.port == simbus::kInvalidPort) throw std::runtime_error("bus: cannot attach board " + std::to_string(b.spec.id));
  }
  if (opt_.bus_log) {
    buslog_ = std::fopen((opt_.out_dir + "/bus.log").c_str(), "w");
    if (buslog_ == nullptr) throw std::runtime_error("cannot write " + opt_.out_dir + "/bus.log");
    // python-can "candump -L" log: (timestamp) channel ID#DATA; virtual seconds.
    bus_->add_listener([this](const simbus::Delivery& d) {
      std::fprintf(buslog_, "(%.6f) can0 %08X#", static_cast<double>(d.timestamp_us) * 1e-6, d.frame.id);
      for (uint8_t i = 0; i < d.frame.len && i < bus::kMaxFrameData; ++i) std::fprintf(buslog_, "%02X", d.frame.data[i]);
      std::fputc('\n', buslog_);
    });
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
    if (cycle_done_[c] || cycle_armed_[c] || static_cast<double>(clock_us_) < static_cast<double>(pc.at_s) * 1e6) continue;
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

void Sink::on_step(const board::StepEvent& ev) { runner_->on_step(index_, ev); }
void Sink::on_ir_sample(uint16_t ir, uint64_t t_us) { runner_->on_ir(index_, ir, t_us); }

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
  const cbla::StepRecord& r = *ev.record;
  const double t = static_cast<double>(ev.t_us) * 1e-6;
  const double ts = static_cast<double>(ev.t_select_us) * 1e-6;  // idle is a property of the choice
  ++step_count_;
  NodeStats& ns = stats(bi, ev.node);
  ns.m.push(r.m[0]);
  if (r.idle && !ns.in_idle) {
    ns.in_idle = true;
    ns.idle_start = ts;
  } else if (!r.idle && ns.in_idle) {
    ns.in_idle = false;
    ns.idle_intervals.emplace_back(ns.idle_start, ts);
  }
  if (r.idle) ++ns.idle_steps;
  if (ev.neighbours_stale) ++ns.stale_steps;
  if (ns.protocell && sc_.protocell_physics.band_enabled && r.m[0] >= sc_.protocell_physics.band_lo_duty &&
      r.m[0] <= sc_.protocell_physics.band_hi_duty)
    ++ns.band_steps;
  ns.last_region_count = r.region_count;
  RegionStats& rs = ns.regions[r.region];
  if (rs.n == 0) rs.first_t = t;
  rs.last_t = t;
  ++rs.n;
  rs.sum_m += r.m[0];
  rs.value.push(r.action_value);
  rs.error.push(r.mean_error);
  if (steps_ != nullptr && r.step % opt_.steps_every == 0U) {
    std::fprintf(steps_, "%.3f,%.3f,%u,%s,%u,%.6g,%.6g,%d,%u,%.5g,%.5g,%.5g,%.5g,%.5g,%.4g,%u,%d,%d", t, ts,
                 static_cast<unsigned>(boards_[bi].spec.id), kNodeNames[ev.node], r.step, static_cast<double>(r.m[0]),
                 static_cast<double>(ev.applied_m), r.idle ? 1 : 0, r.region, static_cast<double>(r.error),
                 static_cast<double>(r.mean_error), static_cast<double>(r.action_value),
                 static_cast<double>(r.best_action_value), static_cast<double>(r.reward),
                 static_cast<double>(r.epsilon), r.region_count, r.explored ? 1 : 0, ev.neighbours_stale ? 1 : 0);
    for (uint8_t i = 0; i < 5; ++i) {
      if (i < r.n_s) std::fprintf(steps_, ",%.5g", static_cast<double>(r.s_next[i]));
      else std::fputs(",", steps_);
    }
    std::fputc('\n', steps_);
  }
}

json tree_json(const cbla::Engine& e) {
  json regions = json::array();
  for (uint8_t id = 0; id < cbla::kMaxRegions; ++id) {
    cbla::RegionSnapshot s;
    if (!e.snapshot(id, &s)) continue;
    json r = {{"id", s.id}, {"leaf", s.leaf}, {"exemplars", s.exemplars}, {"mean_error", s.mean_error},
              {"action_value", s.action_value}, {"tau1", s.tau1}};
    r["parent"] = s.parent == cbla::kNoRegion ? json(nullptr) : json(s.parent);
    if (!s.leaf) {
      r["left"] = s.left;
      r["right"] = s.right;
      r["split_dim"] = s.split_dim;
      r["split_value"] = s.split_value;
    }
    regions.push_back(r);
  }
  json names = json::array();
  const cbla::NodeSpec& sp = e.spec();
  for (uint8_t i = 0; i < sp.n_s; ++i) names.push_back(sp.s[i].name);
  for (uint8_t i = 0; i < sp.n_m; ++i) names.push_back(sp.m[i].name);
  return json{{"step", e.steps()}, {"inputs", names}, {"regions", regions}};
}

void Runner::write_trees(const std::string& suffix) {
  make_dir(opt_.out_dir + "/trees");
  for (const SimBoard& b : boards_) {
    for (uint8_t n = 0; n < board::kNodesPerBoard; ++n) {
      const cbla::Engine* e = b.board->engine(n);
      if (e == nullptr) continue;
      json j = tree_json(*e);
      j["board"] = b.spec.id;
      j["node"] = kNodeNames[n];
      j["t"] = static_cast<double>(clock_us_) * 1e-6;
      std::ofstream f(opt_.out_dir + "/trees/" + std::to_string(b.spec.id) + "_" + kNodeNames[n] + suffix + ".json");
      f << j.dump(1) << "\n";
    }
  }
}

void Runner::write_summary(const RunResult& res) {
  json nodes = json::object();
  for (size_t bi = 0; bi < boards_.size(); ++bi) {
    for (uint8_t n = 0; n < board::kNodesPerBoard; ++n) {
      const cbla::Engine* e = boards_[bi].board->engine(n);
      if (e == nullptr) continue;
      NodeStats& ns = stats(bi, n);
      auto intervals = ns.idle_intervals;
      if (ns.in_idle) intervals.emplace_back(ns.idle_start, static_cast<double>(clock_us_) * 1e-6);
      const uint64_t N = ns.m.size();
      json regions = json::array();
      for (auto& [id, rs] : ns.regions) {
        const uint64_t k = rs.value.size(), fifth = std::min<uint64_t>(k, std::max<uint64_t>(1, k / 5));
        regions.push_back({{"id", id}, {"steps", rs.n}, {"mean_m", rs.n ? rs.sum_m / static_cast<double>(rs.n) : 0.0},
                           {"first_t", rs.first_t}, {"last_t", rs.last_t},
                           {"final_mean_error", rs.error.last()},
                           {"mean_error_first_fifth", rs.error.mean(0, fifth)},
                           {"mean_error_last_fifth", rs.error.mean(k - fifth, k)},
                           {"action_value_first_fifth", rs.value.mean(0, fifth)},
                           {"action_value_last_fifth", rs.value.mean(k - fifth, k)},
                           {"action_value_max", rs.value.max()}});
      }
      json leaves = json::array();
      for (uint8_t id = 0; id < cbla::kMaxRegions; ++id) {
        cbla::RegionSnapshot s;
        if (e->snapshot(id, &s) && s.leaf)
          leaves.push_back({{"id", id}, {"exemplars", s.exemplars}, {"mean_error", s.mean_error}, {"action_value", s.action_value}});
      }
      json jn = {{"board", boards_[bi].spec.id}, {"node", kNodeNames[n]}, {"steps", N},
                 {"regions", e->tree().leaf_count()}, {"region_count", ns.last_region_count},
                 {"idle_intervals", intervals}, {"idle_fraction", N ? double(ns.idle_steps) / double(N) : 0.0},
                 {"stale_steps", ns.stale_steps},
                 {"mean_action", ns.m.mean(0, N)},
                 {"mean_action_first_quarter", ns.m.mean(0, N / 4)},
                 {"mean_action_second_half", ns.m.mean(N / 2, N)},
                 {"region_stats", regions}, {"leaves", leaves}};
      if (ns.protocell && sc_.protocell_physics.band_enabled) jn["band_fraction"] = N ? double(ns.band_steps) / double(N) : 0.0;
      nodes[std::to_string(boards_[bi].spec.id) + "/" + kNodeNames[n]] = jn;
    }
  }
  json boards = json::object();
  for (const SimBoard& b : boards_) {
    const auto& sc = b.board->safety_counters();
    const auto& c = b.board->counters();
    boards[std::to_string(b.spec.id)] = {
        {"safety", {{"sma_on_time_clips", sc.sma_on_time_clips}, {"sma_cooldown_clips", sc.sma_cooldown_clips},
                    {"sma_duty_clips", sc.sma_duty_clips}, {"led_clips", sc.led_clips}}},
        {"stale_neighbour_samples", c.stale_neighbour_samples}, {"step_overruns", c.step_overruns},
        {"engine_errors", c.engine_errors},
        {"boots", b.boots}, {"power_cuts", b.power_cuts}, {"power_cuts_mid_config_write", b.power_cuts_mid_write},
        {"bus", b.link ? json{{"ir_received", b.link->counters().remote_ir},
                              {"rx_dropped", b.link->rx_counters().dropped()},
                              {"tx_overflow", b.link->tx_counters().overflow},
                              {"requests", b.link->counters().requests},
                              {"config_accepted", b.link->counters().config_accepted},
                              {"config_rejected", b.link->counters().config_rejected},
                              {"store_faults", b.link->counters().store_faults}}
                       : json(nullptr)}};
  }
  json occupants = json::array();
  for (size_t i = 0; i < room_.size(); ++i) {
    const auto& p = room_.path(i);
    occupants.push_back({{"enter_s", p.enter_s}, {"leave_s", std::isfinite(p.leave_s) ? json(p.leave_s) : json(nullptr)}});
  }
  json s = {{"scenario", sc_.name},
            {"scenario_path", path_},
            {"seed", seed_},
            {"policy", opt_.policy == cbla::Policy::kRandom ? "random" : "cbla"},
            {"duration_s", res.simulated_s},
            {"wall_s", res.wall_s},
            {"sim_speed", res.wall_s > 0 ? res.simulated_s / res.wall_s : 0.0},
            {"interrupted", res.interrupted},
            {"steps", res.steps},
            {"idle_enabled", sc_.idle},
            {"occupants", occupants},
            {"boards", boards},
            {"bus", bus_ ? json{{"frames", bus_->bus_stats().frames}, {"load_pct", bus_->bus_stats().load_pct()},
                                {"dropped", bus_->bus_stats().dropped}, {"corrupted", bus_->bus_stats().corrupted},
                                {"error_frames", bus_->bus_stats().error_frames}}
                         : json(nullptr)},
            {"nodes", nodes}};
  if (server_) {
    // Every frame a client sent is on the bus or counted as refused here.
    const simbus::SocketcandStats st = server_->stats();
    const simbus::PortStats hp = bus_->port_stats(host_port_);
    s["socketcand"] = {{"clients_accepted", st.clients_accepted}, {"clients_rejected", st.clients_rejected},
                       {"clients_reaped_handshake", st.clients_reaped_handshake},
                       {"clients_reaped_stalled", st.clients_reaped_stalled},
                       {"clients_dropped_overlong", st.clients_dropped_overlong},
                       {"clients_dropped_garbage", st.clients_dropped_garbage}, {"bad_messages", st.bad_messages},
                       {"garbage_bytes", st.garbage_bytes}, {"frames_from_clients", st.frames_from_clients},
                       {"inbox_overflow", st.inbox_overflow}, {"frames_to_bus", hp.tx_queued},
                       {"frames_waiting_at_end", server_->inbox_size()}, {"clients_closed", st.clients_closed},
                       {"frames_refused_by_bus", hp.tx_overflow + hp.tx_rejected_invalid},
                       {"frames_dropped_slow_clients", st.frames_dropped_slow}};
  }
  // Experiment 2 metrics: relative to the first occupant's entry.
  if (room_.size() > 0) {
    const double enter = room_.path(0).enter_s;
    json ex = json::object();
    ex["first_entry_s"] = enter;
    json per = json::object();
    for (auto it = nodes.begin(); it != nodes.end(); ++it) {
      const auto& iv = it.value()["idle_intervals"];
      bool idle_before = false, idle_end = false;
      json exit_s = nullptr;
      for (const auto& p : iv) {
        const double a = p[0].get<double>(), b = p[1].get<double>();
        if (a < enter && b >= enter) {
          idle_before = true;
          exit_s = b;
        }
        if (b >= res.simulated_s - 1e-6) idle_end = true;
      }
      per[it.key()] = {{"idle_at_entry", idle_before}, {"left_idle_at_s", exit_s}, {"idle_at_end", idle_end}};
    }
    ex["nodes"] = per;
    s["entry"] = ex;
  }
  // Wake-up order: for each occupant, every node's first exit from idle
  // between that occupant's entry and the next one's (null: none), and the
  // boards ordered by when their Protocell woke.
  json wake = json::array();
  for (size_t k = 0; k < room_.size(); ++k) {
    const double enter = room_.path(k).enter_s;
    const double until = k + 1 < room_.size() ? room_.path(k + 1).enter_s : res.simulated_s;
    json per = json::object();
    std::map<int, double> board_wake;  // board id -> earliest node wake
    for (auto it = nodes.begin(); it != nodes.end(); ++it) {
      json t = nullptr;
      for (const auto& p : it.value()["idle_intervals"]) {
        const double b = p[1].get<double>();
        if (b >= enter && b < until && b < res.simulated_s - 1e-6 && (t.is_null() || b < t.get<double>())) t = b;
      }
      per[it.key()] = t;
      // A board's wake time is its Protocell's: the fast engine reacts to the
      // occupant within a few steps, while a Tentacle may also wake on its own.
      if (!t.is_null() && it.key().find("/protocell") != std::string::npos) {
        board_wake[std::stoi(it.key().substr(0, it.key().find('/')))] = t.get<double>();
      }
    }
    std::vector<std::pair<double, int>> order;
    order.reserve(board_wake.size());
    for (const auto& bw : board_wake) order.emplace_back(bw.second, bw.first);
    std::sort(order.begin(), order.end());
    json board_order = json::array();
    for (const auto& o : order) board_order.push_back(o.second);
    wake.push_back({{"occupant", k}, {"enter_s", enter}, {"left_idle_at_s", per}, {"board_order", board_order}});
    if (opt_.progress) {
      std::printf("occupant %zu enters at %.1f s; boards leave idle in this order:\n", k + 1, enter);
      for (const auto& o : order) {
        std::printf("  board %d at %.1f s:", o.second, o.first);
        for (auto it = per.begin(); it != per.end(); ++it) {
          if (std::stoi(it.key().substr(0, it.key().find('/'))) != o.second) continue;
          if (it.value().is_null()) std::printf("  %s -", it.key().c_str() + it.key().find('/') + 1);
          else std::printf("  %s %.1f s", it.key().c_str() + it.key().find('/') + 1, it.value().get<double>());
        }
        std::printf("\n");
      }
    }
  }
  s["wake_order"] = wake;
  std::ofstream f(opt_.out_dir + "/summary.json");
  f << s.dump(1) << "\n";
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
  cfg.protocell_params = build_params(cbla::EngineParams::protocell_defaults(), sc_.idle, sc_.protocell_params,
                                      b.spec.protocell_params, "params.protocell");
  cfg.tentacle_params = build_params(cbla::EngineParams::tentacle_defaults(), sc_.idle, sc_.tentacle_params,
                                     b.spec.tentacle_params, "params.tentacle");
  cfg.safety = sc_.safety;
  cfg.sma_activation_s = sc_.sma_activation_s;
  cfg.neighbour_timeout_s = sc_.neighbour_timeout_s;
  cfg.protocell_candidate_span = sc_.protocell_candidate_span;
  cfg.protocell_inputs = sc_.protocell_inputs;
  cfg.neighbour_count = static_cast<uint8_t>(b.spec.neighbours.size());
  for (size_t k = 0; k < b.spec.neighbours.size() && k < board::kMaxNeighbours; ++k) cfg.neighbours[k] = b.spec.neighbours[k];
  board::BoardSink* sink = b.sink.get();
  if (with_bus) {
    // The board's bus service; what it hears from the board it passes on
    // to the Sink (CSV, metrics). Config persists in DIR/config/.
    if (!b.store) {
      make_dir(opt_.out_dir + "/config");
      b.store = std::make_unique<FileConfigStore>(opt_.out_dir + "/config/board" + std::to_string(b.spec.id) + ".bin");
    }
    b.store->medium().restore_power();
    b.link = std::make_unique<boardlink::BoardLink>();
    boardlink::LinkConfig lc;
    lc.node_id = b.spec.id;
    lc.decimation[0] = static_cast<uint16_t>(std::min(sc_.telemetry_every, 65535));  // decimated: the bus is shared (proto/README.md, "Bus load")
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
  if (opt_.write_steps) {
    steps_ = std::fopen((opt_.out_dir + "/steps.csv").c_str(), "w");
    if (steps_ == nullptr) throw std::runtime_error("cannot write " + opt_.out_dir + "/steps.csv");
    std::fputs("t,t_select,board,node,step,m0,applied_m,idle,region,error,mean_error,action_value,best_action_value,reward,"
               "epsilon,region_count,explored,stale,s0,s1,s2,s3,s4\n",
               steps_);
  }
  const uint64_t tick_us = static_cast<uint64_t>(std::lround(sc_.tick_s * 1e6));
  const uint64_t end_us = static_cast<uint64_t>(std::llround(static_cast<double>(duration_) * 1e6));
  const uint64_t tree_us = sc_.tree_every_s > 0 ? static_cast<uint64_t>(sc_.tree_every_s * 1e6) : 0;
  uint64_t next_tree = tree_us;
  const auto wall0 = std::chrono::steady_clock::now();
  RunResult res;
  uint64_t tick = 0;
  int last_pct = -1;
  const float dt = static_cast<float>(tick_us) * 1e-6f;
  for (;;) {
    clock_us_ = tick * tick_us;
    if (clock_us_ > end_us) break;
    if (opt_.stop != nullptr && opt_.stop->load()) {
      res.interrupted = true;
      break;
    }
    const float t = static_cast<float>(static_cast<double>(clock_us_) * 1e-6);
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
    if (opt_.progress && duration_ >= 60.0f) {
      const int pct = static_cast<int>(100 * clock_us_ / (end_us ? end_us : 1));
      if (pct / 10 != last_pct / 10) {
        std::fprintf(stderr, "\r[cbla-sim] %3d%%  t=%.0f s", pct, static_cast<double>(t));
        std::fflush(stderr);
        last_pct = pct;
      }
    }
    ++tick;
  }
  if (opt_.progress && duration_ >= 60.0f) std::fputc('\n', stderr);
  res.simulated_s = static_cast<double>(clock_us_ > end_us ? end_us : clock_us_) * 1e-6;
  res.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  res.steps = step_count_;
  if (steps_ != nullptr) std::fclose(steps_);
  steps_ = nullptr;
  if (buslog_ != nullptr) std::fclose(buslog_);
  buslog_ = nullptr;
  if (server_) {
    server_->stop();
    const simbus::SocketcandStats st = server_->stats();
    std::fprintf(stderr,
                 "cbla-sim: socketcand: %llu clients (%llu turned away: table full, %llu closed: no handshake, %llu "
                 "closed: not reading), %llu frames from clients, %llu refused (inbox full)\n",
                 static_cast<unsigned long long>(st.clients_accepted), static_cast<unsigned long long>(st.clients_rejected),
                 static_cast<unsigned long long>(st.clients_reaped_handshake),
                 static_cast<unsigned long long>(st.clients_reaped_stalled),
                 static_cast<unsigned long long>(st.frames_from_clients), static_cast<unsigned long long>(st.inbox_overflow));
  }
  write_trees("");
  write_summary(res);
  return res;
}

}  // namespace

bool parse_host_port(const std::string& text, std::string* host, uint16_t* port) {
  const size_t colon = text.rfind(':');
  if (colon == std::string::npos || colon == 0U) return false;
  const std::string h = text.substr(0, colon), p = text.substr(colon + 1U);
  if (p.empty() || p.size() > 5U) return false;
  unsigned long v = 0U;
  for (char c : p) {
    if (c < '0' || c > '9') return false;  // no sign, no hex, no trailing garbage
    v = v * 10U + static_cast<unsigned long>(c - '0');
  }
  in_addr addr{};
  if (v > 65535U || inet_pton(AF_INET, h.c_str(), &addr) != 1) return false;
  *host = h;
  *port = static_cast<uint16_t>(v);
  return true;
}

RunResult run(const Scenario& scenario, const std::string& scenario_path, const RunOptions& options) {
  Runner r(scenario, scenario_path, options);
  return r.run();
}

}  // namespace cbla::sim
