// Learning parameters of one engine, as one plain struct, with the defaults
// of each node type and a validation that names the offending field.
//
// Units: errors, thresholds on errors and action values are in the node's raw
// sensor units (12-bit ADC counts, accelerometer counts), because the KGA
// computes its RMS error in those units.
#pragma once
#include <cstddef>
#include <cstdint>

#include "cbla/limits.h"
#include "cbla/param_ids.h"

namespace cbla {

struct EngineParams {
  // Region splitting (paper §III-B.3, criteria 1 and 2).
  float split_threshold;          // τ1 of the root: split when exemplars N > τ1
  float split_threshold_growth;   // τ1 of a child = parent's τ1 × growth
  float split_error_threshold;    // τ2: split only when mean error > τ2
  float split_quality_threshold;  // minimum relative variance reduction, else retract
  uint16_t split_lock_steps;      // no split attempts this long after a retraction
  // Knowledge gain assessor.
  uint8_t kga_window;     // δ: mean error over the last δ errors of a region
  uint8_t kga_delay;      // τ: metaM = the mean error τ appends earlier
  float value_smoothing;  // action value ← value + α (reward − value); 1 = latest reward
  // Adaptive ε-greedy: best action value mapped linearly from
  // [value_low, value_high] onto ε in [epsilon_max, epsilon_min].
  float epsilon_max;
  float epsilon_min;
  float epsilon_value_low;
  float epsilon_value_high;
  // Idle mode (paper §III-B.4).
  bool idle_enabled;
  // Virtual inputs (paper §III-C) for this node: the board application adds
  // them to S; the engine only keeps the value (board/board.h). It sits in
  // what was padding, so stored configurations keep their layout (0 = off).
  bool virtual_inputs;
  uint16_t idle_window;              // steps averaged for the windowed best action value
  float idle_enter_threshold;        // enter when windowed value < this
  float idle_exit_threshold;         // exit when windowed value > this ...
  float idle_exit_change_threshold;  // ... or when it rose by more than this over one window
  uint16_t idle_min_active_steps;    // stay active at least this long after leaving idle
  float idle_action_probability;     // while idle, choose the idle action this often
  // Prediction model.
  float ridge;  // Tikhonov term on the (normalised) non-bias weights

  static EngineParams protocell_defaults();
  static EngineParams tentacle_defaults();
};

enum class ParamError : uint8_t {
  kOk = 0,
  kSplitThreshold,
  kSplitThresholdGrowth,
  kSplitErrorThreshold,
  kSplitQualityThreshold,
  kSplitLockSteps,
  kKgaWindow,
  kKgaDelay,
  kValueSmoothing,
  kEpsilonRange,       // out of [0, 1], or epsilon_min > epsilon_max
  kEpsilonValueRange,  // epsilon_value_low >= epsilon_value_high
  kIdleEnabled,
  kIdleWindow,
  kIdleThresholds,  // idle_enter_threshold > idle_exit_threshold
  kIdleExitChangeThreshold,
  kIdleMinActive,
  kIdleActionProbability,
  kRidge,
  kNotFinite,
  kVirtualInputs,  // appended: the numbers above are what the bus reports
  // Within the schema's range but above what this engine's KGA rings hold
  // (Engine::check; engine_storage.h sizes them per node type).
  kKgaWindowCapacity,
  kKgaDelayCapacity,
};
constexpr ParamError kLastParamError = ParamError::kKgaDelayCapacity;  // keep at the last enumerator

// The longest text describe() returns, in bytes without the NUL: a
// ConfigReply's reason_text (48, proto/cbla.options) carries every reason
// whole. params.cpp checks each text against it at compile time, the bus
// service checks it against the reply's field, tools/gen_wire_tables.py the
// range texts it generates.
constexpr size_t kMaxReasonLength = 48U;

// Returns kOk when every field is in range; otherwise the first bad field.
[[nodiscard]] ParamError validate(const EngineParams& p);
// Human-readable reason for a validation result (static string, never null,
// at most kMaxReasonLength bytes): names the parameter and its range.
const char* describe(ParamError e);

// The parameters addressable over the bus and in config files (ParamId,
// kParamCount, kParamRows with each one's name, type and range) are generated
// from proto/cbla.proto into cbla/param_ids.h.

// The table row of `id`; nullptr for an id that does not exist.
const ParamRow* param_row(ParamId id);
// Which parameter an error is about (the first in id order for a rule between
// two); 0 for kOk and kNotFinite.
ParamId param_of(ParamError e);
// Looks up by name; returns false when unknown.
[[nodiscard]] bool param_id_from_name(const char* name, ParamId* out);
// Reads a parameter as float (integers and bools converted). False if unknown id.
[[nodiscard]] bool param_get(const EngineParams& p, ParamId id, float* value);
// Writes one field only: its own type and integer checks, no cross-field
// validation (for setting several values that are consistent together, then
// validating once). `p` is changed only on kOk; `*known` as for param_set.
[[nodiscard]] ParamError param_write(EngineParams& p, ParamId id, float value, bool* known);
// Writes one parameter into a copy and validates the whole struct; `p` is
// changed only when the result is kOk, so a rejected set changes nothing.
// `*known` is set false (and `p` left alone) for an id that does not exist.
[[nodiscard]] ParamError param_set(EngineParams& p, ParamId id, float value, bool* known);

}  // namespace cbla
