#include "summary.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <utility>

#include "run_folder.h"

namespace cbla::sim {

using nlohmann::json;

namespace {

// Per node: steps, idle, regions (with their first/last fifth), leaves.
json node_json(const SummaryInput& in, size_t bi, uint8_t n, const cbla::Engine& e) {
  const NodeStats& ns = in.stats[bi * board::kNodesPerBoard + n];
  const uint64_t steps = ns.m.size();
  json regions = json::array();
  for (const auto& [id, rs] : ns.regions) {
    const uint64_t k = rs.value.size(), fifth = std::min<uint64_t>(k, std::max<uint64_t>(1, k / 5));
    regions.push_back({{"id", id},
                       {"steps", rs.n},
                       {"mean_m", rs.n ? rs.sum_m / static_cast<double>(rs.n) : 0.0},
                       {"first_t", rs.first_t},
                       {"last_t", rs.last_t},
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
    if (e.snapshot(id, &s) && s.leaf)
      leaves.push_back(
          {{"id", id}, {"exemplars", s.exemplars}, {"mean_error", s.mean_error}, {"action_value", s.action_value}});
  }
  const double n_steps = static_cast<double>(steps);
  json jn = {{"board", in.boards[bi].spec.id},
             {"node", kNodeNames[n]},
             {"steps", steps},
             {"regions", e.tree().leaf_count()},
             {"region_count", ns.last_region_count},
             {"idle_intervals", ns.closed_idle_intervals(in.end_s)},
             {"idle_fraction", steps ? static_cast<double>(ns.idle_steps) / n_steps : 0.0},
             {"stale_steps", ns.stale_steps},
             {"mean_action", ns.m.mean(0, steps)},
             {"mean_action_first_quarter", ns.m.mean(0, steps / 4)},
             {"mean_action_second_half", ns.m.mean(steps / 2, steps)},
             {"region_stats", regions},
             {"leaves", leaves}};
  if (ns.protocell && in.scenario.protocell_physics.band_enabled)
    jn["band_fraction"] = steps ? static_cast<double>(ns.band_steps) / n_steps : 0.0;
  return jn;
}

json board_json(const SimBoard& b) {
  const auto& sc = b.board->safety_counters();
  const auto& c = b.board->counters();
  json bus = nullptr;
  if (b.link) {
    bus = {{"ir_received", b.link->counters().remote_ir},
           {"ir_shares_missed", b.link->ir_shares_missed()},
           {"rx_dropped", b.link->rx_counters().dropped()},
           {"tx_overflow", b.link->tx_counters().overflow},
           {"requests", b.link->counters().requests},
           {"config_accepted", b.link->counters().config_accepted},
           {"config_rejected", b.link->counters().config_rejected},
           {"store_faults", b.link->counters().store_faults}};
  }
  return {{"safety",
           {{"sma_on_time_clips", sc.sma_on_time_clips},
            {"sma_cooldown_clips", sc.sma_cooldown_clips},
            {"sma_duty_clips", sc.sma_duty_clips},
            {"led_clips", sc.led_clips}}},
          {"stale_neighbour_samples", c.stale_neighbour_samples},
          {"step_overruns", c.step_overruns},
          {"engine_errors", c.engine_errors},
          {"boots", b.boots},
          {"power_cuts", b.power_cuts},
          {"power_cuts_mid_config_write", b.power_cuts_mid_write},
          {"bus", bus}};
}

json socketcand_json(const simbus::SocketcandServer& server, const simbus::PortStats& hp) {
  // Every frame a client sent is on the bus or counted as refused here.
  const simbus::SocketcandStats st = server.stats();
  return {{"clients_accepted", st.clients_accepted},
          {"clients_rejected", st.clients_rejected},
          {"clients_reaped_handshake", st.clients_reaped_handshake},
          {"clients_reaped_stalled", st.clients_reaped_stalled},
          {"clients_reaped_idle", st.clients_reaped_idle},
          {"clients_evicted", st.clients_evicted},
          {"clients_dropped_overlong", st.clients_dropped_overlong},
          {"clients_dropped_garbage", st.clients_dropped_garbage},
          {"bad_messages", st.bad_messages},
          {"garbage_bytes", st.garbage_bytes},
          {"frames_from_clients", st.frames_from_clients},
          {"inbox_overflow", st.inbox_overflow},
          {"frames_to_bus", hp.tx_queued},
          {"frames_waiting_at_end", server.inbox_size()},
          {"clients_closed", st.clients_closed},
          {"frames_refused_by_bus", hp.tx_overflow + hp.tx_rejected_invalid},
          {"frames_dropped_slow_clients", st.frames_dropped_slow}};
}

// Experiment 2 metrics, relative to the first occupant's entry: which nodes
// were idle then, when they left idle, which are idle at the end.
json entry_json(const json& nodes, double enter, double simulated_s, const char* time_key = "first_entry_s") {
  json per = json::object();
  for (auto it = nodes.begin(); it != nodes.end(); ++it) {
    bool idle_before = false, idle_end = false;
    json exit_s = nullptr;
    for (const auto& p : it.value()["idle_intervals"]) {
      const double a = p[0].get<double>(), b = p[1].get<double>();
      if (a < enter && b >= enter) {
        idle_before = true;
        exit_s = b;
      }
      if (b >= simulated_s - 1e-6) idle_end = true;
    }
    per[it.key()] = {{"idle_at_entry", idle_before}, {"left_idle_at_s", exit_s}, {"idle_at_end", idle_end}};
  }
  return {{time_key, enter}, {"nodes", per}};
}

int board_of(const std::string& node_key) { return std::stoi(node_key.substr(0, node_key.find('/'))); }

// Wake-up order: for each occupant, every node's first exit from idle
// between that occupant's entry and the next one's (null: none), and the
// boards ordered by when their Protocell woke.
json wake_order_json(const json& nodes, const physics::Occupants& room, double simulated_s) {
  json wake = json::array();
  for (size_t k = 0; k < room.size(); ++k) {
    const double enter = room.path(k).enter_s;
    const double until = k + 1 < room.size() ? room.path(k + 1).enter_s : simulated_s;
    json per = json::object();
    std::map<int, double> board_wake;  // board id -> its Protocell's wake
    for (auto it = nodes.begin(); it != nodes.end(); ++it) {
      json t = nullptr;
      for (const auto& p : it.value()["idle_intervals"]) {
        const double b = p[1].get<double>();
        if (b >= enter && b < until && b < simulated_s - 1e-6 && (t.is_null() || b < t.get<double>())) t = b;
      }
      per[it.key()] = t;
      // A board's wake time is its Protocell's: the fast engine reacts to the
      // occupant within a few steps, while a Tentacle may also wake on its own.
      if (!t.is_null() && it.key().find("/protocell") != std::string::npos)
        board_wake[board_of(it.key())] = t.get<double>();
    }
    std::vector<std::pair<double, int>> order;
    order.reserve(board_wake.size());
    for (const auto& bw : board_wake) order.emplace_back(bw.second, bw.first);
    std::sort(order.begin(), order.end());
    json board_order = json::array();
    for (const auto& o : order) board_order.push_back(o.second);
    wake.push_back({{"occupant", k}, {"enter_s", enter}, {"left_idle_at_s", per}, {"board_order", board_order}});
  }
  return wake;
}

}  // namespace

json summary_json(const SummaryInput& in) {
  json nodes = json::object();
  for (size_t bi = 0; bi < in.boards.size(); ++bi) {
    for (uint8_t n = 0; n < board::kNodesPerBoard; ++n) {
      const cbla::Engine* e = in.boards[bi].board->engine(n);
      if (e == nullptr) continue;
      nodes[std::to_string(in.boards[bi].spec.id) + "/" + kNodeNames[n]] = node_json(in, bi, n, *e);
    }
  }
  json boards = json::object();
  for (const SimBoard& b : in.boards) boards[std::to_string(b.spec.id)] = board_json(b);
  json occupants = json::array();
  for (size_t i = 0; i < in.room.size(); ++i) {
    const auto& p = in.room.path(i);
    occupants.push_back(
        {{"enter_s", p.enter_s}, {"leave_s", std::isfinite(p.leave_s) ? json(p.leave_s) : json(nullptr)}});
  }
  json bus = nullptr;
  if (in.bus != nullptr) {
    const simbus::BusStats bs = in.bus->bus_stats();
    bus = {{"frames", bs.frames},
           {"load_pct", bs.load_pct()},
           {"dropped", bs.dropped},
           {"corrupted", bs.corrupted},
           {"error_frames", bs.error_frames}};
  }
  const RunResult& res = in.result;
  json s = {{"scenario", in.scenario.name},
            {"scenario_path", in.scenario_path},
            {"seed", in.seed},
            {"policy", in.policy == cbla::Policy::kRandom ? "random" : "cbla"},
            {"duration_s", res.simulated_s},
            {"last_tick_s", res.last_tick_s},
            {"wall_s", res.wall_s},
            {"sim_speed", res.wall_s > 0 ? res.simulated_s / res.wall_s : 0.0},
            {"interrupted", res.interrupted},
            {"steps", res.steps},
            {"idle_enabled", in.scenario.idle},
            {"virtual_inputs", !in.boards.empty() && in.boards[0].board->shares_activity()},
            {"occupants", occupants},
            {"boards", boards},
            {"bus", bus},
            {"nodes", nodes}};
  if (in.server != nullptr && in.bus != nullptr)
    s["socketcand"] = socketcand_json(*in.server, in.bus->port_stats(in.host_port));
  if (in.room.size() > 0) s["entry"] = entry_json(nodes, in.room.path(0).enter_s, res.simulated_s);
  if (!in.scenario.light_events.empty()) {
    json events = json::array();
    for (const LightEvent& e : in.scenario.light_events) events.push_back({{"at_s", e.at_s}, {"room_lux", e.room_lux}});
    s["light_events"] = events;
    // As for an entry: who was idle when the light changed, when they left idle.
    s["light_event"] = entry_json(nodes, in.scenario.light_events.front().at_s, res.simulated_s, "at_s");
  }
  s["wake_order"] = wake_order_json(nodes, in.room, res.simulated_s);
  return s;
}

void print_wake_order(const json& summary) {
  const double end_s = summary.contains("duration_s") ? summary["duration_s"].get<double>() : 0.0;
  for (const json& w : summary["wake_order"]) {
    const json& per = w["left_idle_at_s"];
    const size_t occupant = w["occupant"].get<size_t>() + 1;
    const double enter_s = w["enter_s"].get<double>();
    if (w["board_order"].empty()) {
      // Stopped before the occupant came (Ctrl-C), or nobody woke: say so, not an empty list.
      if (enter_s >= end_s)
        std::printf("occupant %zu would enter at %.1f s: the run ended at %.1f s\n", occupant, enter_s, end_s);
      else
        std::printf("occupant %zu enters at %.1f s; no board left idle before the run ended at %.1f s\n", occupant,
                    enter_s, end_s);
      continue;
    }
    std::printf("occupant %zu enters at %.1f s; boards leave idle in this order:\n", occupant, enter_s);
    for (const json& id : w["board_order"]) {
      const int board_id = id.get<int>();
      std::printf("  board %d at %.1f s:", board_id, per[std::to_string(board_id) + "/protocell"].get<double>());
      for (auto it = per.begin(); it != per.end(); ++it) {
        if (board_of(it.key()) != board_id) continue;
        if (it.value().is_null())
          std::printf("  %s -", it.key().c_str() + it.key().find('/') + 1);
        else
          std::printf("  %s %.1f s", it.key().c_str() + it.key().find('/') + 1, it.value().get<double>());
      }
      std::printf("\n");
    }
  }
}

void write_json(const std::string& path, const json& j) { write_file_atomically(path, j.dump(1) + "\n"); }

}  // namespace cbla::sim
