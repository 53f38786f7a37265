// summary.json: the run's metrics (docs/simulator.md), built from what the
// run kept; and the console report of the wake-up order derived from them.
#pragma once
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "node_stats.h"
#include "physics/occupants.h"
#include "scenario.h"
#include "sim.h"
#include "sim_board.h"
#include "simbus/sim_bus.h"
#include "simbus/socketcand_server.h"

namespace cbla::sim {

struct SummaryInput {
  const Scenario& scenario;
  const std::string& scenario_path;
  uint64_t seed;
  cbla::Policy policy;
  const RunResult& result;
  double end_s;  // virtual time when the run stopped (closes open idle intervals)
  const std::vector<SimBoard>& boards;
  const std::vector<NodeStats>& stats;  // board-major, board::kNodesPerBoard per board
  const physics::Occupants& room;
  const simbus::SimBus* bus;               // null: no bus
  const simbus::SocketcandServer* server;  // null: no socketcand endpoint
  int host_port;                           // the server's port on the bus
};

nlohmann::json summary_json(const SummaryInput& in);

// For each occupant of summary["wake_order"]: the boards in the order they
// left idle, each with its nodes' wake times (stdout).
void print_wake_order(const nlohmann::json& summary);

// Writes `j` to `path` as the run folder's JSON files are written.
void write_json(const std::string& path, const nlohmann::json& j);

}  // namespace cbla::sim
