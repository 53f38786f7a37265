// The board application of one cluster: 1 Protocell and up to 3 Tentacles,
// each learning with its own CBLA engine, run in two synchronisation groups
// on top of the Hal, with the safety limits between the engines and the
// actuators.
//
// Timing (one call of tick() per board tick, e.g. every 10 ms):
//   Protocell group, period 0.05 s: at each period boundary learn(S(t+1)) for
//     the step that just ended, then select + actuate the next one.
//   Tentacle group, period 12.5 s: accelerometers, IR and neighbours' IR are
//     sampled every 0.1 s; their means over the period are S(t+1). At the
//     boundary the three tentacles learn, then select; a chosen motion drives
//     its wire(s) for `sma_activation_s`, then releases them to cool.
// All memory is inside the Board object (engine storage and one shared split
// scratch); nothing is allocated.
#pragma once
#include <cstdint>

#include "board/hal.h"
#include "board/nodes.h"
#include "board/safety.h"
#include "cbla/engine.h"
#include "cbla/engine_storage.h"

namespace board {

constexpr uint8_t kNodesPerBoard = 1U + kTentacles;  // node 0 = Protocell, 1..3 = Tentacles
constexpr uint8_t kMaxNeighbours = 8U;
constexpr uint8_t kNoNeighbour = 0xFFU;

enum class NodeKind : uint8_t { kProtocell = 0, kTentacle = 1 };

struct BoardConfig {
  uint8_t board_id = 1U;
  bool protocell = true;
  uint8_t tentacles = kTentacles;  // 0..3
  cbla::Policy policy = cbla::Policy::kCbla;
  uint64_t seed = 1U;
  cbla::EngineParams protocell_params = cbla::EngineParams::protocell_defaults();
  cbla::EngineParams tentacle_params = cbla::EngineParams::tentacle_defaults();
  SafetyLimits safety{};
  float protocell_period_s = 0.05f;
  float tentacle_period_s = 12.5f;
  float sample_period_s = 0.1f;           // Tentacle group sampling during its period
  float sma_activation_s = 3.5f;          // requested on-time of a motion
  float neighbour_timeout_s = 0.5f;       // older remote IR readings are stale
  float protocell_candidate_span = 0.0f;  // 0 = whole range, else last M ± span (duty %)
  // Protocell inputs: 1 = ambient light only (paper experiment 1), 2 = + own
  // IR, 3 = + neighbours' IR (default).
  uint8_t protocell_inputs = 3U;
  uint8_t neighbours[kMaxNeighbours] = {};  // board ids whose IR is ir_neighbours
  uint8_t neighbour_count = 0U;
  // Virtual inputs (paper §III-C; docs/engine.md) are a parameter of each
  // node (EngineParams::virtual_inputs, off by default): a Tentacle then also
  // gets cluster_activity (the other nodes' last actions), the Protocell of a
  // board with neighbours neighbours_activity (their shared activity); a
  // board with any node's virtual inputs on shares its own activity.
  float activity_timeout_s = 3.5f;  // older neighbours' activity is stale (shared every 1 s)

  const char* validate() const;  // nullptr when valid
};

// One engine step as the board reports it (CSV in the simulator, telemetry
// on the bus).
struct StepEvent {
  uint8_t node = 0U;  // 0 = Protocell, 1..3 = Tentacles
  NodeKind kind = NodeKind::kProtocell;
  uint64_t t_us = 0U;         // end of the period (when S(t+1) was taken)
  uint64_t t_select_us = 0U;  // start of the period (when M(t) was chosen)
  const cbla::StepRecord* record = nullptr;
  bool neighbours_stale = false;  // ir_neighbours fell back to own IR
  float applied_m = 0.0f;         // M(t) as the safety layer let it through (LED duty)
};

// What a configuration change came to. The engine's own verdict on the
// values (cbla::ParamError) is only part of it: a board can also refuse a
// request for a node it does not run, or a parameter it does not know.
enum class ConfigStatus : uint8_t {
  kOk = 0,
  kNoSuchNode,    // the board has no such node (or is not initialised)
  kUnknownParam,  // not a parameter of the table
  kRejected,      // the engine refused the values: see param_error
};

struct [[nodiscard]] ConfigResult {
  ConfigStatus status = ConfigStatus::kOk;
  cbla::ParamError param_error = cbla::ParamError::kOk;  // kRejected: the engine's reason
  bool ok() const { return status == ConfigStatus::kOk; }
};

class BoardSink {
 public:
  virtual void on_step(const StepEvent& ev) = 0;
  // Own IR reading, once per Protocell step (the bus shares it).
  virtual void on_ir_sample(uint16_t ir, uint64_t t_us) = 0;

