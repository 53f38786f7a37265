#include "cbla/params.h"

#include <cmath>
#include <cstring>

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
  p.idle_window = 20;                     // [20]
  p.idle_enter_threshold = 5.0f;          // [5]
  p.idle_exit_change_threshold = 60.0f;   // [60]
  p.idle_min_active_steps = 200;          // 10 s [300 steps of 0.03 s = 9 s]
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
  const float values[] = {p.split_threshold, p.split_threshold_growth, p.split_error_threshold,
                          p.split_quality_threshold, p.value_smoothing, p.epsilon_max, p.epsilon_min,
                          p.epsilon_value_low, p.epsilon_value_high, p.idle_enter_threshold,
                          p.idle_exit_threshold, p.idle_exit_change_threshold,
                          p.idle_action_probability, p.ridge};
  for (float v : values) {
    if (!finite(v)) return false;
  }
  return true;
}

constexpr ParamInfo kTable[kParamCount] = {
    {ParamId::kSplitThreshold, "split_threshold"},
    {ParamId::kSplitThresholdGrowth, "split_threshold_growth"},
    {ParamId::kSplitErrorThreshold, "split_error_threshold"},
    {ParamId::kSplitQualityThreshold, "split_quality_threshold"},
    {ParamId::kSplitLockSteps, "split_lock_steps"},
    {ParamId::kKgaWindow, "kga_window"},
    {ParamId::kKgaDelay, "kga_delay"},
    {ParamId::kValueSmoothing, "value_smoothing"},
    {ParamId::kEpsilonMax, "epsilon_max"},
    {ParamId::kEpsilonMin, "epsilon_min"},
    {ParamId::kEpsilonValueLow, "epsilon_value_low"},
    {ParamId::kEpsilonValueHigh, "epsilon_value_high"},
    {ParamId::kIdleEnabled, "idle_enabled"},
    {ParamId::kIdleWindow, "idle_window"},
    {ParamId::kIdleEnterThreshold, "idle_enter_threshold"},
    {ParamId::kIdleExitThreshold, "idle_exit_threshold"},
    {ParamId::kIdleExitChangeThreshold, "idle_exit_change_threshold"},
    {ParamId::kIdleMinActiveSteps, "idle_min_active_steps"},
    {ParamId::kIdleActionProbability, "idle_action_probability"},
    {ParamId::kRidge, "ridge"},
};
static_assert(sizeof(kTable) / sizeof(kTable[0]) == kParamCount, "one table row per ParamId");

// Integer-valued fields accept only whole numbers inside their type's range.
bool to_uint(float v, float max, uint32_t* out) {
  if (!finite(v) || v < 0.0f || v > max || std::floor(v) != v) return false;
  *out = static_cast<uint32_t>(v);
  return true;
}

}  // namespace

ParamError validate(const EngineParams& p) {
  if (!all_finite(p)) return ParamError::kNotFinite;
  if (p.split_threshold < 2.0f || p.split_threshold > static_cast<float>(kMaxExemplarsPerEngine))
    return ParamError::kSplitThreshold;
  if (p.split_threshold_growth < 1.0f || p.split_threshold_growth > 10.0f) return ParamError::kSplitThresholdGrowth;
  if (p.split_error_threshold < 0.0f || p.split_error_threshold > 1.0e6f) return ParamError::kSplitErrorThreshold;
  if (p.split_quality_threshold < 0.0f || p.split_quality_threshold >= 1.0f) return ParamError::kSplitQualityThreshold;
  if (p.split_lock_steps > 60000U) return ParamError::kSplitLockSteps;
  if (p.kga_window < 1U || p.kga_window > kMaxKgaWindow) return ParamError::kKgaWindow;
  if (p.kga_delay < 1U || p.kga_delay > kMaxKgaDelay) return ParamError::kKgaDelay;
  if (!(p.value_smoothing > 0.0f) || p.value_smoothing > 1.0f) return ParamError::kValueSmoothing;
  if (p.epsilon_min < 0.0f || p.epsilon_max > 1.0f || p.epsilon_min > p.epsilon_max) return ParamError::kEpsilonRange;
  if (!(p.epsilon_value_low < p.epsilon_value_high)) return ParamError::kEpsilonValueRange;
  if (p.idle_window < 1U || p.idle_window > kMaxIdleWindow) return ParamError::kIdleWindow;
  if (!(p.idle_enter_threshold <= p.idle_exit_threshold) || p.idle_exit_change_threshold <= 0.0f)
    return ParamError::kIdleThresholds;
  if (p.idle_min_active_steps > 60000U) return ParamError::kIdleMinActive;
  if (p.idle_action_probability < 0.0f || p.idle_action_probability > 1.0f) return ParamError::kIdleActionProbability;
  if (p.ridge < 0.0f || p.ridge > 1.0e3f) return ParamError::kRidge;
  return ParamError::kOk;
}

