// Scenario files for cbla-sim (format: docs/simulator.md). Parsing validates
// every field and throws ScenarioError with a message naming the field.
#pragma once
#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "board/board.h"
#include "physics/ir_model.h"
#include "physics/occupants.h"
#include "physics/protocell_model.h"
#include "physics/tentacle_model.h"

namespace cbla::sim {

struct ScenarioError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct BoardSpec {
  uint8_t id = 1;
  float x_m = 0.0f, y_m = 0.0f, facing_deg = 90.0f;
  bool protocell = true;
  uint8_t tentacles = 3;
  std::vector<uint8_t> neighbours;
  std::vector<std::pair<std::string, float>> protocell_params;  // per-board overrides
  std::vector<std::pair<std::string, float>> tentacle_params;
};

// A board losing power (fault injection): off at at_s for off_s, then a
// fresh start that loads its stored configuration. With during_config_write
// the cut waits, from at_s on, for the board's next configuration write and
// happens after cut_after_bytes bytes of it.
struct PowerCycle {
  uint8_t board = 1;
  float at_s = 0.0f;
  float off_s = 1.0f;
  bool during_config_write = false;
  uint32_t cut_after_bytes = 0;
};

// The room's light switched at a stated time (scenario "light_events"):
// every board's Protocell sees room_lux from at_s on.
struct LightEvent {
  float at_s = 0.0f;
  float room_lux = 0.0f;
};

struct Scenario {
  std::string name;
  std::string description;
  double duration_s = 60.0;  // double: a week of 10 ms ticks, each exact
  uint64_t seed = 1;
  float tick_s = 0.01f;
  float tree_every_s = 0.0f;  // 0: only at the end
  int telemetry_every = 20;   // bus telemetry decimation (Protocell steps)
  bool idle = true;
  std::vector<BoardSpec> boards;
  std::vector<std::pair<std::string, float>> protocell_params;
  std::vector<std::pair<std::string, float>> tentacle_params;
  board::SafetyLimits safety;
  float sma_activation_s = 3.5f;
  float neighbour_timeout_s = 0.5f;
  float protocell_candidate_span = 0.0f;
  uint8_t protocell_inputs = 3;  // 1 = light only (experiment 1), 2 = + IR, 3 = + neighbours' IR
  bool virtual_inputs = false;   // board::BoardConfig::virtual_inputs (docs/engine.md)
  physics::ProtocellParams protocell_physics;
  physics::TentacleParams tentacle_physics;
  physics::IrParams ir_physics;
  std::vector<physics::OccupantPath> occupants;
  bool bus_enabled = true;
  uint32_t bitrate = 1000000;
  float drop_probability = 0.0f, bitflip_probability = 0.0f, error_frame_probability = 0.0f;
  std::vector<PowerCycle> power_cycles;
  std::vector<LightEvent> light_events;  // in time order
};

// Resolves "exp2" to <scenarios_dir>/exp2.json when `arg` is not a file.
std::string resolve_scenario_path(const std::string& arg, const std::string& scenarios_dir);
Scenario load_scenario(const std::string& path);
Scenario parse_scenario(const std::string& json_text, const std::string& origin);
// Engine params of a node type with the overrides applied (throws on bad names/values).
cbla::EngineParams build_params(cbla::EngineParams base, bool idle, const std::vector<std::pair<std::string, float>>& a,
                                const std::vector<std::pair<std::string, float>>& b, const std::string& what);

}  // namespace cbla::sim