 protected:
  ~BoardSink() = default;
};

struct BoardCounters {
  uint32_t stale_neighbour_samples = 0U;  // samples that fell back to own IR
  uint32_t remote_ir_ignored = 0U;        // readings from boards not in the neighbour list
  uint32_t accel_failures = 0U;           // accelerometer samples that failed
  uint32_t step_overruns = 0U;            // boundaries handled more than one period late
  uint32_t engine_errors = 0U;            // select/learn refused
  uint32_t config_rejected = 0U;
  uint32_t stale_activity_samples = 0U;   // neighbours_activity fell back to the board's own
  uint32_t remote_activity_ignored = 0U;  // activity from boards not in the neighbour list
};

// Activity on the bus: 0..255 (one byte, ActivityShare.value).
constexpr uint8_t kActivityMax = 255U;

class Board {
 public:
  using ProtocellMem = cbla::ProtocellStorage;
  using TentacleMem = cbla::TentacleStorage;
  // Work a region split may do per tick (≈ Cortex-M4 instructions): a split
  // runs as a job over the following ticks (cbla::EngineOptions::split_budget)
  // so that no tick carries a whole split, however many engines split at
  // once. The Protocell's job, at most ~1 M units (a full 384-exemplar
  // region), ends within the 5 ticks before its next step; a Tentacle's
  // (~0.4 M) long before its next one 12.5 s later. docs/firmware.md has the
  // measured ticks.
  static constexpr uint32_t kProtocellSplitBudget = 150000U;
  static constexpr uint32_t kTentacleSplitBudget = 40000U;

  // Validates the config and initialises the engines. On failure returns
  // false with a static reason in *why.
  [[nodiscard]] bool init(Hal* hal, BoardSink* sink, const BoardConfig& config, const char** why = nullptr);
  // Runs whatever is due at hal->now_us().
  void tick();

  // A remote board's IR reading arrived (from the bus) at rx_us.
  void on_remote_ir(uint8_t source, uint16_t value, uint64_t rx_us);
  // Mean of the fresh neighbour readings; *stale is set (and own_ir
  // returned) when neighbours are configured but none is fresh.
  float neighbours_ir(uint64_t now_us, float own_ir, bool* stale) const;
  // A neighbour's shared activity (0..255) arrived at rx_us.
  void on_remote_activity(uint8_t source, uint8_t value, uint64_t rx_us);
  // This board's activity: the mean of its nodes' last applied actions, each
  // in units of its own range, as 0..255 (what it shares on the bus).
  uint8_t activity() const;
  // Some node's virtual inputs are on: the board shares its activity.
  bool shares_activity() const;
  // Mean of the fresh neighbours' activity (0..255); *stale is set (and the
  // board's own activity returned) when none is fresh.
  float neighbours_activity(uint64_t now_us, bool* stale) const;
  // Cluster activity for Tentacle k over the period that just ended: the
  // mean of the other nodes' applied actions in their ranges, 0..1 (the
  // Protocell's LED as its mean over the period's samples).
  float cluster_activity(uint8_t tentacle) const;

  // Runtime configuration, validated atomically: on any error nothing changes.
  ConfigResult set_param(uint8_t node, cbla::ParamId id, float value);
  bool get_param(uint8_t node, cbla::ParamId id, float* value) const;
  // Replaces every parameter of one node at once (the bus's all-or-none
  // ConfigSet); on any error nothing changes. Bumps config_version.
  ConfigResult set_params(uint8_t node, const cbla::EngineParams& params);
  [[nodiscard]] bool set_safety(const SafetyLimits& limits);

  bool has_node(uint8_t node) const;
  // init() succeeded: the board runs its engines.
  bool ready() const { return ready_; }
  // A Tentacle round is open: the period's means are taken, some Tentacle has
  // not stepped yet (it does in the next ticks).
  bool tentacle_round_open() const { return round_next_ != kNoRound; }
  const cbla::Engine* engine(uint8_t node) const;
  const BoardConfig& config() const { return cfg_; }
  const SafetyCounters& safety_counters() const { return safety_counters_; }
  const BoardCounters& counters() const { return counters_; }
  uint32_t config_version() const { return config_version_; }
  bool sma_on(uint8_t tentacle, uint8_t wire) const;
  float led_duty() const { return led_applied_; }

