// One CBLA engine: node + expert tree + action selector + idle mode, running
// the loop of the paper's Figure 7.
//
// A step has two halves so that a board can actuate, let the loop period pass
// and only then sample:
//   select(candidates) → M(t)        (values from the leaf containing [S(t), M])
//   ... actuate, wait one period ...
//   learn(S(t+1)) → StepRecord       (predict, append, KGA, split)
// step(node) runs both around a Node for tests and simple hosts.
//
// No allocation: all memory is the TreeMemory handed to init() (see
// engine_storage.h for compile-time sized storage).
#pragma once
#include <cstdint>

#include "cbla/action_selector.h"
#include "cbla/idle_mode.h"
#include "cbla/node.h"
#include "cbla/params.h"
#include "cbla/prng.h"
#include "cbla/region_tree.h"
#include "cbla/splitter.h"

namespace cbla {

struct EngineOptions {
  Policy policy = Policy::kCbla;
  SplitSearch search = SplitSearch::kExactSweep;
  uint64_t seed = 1;
  // Work a region split may do per call (≈ Cortex-M4 instructions, see
  // RegionTree::start_split). 0: a split runs to its end inside learn().
  // Otherwise learn() only starts it and work() continues it, one slice per
  // call (a board calls it every tick); a split still pending at the next
  // learn() is finished there first.
  uint32_t split_budget = 0;
};

// What one step did, for logging and telemetry.
struct StepRecord {
  uint32_t step = 0;  // t
  uint8_t n_s = 0;
  uint8_t n_m = 0;
  float s[kMaxSensors] = {};       // S(t)
  float m[kMaxMotors] = {};        // M(t)
  float s_next[kMaxSensors] = {};  // S(t+1)
  float s_pred[kMaxSensors] = {};  // S'(t+1)
  float error = 0.0f;              // RMS(S(t+1) − S'(t+1))
  float mean_error = 0.0f;         // <e> of the region after this step
  float reward = 0.0f;             // metaM − <e>
  float action_value = 0.0f;       // value of the region after the update
  float best_action_value = 0.0f;  // best candidate value when M(t) was chosen
  float epsilon = 0.0f;
  uint8_t region = 0;        // leaf that received the exemplar
  uint8_t region_count = 0;  // regions in the tree after this step
  uint16_t region_exemplars = 0;
  bool idle = false;      // M(t) was chosen in idle mode
  bool explored = false;  // M(t) was a random (ε) choice
  // A split that finished in this step, or (split_budget > 0) in work()
  // since the previous step.
  SplitOutcome split = SplitOutcome::kNone;
};

// One region of the tree, as dumped to the host.
struct RegionSnapshot {
  uint8_t id = 0;
  uint8_t parent = kNoRegion;
  uint8_t left = kNoRegion;
  uint8_t right = kNoRegion;
  bool leaf = true;
  uint8_t split_dim = 0;
  float split_value = 0.0f;
  uint16_t exemplars = 0;
  float mean_error = 0.0f;
  float action_value = 0.0f;
  float tau1 = 0.0f;
  uint8_t n_features = 0;  // leaves: weights are n_features × n_outputs, row = feature
  uint8_t n_outputs = 0;
  float weights[kMaxFeatures * kMaxSensors] = {};
};

struct EngineCounters {
  uint32_t inputs_clamped = 0;    // sensor values outside the spec or not finite
  uint32_t bad_calls = 0;         // select/learn called out of order or with bad arguments
  uint32_t actions_replaced = 0;  // learn() told that the applied action differed from M(t)
};

class Engine {
 public:
  // Validates spec, params and memory. On failure returns false and, if
  // `why` is given, a static reason string.
  [[nodiscard]] bool init(const NodeSpec& spec, const EngineParams& params, const TreeMemory& memory,
                          const EngineOptions& options, const char** why = nullptr);
  // Sets S(0).
  void start(const float* s0);

  // Phase 1. candidates: n rows of n_m values. idle_action: n_m values.
  [[nodiscard]] bool select(const float* candidates, uint16_t n, const float* idle_action, float* m_out);
  // Phase 2. s_next: n_s values. rec may be null. applied_m (n_m values, may
  // be null): the action the actuators really received, when a safety limit
  // changed M(t); the exemplar then records what was done, not what was asked.
  [[nodiscard]] bool learn(const float* s_next, StepRecord* rec, const float* applied_m = nullptr);
  // Whole step around a node (Figure 7).
  [[nodiscard]] bool step(Node& node, StepRecord* rec);
  // One slice (options.split_budget) of a pending split; the outcome when it
  // finished in this call, else kNone. Its StepRecord is the next learn()'s.
  SplitOutcome work();
  bool split_pending() const { return tree_.split_pending(); }

  // Replaces the parameters if they validate and fit this engine's memory.
  // A new split_threshold rescales the τ1 of every existing region.
  [[nodiscard]] ParamError set_params(const EngineParams& params);
  // validate() plus the capacity of this engine's KGA rings.
  [[nodiscard]] ParamError check(const EngineParams& params) const;
  [[nodiscard]] bool snapshot(uint8_t region_id, RegionSnapshot* out) const;

  const EngineParams& params() const { return params_; }
  const NodeSpec& spec() const { return spec_; }
  const RegionTree& tree() const { return tree_; }
  // Splits so far: the tree's shape changes with this number only (a
  // retraction leaves it as it was), so a paced dump can tell it is stale.
  uint32_t split_count() const { return tree_.counters().splits; }
  const IdleMode& idle_mode() const { return idle_; }
  const EngineCounters& counters() const { return counters_; }
  uint32_t steps() const { return step_; }
  bool idle() const { return idle_.idle(); }
  Policy policy() const { return options_.policy; }
  const float* state() const { return s_; }

 private:
  void sanitize(const float* in, float* out);
  void take_applied(const float* applied_m);

  NodeSpec spec_;
  EngineParams params_{};
  EngineOptions options_;
  RegionTree tree_;
  IdleMode idle_;
  Prng prng_;
  EngineCounters counters_;
  uint8_t window_capacity_ = 0;
  uint8_t delay_capacity_ = 0;
  bool started_ = false;  // (the small members side by side: no padding between them)
  bool selected_ = false;
  uint32_t step_ = 0;
  float s_[kMaxSensors] = {};
  float m_[kMaxMotors] = {};
  float best_value_ = 0.0f;
  float epsilon_ = 0.0f;
  bool chose_idle_ = false;
  bool explored_ = false;
  SplitOutcome finished_split_ = SplitOutcome::kNone;  // by work(), reported by the next learn()
};

}  // namespace cbla
