#include "cbla/params.h"

#include <cmath>
#include <cstddef>
#include <cstring>

#include "cbla/engine_storage.h"

namespace cbla {

namespace {

// Values both node types share: the 2015 code's ε mapping, idle exit
// threshold and idle-action probability, the split quality threshold and a
// ridge of 0.1 % of each input's spread in its region.
EngineParams common_defaults() {
  EngineParams p{};
  p.split_quality_threshold = 0.05f;
  p.value_smoothing = 1.0f;
  p.epsilon_max = 0.8f;
  p.epsilon_min = 0.05f;
  p.epsilon_value_low = -50.0f;
  p.epsilon_value_high = 10.0f;
  p.idle_enabled = true;
  p.idle_exit_threshold = 35.0f;
  p.idle_action_probability = 0.95f;
  p.ridge = 1e-3f;
  return p;
}

}  // namespace

// One set per node type, serving every scenario. Each value with its reason;
// the paper-era (2015 code) value in brackets. docs/engine.md has the table.
EngineParams EngineParams::protocell_defaults() {
  EngineParams p = common_defaults();
  // τ1 counts experience (exemplars the region received), not what it still
  // stores, so it is not bounded by the 384-exemplar pool. 100 = 5 s of a
  // 0.05 s loop and 25 exemplars per model feature [400 at 3000 stored per
  // expert; with it a 2500-step run refines once at most].
  p.split_threshold = 100.0f;
  p.split_threshold_growth = 1.5f;  // [1.5]
  p.split_error_threshold = 20.0f;  // raw counts: ~ the sensor noise at 50 % duty [20]
  p.split_lock_steps = 250;         // per region now [250]
  // [10 / 30 steps of the code's 0.03 s loop = 0.3 s / 0.9 s]: the same
  // times at the paper's 0.05 s loop.
  p.kga_window = 6;
  p.kga_delay = 18;
  p.idle_window = 12;                    // 0.6 s [20 steps of 0.03 s = 0.6 s]
  p.idle_enter_threshold = 5.0f;         // [5]
  p.idle_exit_change_threshold = 60.0f;  // [60]
  p.idle_min_active_steps = 200;         // 10 s [300 steps of 0.03 s = 9 s]
  return p;
}

EngineParams EngineParams::tentacle_defaults() {
  EngineParams p = common_defaults();
  // 8 exemplars per model feature (bias, accel x/y/z, IR, motion): both
  // children of a split can hold a determined model [25].
  p.split_threshold = 48.0f;
  p.split_threshold_growth = 1.2f;  // [1.2]
  p.split_error_threshold = 1.8f;   // accelerometer counts [1.8]
  p.split_lock_steps = 1;           // [1]
  // Each Tentacle step is already the mean of 125 samples over 12.5 s, so its
  // error needs no further averaging: δ = τ = 1 lets the reward answer a
  // change within one period [3 / 5 periods = 62 s behind the room].
  p.kga_window = 1;
  p.kga_delay = 1;
  p.idle_window = 1;                      // [1: the code used the latest best value]
  p.idle_enter_threshold = 1.0f;          // [1]
  p.idle_exit_change_threshold = 100.0f;  // [100]
  p.idle_min_active_steps = 4;            // 50 s [10]
  return p;
}

namespace {

bool finite(float v) { return std::isfinite(v); }

bool all_finite(const EngineParams& p) {
  const float values[] = {p.split_threshold,
                          p.split_threshold_growth,
                          p.split_error_threshold,
                          p.split_quality_threshold,
                          p.value_smoothing,
                          p.epsilon_max,
                          p.epsilon_min,
                          p.epsilon_value_low,
                          p.epsilon_value_high,
                          p.idle_enter_threshold,
                          p.idle_exit_threshold,
                          p.idle_exit_change_threshold,
                          p.idle_action_probability,
                          p.ridge};
  for (float v : values) {
    if (!finite(v)) return false;
  }
  return true;
}

static_assert(kParamRows[0].id == ParamId::kSplitThreshold &&
                  kParamRows[0].max == static_cast<float>(kMaxExemplarsPerEngine),
              "the schema's split_threshold range is the engine's exemplar ceiling");
static_assert(kParamRows[static_cast<uint8_t>(ParamId::kKgaWindow) - 1U].max == static_cast<float>(kMaxKgaWindow),
              "the schema's kga_window range is the KGA's capacity");
static_assert(kParamRows[static_cast<uint8_t>(ParamId::kKgaDelay) - 1U].max == static_cast<float>(kMaxKgaDelay),
              "the schema's kga_delay range is the KGA's capacity");
static_assert(kParamRows[static_cast<uint8_t>(ParamId::kIdleWindow) - 1U].max == static_cast<float>(kMaxIdleWindow),
              "the schema's idle_window range is idle mode's capacity");
static_assert(kParamRows[static_cast<uint8_t>(ParamId::kSplitLockSteps) - 1U].max <= 65535.0f &&
                  kParamRows[static_cast<uint8_t>(ParamId::kIdleMinActiveSteps) - 1U].max <= 65535.0f,
              "integer ranges fit their uint16_t fields");

constexpr bool rows_in_id_order() {
  for (uint8_t i = 0U; i < kParamCount; ++i) {
    if (static_cast<uint8_t>(kParamRows[i].id) != i + 1U) return false;
  }
  return true;
}
static_assert(rows_in_id_order(), "kParamRows[i] is the row of id i + 1");

// The error each parameter's own range reports, indexed by id - 1.
constexpr ParamError kRangeError[kParamCount] = {
    ParamError::kSplitThreshold,
    ParamError::kSplitThresholdGrowth,
    ParamError::kSplitErrorThreshold,
    ParamError::kSplitQualityThreshold,
    ParamError::kSplitLockSteps,
    ParamError::kKgaWindow,
    ParamError::kKgaDelay,
    ParamError::kValueSmoothing,
    ParamError::kEpsilonRange,
    ParamError::kEpsilonRange,
    ParamError::kEpsilonValueRange,
    ParamError::kEpsilonValueRange,
    ParamError::kIdleEnabled,
    ParamError::kIdleWindow,
    ParamError::kIdleThresholds,
    ParamError::kIdleThresholds,
    ParamError::kIdleExitChangeThreshold,
    ParamError::kIdleMinActive,
    ParamError::kIdleActionProbability,
    ParamError::kRidge,
    ParamError::kVirtualInputs,
};

// virtual_inputs took the padding byte after idle_enabled: configurations
// stored before it read as "off" (their padding was zero-initialised).
static_assert(sizeof(EngineParams) == 68U && offsetof(EngineParams, virtual_inputs) == 41U &&
                  offsetof(EngineParams, idle_window) == 42U,
              "the stored layout of EngineParams");

ParamError range_error(ParamId id) { return kRangeError[static_cast<uint8_t>(id) - 1U]; }

bool in_range(const ParamRow& row, float v) {
  if (row.has_min && (row.min_exclusive ? !(v > row.min) : !(v >= row.min))) return false;
  if (row.has_max && (row.max_exclusive ? !(v < row.max) : !(v <= row.max))) return false;
  return row.type == ParamType::kReal || std::floor(v) == v;
}

}  // namespace

const ParamRow* param_row(ParamId id) {
  const uint8_t n = static_cast<uint8_t>(id);
  return (n >= 1U && n <= kParamCount) ? &kParamRows[n - 1U] : nullptr;
}

ParamId param_of(ParamError e) {
  if (e == ParamError::kKgaWindowCapacity) return ParamId::kKgaWindow;
  if (e == ParamError::kKgaDelayCapacity) return ParamId::kKgaDelay;
  for (uint8_t i = 0U; i < kParamCount; ++i) {
    if (kRangeError[i] == e) return kParamRows[i].id;
  }
  return static_cast<ParamId>(0U);
}

ParamError validate(const EngineParams& p) {
  if (!all_finite(p)) return ParamError::kNotFinite;
  for (const ParamRow& row : kParamRows) {
    float v = 0.0f;
    if (!param_get(p, row.id, &v) || !in_range(row, v)) return range_error(row.id);
  }
  // Rules between parameters (the schema has each value's own range only).
  if (p.epsilon_min > p.epsilon_max) return ParamError::kEpsilonRange;
  if (!(p.epsilon_value_low < p.epsilon_value_high)) return ParamError::kEpsilonValueRange;
  if (!(p.idle_enter_threshold <= p.idle_exit_threshold)) return ParamError::kIdleThresholds;
  return ParamError::kOk;
}

// The capacities describe() names are those engine_storage.h gives each node type.
static_assert(ProtocellStorage::kKgaWindow == 12U && TentacleStorage::kKgaWindow == 4U &&
                  ProtocellStorage::kKgaDelay == 36U && TentacleStorage::kKgaDelay == 6U,
              "describe()'s capacity texts");

const char* describe(ParamError e) {
  switch (e) {
    case ParamError::kOk: return "ok";
    case ParamError::kNotFinite: return "value is not a finite number";
    case ParamError::kEpsilonRange: return "need 0 <= epsilon_min <= epsilon_max <= 1";
    case ParamError::kEpsilonValueRange: return "need epsilon_value_low < epsilon_value_high";
    case ParamError::kIdleThresholds: return "need idle_enter_threshold <= idle_exit_threshold";
    case ParamError::kKgaWindowCapacity: return "kga_window: at most 12 (Protocell), 4 (Tentacle)";
    case ParamError::kKgaDelayCapacity: return "kga_delay: at most 36 (Protocell), 6 (Tentacle)";
    default: break;
  }
  const ParamRow* row = param_row(param_of(e));
  return row != nullptr ? row->range_text : "unknown error";
}

bool param_id_from_name(const char* name, ParamId* out) {
  if (name == nullptr) return false;
  for (const ParamRow& row : kParamRows) {
    if (std::strcmp(row.name, name) == 0) {
      *out = row.id;
      return true;
    }
  }
  return false;
}

bool param_get(const EngineParams& p, ParamId id, float* value) {
  switch (id) {
    case ParamId::kSplitThreshold: *value = p.split_threshold; return true;
    case ParamId::kSplitThresholdGrowth: *value = p.split_threshold_growth; return true;
    case ParamId::kSplitErrorThreshold: *value = p.split_error_threshold; return true;
    case ParamId::kSplitQualityThreshold: *value = p.split_quality_threshold; return true;
    case ParamId::kSplitLockSteps: *value = static_cast<float>(p.split_lock_steps); return true;
    case ParamId::kKgaWindow: *value = static_cast<float>(p.kga_window); return true;
    case ParamId::kKgaDelay: *value = static_cast<float>(p.kga_delay); return true;
    case ParamId::kValueSmoothing: *value = p.value_smoothing; return true;
    case ParamId::kEpsilonMax: *value = p.epsilon_max; return true;
    case ParamId::kEpsilonMin: *value = p.epsilon_min; return true;
    case ParamId::kEpsilonValueLow: *value = p.epsilon_value_low; return true;
    case ParamId::kEpsilonValueHigh: *value = p.epsilon_value_high; return true;
    case ParamId::kIdleEnabled: *value = p.idle_enabled ? 1.0f : 0.0f; return true;
    case ParamId::kIdleWindow: *value = static_cast<float>(p.idle_window); return true;
    case ParamId::kIdleEnterThreshold: *value = p.idle_enter_threshold; return true;
    case ParamId::kIdleExitThreshold: *value = p.idle_exit_threshold; return true;
    case ParamId::kIdleExitChangeThreshold: *value = p.idle_exit_change_threshold; return true;
    case ParamId::kIdleMinActiveSteps: *value = static_cast<float>(p.idle_min_active_steps); return true;
    case ParamId::kIdleActionProbability: *value = p.idle_action_probability; return true;
    case ParamId::kRidge: *value = p.ridge; return true;
    case ParamId::kVirtualInputs: *value = p.virtual_inputs ? 1.0f : 0.0f; return true;
  }
  return false;
}

ParamError param_write(EngineParams& p, ParamId id, float value, bool* known) {
  const ParamRow* row = param_row(id);
  *known = row != nullptr;
  if (row == nullptr) return ParamError::kOk;
  if (!finite(value)) return ParamError::kNotFinite;
  // A whole number inside its range fits the field it is cast to (the
  // static_asserts above); reals are range-checked by validate().
  if (row->type != ParamType::kReal && !in_range(*row, value)) return range_error(id);
  switch (id) {
    case ParamId::kSplitThreshold: p.split_threshold = value; break;
    case ParamId::kSplitThresholdGrowth: p.split_threshold_growth = value; break;
    case ParamId::kSplitErrorThreshold: p.split_error_threshold = value; break;
    case ParamId::kSplitQualityThreshold: p.split_quality_threshold = value; break;
    case ParamId::kSplitLockSteps: p.split_lock_steps = static_cast<uint16_t>(value); break;
    case ParamId::kKgaWindow: p.kga_window = static_cast<uint8_t>(value); break;
    case ParamId::kKgaDelay: p.kga_delay = static_cast<uint8_t>(value); break;
    case ParamId::kValueSmoothing: p.value_smoothing = value; break;
    case ParamId::kEpsilonMax: p.epsilon_max = value; break;
    case ParamId::kEpsilonMin: p.epsilon_min = value; break;
    case ParamId::kEpsilonValueLow: p.epsilon_value_low = value; break;
    case ParamId::kEpsilonValueHigh: p.epsilon_value_high = value; break;
    case ParamId::kIdleEnabled: p.idle_enabled = value != 0.0f; break;
    case ParamId::kIdleWindow: p.idle_window = static_cast<uint16_t>(value); break;
    case ParamId::kIdleEnterThreshold: p.idle_enter_threshold = value; break;
    case ParamId::kIdleExitThreshold: p.idle_exit_threshold = value; break;
    case ParamId::kIdleExitChangeThreshold: p.idle_exit_change_threshold = value; break;
    case ParamId::kIdleMinActiveSteps: p.idle_min_active_steps = static_cast<uint16_t>(value); break;
    case ParamId::kIdleActionProbability: p.idle_action_probability = value; break;
    case ParamId::kRidge: p.ridge = value; break;
    case ParamId::kVirtualInputs: p.virtual_inputs = value != 0.0f; break;
  }
  return ParamError::kOk;
}

ParamError param_set(EngineParams& p, ParamId id, float value, bool* known) {
  EngineParams next = p;
  const ParamError written = param_write(next, id, value, known);
  if (!*known || written != ParamError::kOk) return written;
  const ParamError err = validate(next);
  if (err == ParamError::kOk) p = next;
  return err;
}

}  // namespace cbla