 private:
  // Widest member first: 16 bytes, no padding inside.
  struct RemoteIr {
    uint64_t rx_us = 0U;
    uint16_t value = 0U;
    uint8_t source = kNoNeighbour;
    bool valid = false;
  };
  // Received at rx_ms (board time in ms, wrapping every 49 days; ages are
  // differences, so the wrap does no harm): 8 bytes.
  struct RemoteActivity {
    uint32_t rx_ms = 0U;
    uint8_t value = 0U;
    bool valid = false;
  };
  static_assert(sizeof(RemoteIr) == 16U && sizeof(RemoteActivity) == 8U, "neighbour tables are RAM");
  void protocell_boundary(uint64_t now);
  void tentacle_sample(uint64_t now);
  // The end of a Tentacle period: each node takes the period's means and a
  // round of steps opens; tentacle_step() steps the round's next Tentacle.
  void tentacle_boundary(uint64_t now);
  void tentacle_step(uint64_t now);
  void drive_smas(uint64_t now);
  // The engine picks M among the node's candidates for state s (the idle
  // action if it refuses, counted as an engine error); the node takes it.
  // `cand` holds `cap` candidates of one motor dimension each.
  // (Re)initialises node n's engine for its parameters (its inputs follow
  // their virtual_inputs); its next boundary starts it with S(0).
  [[nodiscard]] bool init_engine(uint8_t n, const cbla::EngineParams& params, const char** why);
  void select_and_actuate(cbla::Engine& e, cbla::Node& node, const float* s, float* cand, uint16_t cap);
  void emit(uint8_t node, NodeKind kind, uint64_t t, uint64_t t_select, const cbla::StepRecord& rec, bool stale,
            float applied);

  Hal* hal_ = nullptr;
  BoardSink* sink_ = nullptr;
  BoardConfig cfg_{};
  bool ready_ = false;

  ProtocellMem protocell_mem_;
  TentacleMem tentacle_mem_[kTentacles];
  // Split jobs of different engines can run in the same ticks: one
  // scratch each.
  cbla::SplitScratch<ProtocellMem::kScratchEntries> protocell_scratch_;
  cbla::SplitScratch<TentacleMem::kScratchEntries> tentacle_scratch_[kTentacles];
  cbla::Engine engines_[kNodesPerBoard];
  ProtocellNode protocell_node_;
  TentacleNode tentacle_nodes_[kTentacles];

  uint64_t protocell_period_us_ = 0U, tentacle_period_us_ = 0U, sample_period_us_ = 0U;
  uint64_t next_protocell_us_ = 0U, next_tentacle_us_ = 0U, next_sample_us_ = 0U;
  bool protocell_started_ = false, tentacle_started_ = false;
  bool protocell_stale_ = false;
  bool restart_[kNodesPerBoard] = {};  // engine re-initialised: start it at its next boundary

  // Tentacle period accumulators.
  float acc_sum_[kTentacles][3] = {};
  uint16_t acc_n_[kTentacles] = {};
  float ir_sum_ = 0.0f, irn_sum_ = 0.0f;
  uint16_t ir_n_ = 0U;
  bool period_stale_ = false;
  uint64_t motion_start_us_ = 0U;                       // the Tentacles' motions started (their round completed)
  uint64_t period_start_us_ = 0U, period_end_us_ = 0U;  // the last completed Tentacle period
  uint64_t protocell_select_us_ = 0U;
  uint8_t motion_[kTentacles] = {};
  // The Tentacle to step next in the open round, kNoRound when none is open.
  static constexpr uint8_t kNoRound = 0xFFU;
  uint8_t round_next_ = kNoRound;
  bool round_stale_ = false;  // the ended period's neighbour IR was stale

  SmaGuard guards_[kTentacles][kWiresPerTentacle];
  SmaLimitsUs sma_limits_{};         // cfg_.safety in microseconds, converted when set (init, set_safety)
  uint64_t sma_activation_us_ = 0U;  // cfg_.sma_activation_s, converted at init (not at every tick)
  SafetyCounters safety_counters_{};
  BoardCounters counters_{};
  RemoteIr remote_[kMaxNeighbours];
  RemoteActivity remote_activity_[kMaxNeighbours];
  float led_sum_ = 0.0f;  // the LED's applied duty (0..1) summed over the Tentacle period's samples
  float led_applied_ = 0.0f;
  uint32_t config_version_ = 0U;
};

}  // namespace board
