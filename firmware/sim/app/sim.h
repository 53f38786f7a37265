// The simulation: boards running the real board application against the
// physical models, in virtual time, writing a run folder (docs/simulator.md).
#pragma once
#include <atomic>
#include <cstdint>
#include <string>

#include "scenario.h"

namespace cbla::sim {

struct RunOptions {
  std::string out_dir;
  uint64_t seed = 1;
  bool seed_given = false;
  cbla::Policy policy = cbla::Policy::kCbla;
  int virtual_inputs = -1;   // -1: the scenario's; 0 off, 1 on (paired experiments)
  double duration_s = -1.0;  // < 0: the scenario's
  bool realtime = false;
  std::string socketcand;  // "HOST:PORT" or empty
  bool progress = true;
  bool write_steps = true;
  uint32_t steps_every = 1;                 // steps.csv keeps every Nth step of each engine (summary uses all)
  bool bus_log = true;                      // bus.log of every frame
  const std::atomic<bool>* stop = nullptr;  // set by SIGINT
};

struct RunResult {
  double simulated_s = 0.0;  // the duration asked for (less when interrupted)
  double last_tick_s = 0.0;  // the last tick run: after the duration when a Tentacle round had to complete
  double wall_s = 0.0;
  uint64_t steps = 0;
  bool interrupted = false;
};

// Runs the scenario; throws ScenarioError for configuration problems and
// std::runtime_error for I/O problems.
RunResult run(const Scenario& scenario, const std::string& scenario_path, const RunOptions& options);

}  // namespace cbla::sim