const char* describe(ParamError e) {
  switch (e) {
    case ParamError::kOk: return "ok";
    case ParamError::kSplitThreshold: return "split_threshold must be in [2, 4096]";
    case ParamError::kSplitThresholdGrowth: return "split_threshold_growth must be in [1, 10]";
    case ParamError::kSplitErrorThreshold: return "split_error_threshold must be in [0, 1e6]";
    case ParamError::kSplitQualityThreshold: return "split_quality_threshold must be in [0, 1)";
    case ParamError::kSplitLockSteps: return "split_lock_steps must be an integer in [0, 60000]";
    case ParamError::kKgaWindow: return "kga_window must be an integer in [1, 16]";
    case ParamError::kKgaDelay: return "kga_delay must be an integer in [1, 48]";
    case ParamError::kValueSmoothing: return "value_smoothing must be in (0, 1]";
    case ParamError::kEpsilonRange: return "need 0 <= epsilon_min <= epsilon_max <= 1";
    case ParamError::kEpsilonValueRange: return "need epsilon_value_low < epsilon_value_high";
    case ParamError::kIdleWindow: return "idle_window must be an integer in [1, 32]";
    case ParamError::kIdleThresholds: return "need idle_enter <= idle_exit and idle_exit_change > 0";
    case ParamError::kIdleMinActive: return "idle_min_active_steps must be an integer in [0, 60000]";
    case ParamError::kIdleActionProbability: return "idle_action_probability must be in [0, 1]";
    case ParamError::kRidge: return "ridge must be in [0, 1000]";
    case ParamError::kNotFinite: return "value is not a finite number";
  }
  return "unknown error";
}

const ParamInfo* param_table() { return kTable; }

bool param_id_from_name(const char* name, ParamId* out) {
  if (name == nullptr) return false;
  for (const ParamInfo& info : kTable) {
    if (std::strcmp(info.name, name) == 0) {
      *out = info.id;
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
  }
  return false;
}

ParamError param_write(EngineParams& p, ParamId id, float value, bool* known) {
  *known = true;
  if (!finite(value)) return ParamError::kNotFinite;
  uint32_t u = 0;
  switch (id) {
    case ParamId::kSplitThreshold: p.split_threshold = value; break;
    case ParamId::kSplitThresholdGrowth: p.split_threshold_growth = value; break;
    case ParamId::kSplitErrorThreshold: p.split_error_threshold = value; break;
    case ParamId::kSplitQualityThreshold: p.split_quality_threshold = value; break;
    case ParamId::kSplitLockSteps:
      if (!to_uint(value, 60000.0f, &u)) return ParamError::kSplitLockSteps;
      p.split_lock_steps = static_cast<uint16_t>(u);
      break;
    case ParamId::kKgaWindow:
      if (!to_uint(value, 255.0f, &u)) return ParamError::kKgaWindow;
      p.kga_window = static_cast<uint8_t>(u);
      break;
    case ParamId::kKgaDelay:
      if (!to_uint(value, 255.0f, &u)) return ParamError::kKgaDelay;
      p.kga_delay = static_cast<uint8_t>(u);
      break;
    case ParamId::kValueSmoothing: p.value_smoothing = value; break;
    case ParamId::kEpsilonMax: p.epsilon_max = value; break;
    case ParamId::kEpsilonMin: p.epsilon_min = value; break;
    case ParamId::kEpsilonValueLow: p.epsilon_value_low = value; break;
    case ParamId::kEpsilonValueHigh: p.epsilon_value_high = value; break;
    case ParamId::kIdleEnabled:
      if (!to_uint(value, 1.0f, &u)) return ParamError::kIdleThresholds;
      p.idle_enabled = (u != 0U);
      break;
    case ParamId::kIdleWindow:
      if (!to_uint(value, 60000.0f, &u)) return ParamError::kIdleWindow;
      p.idle_window = static_cast<uint16_t>(u);
      break;
    case ParamId::kIdleEnterThreshold: p.idle_enter_threshold = value; break;
    case ParamId::kIdleExitThreshold: p.idle_exit_threshold = value; break;
    case ParamId::kIdleExitChangeThreshold: p.idle_exit_change_threshold = value; break;
    case ParamId::kIdleMinActiveSteps:
      if (!to_uint(value, 60000.0f, &u)) return ParamError::kIdleMinActive;
      p.idle_min_active_steps = static_cast<uint16_t>(u);
      break;
    case ParamId::kIdleActionProbability: p.idle_action_probability = value; break;
    case ParamId::kRidge: p.ridge = value; break;
    default:
      *known = false;
      return ParamError::kOk;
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
