#include "cbla/engine.h"

#include <cmath>

namespace cbla {

namespace {
constexpr uint32_t kUnlimitedWork = 0xFFFFFFFFU;
}  // namespace

bool Engine::init(const NodeSpec& spec, const EngineParams& params, const TreeMemory& memory,
                  const EngineOptions& options, const char** why) {
  const char* reason = validate(spec);
  if (reason == nullptr) {
    window_capacity_ = memory.kga_window_capacity;
    delay_capacity_ = memory.kga_delay_capacity;
    const ParamError e = check(params);
    if (e != ParamError::kOk) reason = describe(e);
  }
  if (reason == nullptr && !tree_.init(spec, memory, params, 0)) reason = "engine memory does not fit the node";
  if (reason != nullptr) {
    if (why != nullptr) *why = reason;
    return false;
  }
  spec_ = spec;
  params_ = params;
  options_ = options;
  prng_.reseed(options.seed);
  idle_.reset(0);
  counters_ = EngineCounters{};
  step_ = 0;
  started_ = false;
  selected_ = false;
  return true;
}

ParamError Engine::check(const EngineParams& params) const {
  const ParamError e = validate(params);
  if (e != ParamError::kOk) return e;
  if (params.kga_window > window_capacity_) return ParamError::kKgaWindowCapacity;
  if (params.kga_delay > delay_capacity_) return ParamError::kKgaDelayCapacity;
  return ParamError::kOk;
}

ParamError Engine::set_params(const EngineParams& params) {
  const ParamError e = check(params);
  if (e != ParamError::kOk) return e;
  // τ1 lives in every region (inherited and grown per split); a new root
  // threshold rescales the whole tree so the change takes effect now.
  if (params.split_threshold != params_.split_threshold) {
    tree_.scale_split_thresholds(params.split_threshold / params_.split_threshold);
  }
  params_ = params;
  return ParamError::kOk;
}

void Engine::sanitize(const float* in, float* out) {
  for (uint8_t i = 0; i < spec_.n_s; ++i) {
    float v = in[i];
    const VarSpec& var = spec_.s[i];
    if (!std::isfinite(v) || v < var.lo) {  // a NaN sensor reads as the bottom of its range
      v = var.lo;
      ++counters_.inputs_clamped;
    } else if (v > var.hi) {
      v = var.hi;
      ++counters_.inputs_clamped;
    }
    out[i] = v;
  }
}

void Engine::start(const float* s0) {
  sanitize(s0, s_);
  started_ = true;
  selected_ = false;
}

bool Engine::select(const float* candidates, uint16_t n, const float* idle_action, float* m_out) {
  if (!started_ || candidates == nullptr || n == 0U || n > kMaxCandidates || m_out == nullptr) {
    ++counters_.bad_calls;
    return false;
  }
  const uint8_t n_s = spec_.n_s;
  const uint8_t n_m = spec_.n_m;
  float values[kMaxCandidates];
  float sm[kMaxInputs];
  for (uint8_t i = 0; i < n_s; ++i) sm[i] = s_[i];
  if (n_m == 1U) {
    // One motor: the leaves along M for this S once, then each candidate's
    // slice (the same leaf find_leaf would give it), mostly in order.
    sm[n_s] = candidates[0];
    RegionTree::Slice slices[kMaxRegions];
    const uint8_t k = tree_.slices(sm, n_s, slices, kMaxRegions);
    // The slices' bounds and values in flat arrays for the candidate loop
    // (no 24-byte stride per look-up).
    int64_t slice_lo[kMaxRegions];
    int64_t slice_hi[kMaxRegions];
    float slice_value[kMaxRegions];
    for (uint8_t i = 0; i < k; ++i) {
      slice_lo[i] = slices[i].lo;
      slice_hi[i] = slices[i].hi;
      slice_value[i] = tree_.region(slices[i].leaf).action_value;
    }
    uint8_t at = 0;
    for (uint16_t c = 0; c < n; ++c) {
      const int64_t key = RegionTree::key(candidates[c]);
      // Every read is behind `at < k`: only the k entries written are read.
      // cppcheck-suppress uninitvar
      if (at >= k || key < slice_lo[at]) at = 0;
      // cppcheck-suppress uninitvar
      while (at < k && key >= slice_hi[at]) ++at;
      if (at < k && key >= slice_lo[at]) {
        values[c] = slice_value[at];
      } else {  // not covered (a corrupt tree): the walk itself
        sm[n_s] = candidates[c];
        values[c] = tree_.region(tree_.find_leaf(sm)).action_value;
      }
    }
  } else {
    for (uint16_t c = 0; c < n; ++c) {
      for (uint8_t j = 0; j < n_m; ++j) sm[n_s + j] = candidates[c * n_m + j];
      values[c] = tree_.region(tree_.find_leaf(sm)).action_value;
    }
  }
  Selection sel = ActionSelector::select(params_, values, n, options_.policy, prng_);
  best_value_ = sel.best_value;
  epsilon_ = sel.epsilon;
  explored_ = sel.explored;

  if (options_.policy == Policy::kCbla) (void)idle_.update(params_, best_value_, step_);
  chose_idle_ = false;
  if (options_.policy == Policy::kCbla && idle_.idle() && idle_action != nullptr &&
      prng_.chance(params_.idle_action_probability)) {
    for (uint8_t j = 0; j < n_m; ++j) m_[j] = idle_action[j];
    chose_idle_ = true;
    explored_ = false;
  } else {
    for (uint8_t j = 0; j < n_m; ++j) m_[j] = candidates[sel.index * n_m + j];
  }
  for (uint8_t j = 0; j < n_m; ++j) m_out[j] = m_[j];
  selected_ = true;
  return true;
}

void Engine::take_applied(const float* applied_m) {
  bool changed = false;
  for (uint8_t j = 0; j < spec_.n_m; ++j) {
    const VarSpec& var = spec_.m[j];
    float v = applied_m[j];
    if (!std::isfinite(v)) continue;  // nothing known about this actuator: keep M(t)
    v = v < var.lo ? var.lo : (v > var.hi ? var.hi : v);
    if (v != m_[j]) {
      m_[j] = v;
      changed = true;
    }
  }
  if (changed) ++counters_.actions_replaced;
}

bool Engine::learn(const float* s_next_in, StepRecord* rec, const float* applied_m) {
  if (!selected_ || s_next_in == nullptr) {
    ++counters_.bad_calls;
    return false;
  }
  if (applied_m != nullptr) take_applied(applied_m);
  // A split work() has not finished yet ends now, before this step reads the tree.
  SplitOutcome outcome = finished_split_;
  finished_split_ = SplitOutcome::kNone;
  while (tree_.split_pending()) {
    uint32_t budget = kUnlimitedWork;
    outcome = tree_.continue_split(params_, &budget);
  }
  const uint8_t n_s = spec_.n_s;
  const uint8_t n_m = spec_.n_m;
  float s_next[kMaxSensors];
  sanitize(s_next_in, s_next);
  float sm[kMaxInputs];
  for (uint8_t i = 0; i < n_s; ++i) sm[i] = s_[i];
  for (uint8_t j = 0; j < n_m; ++j) sm[n_s + j] = m_[j];

  const uint8_t leaf = tree_.find_leaf(sm);
  float s_pred[kMaxSensors];
  tree_.predict(leaf, sm, params_.ridge, s_pred);
  const float error = Kga::rms(s_next, s_pred, n_s);
  const float reward = tree_.append(leaf, s_, m_, s_next, error, params_);

  if (!tree_.split_pending() && tree_.wants_split(leaf, params_, step_)) {
    // Without a budget the whole split runs here; with one it only starts
    // (work() continues it).
    uint32_t budget = options_.split_budget == 0U ? kUnlimitedWork : 0U;
    const SplitOutcome now = tree_.start_split(leaf, params_, options_.search, prng_, step_, &budget);
    if (now != SplitOutcome::kNone) outcome = now;
  }

  if (rec != nullptr) {
    rec->step = step_;
    rec->n_s = n_s;
    rec->n_m = n_m;
    for (uint8_t i = 0; i < n_s; ++i) {
      rec->s[i] = s_[i];
      rec->s_next[i] = s_next[i];
      rec->s_pred[i] = s_pred[i];
    }
    for (uint8_t j = 0; j < n_m; ++j) rec->m[j] = m_[j];
    const Region& r = tree_.region(leaf);
    rec->error = error;
    rec->mean_error = r.kga.mean_error;
    rec->reward = reward;
    rec->action_value = r.action_value;
    rec->best_action_value = best_value_;
    rec->epsilon = epsilon_;
    rec->region = leaf;
    rec->region_count = tree_.count();
    rec->region_exemplars = r.exemplars.count;
    rec->idle = chose_idle_ || idle_.idle();
    rec->explored = explored_;
    rec->split = outcome;
  }
  for (uint8_t i = 0; i < n_s; ++i) s_[i] = s_next[i];
  selected_ = false;
  ++step_;
  return true;
}

bool Engine::step(Node& node, StepRecord* rec) {
  float candidates[kMaxCandidates * kMaxMotors];
  const uint16_t max = static_cast<uint16_t>(kMaxCandidates);
  const uint16_t n = node.possible_actions(s_, candidates, max);
  float idle_action[kMaxMotors];
  node.idle_action(idle_action);
  float m[kMaxMotors];
  if (!select(candidates, n, idle_action, m)) return false;
  node.actuate(m);
  float s_next[kMaxSensors];
  node.report(s_next);
  return learn(s_next, rec);
}

SplitOutcome Engine::work() {
  if (!tree_.split_pending()) return SplitOutcome::kNone;
  uint32_t budget = options_.split_budget == 0U ? kUnlimitedWork : options_.split_budget;
  const SplitOutcome outcome = tree_.continue_split(params_, &budget);
  if (outcome != SplitOutcome::kNone) finished_split_ = outcome;
  return outcome;
}

bool Engine::snapshot(uint8_t id, RegionSnapshot* out) const {
  if (out == nullptr || !tree_.valid(id)) return false;
  const Region& r = tree_.region(id);
  *out = RegionSnapshot{};
  out->id = id;
  out->parent = r.parent;
  out->left = r.left;
  out->right = r.right;
  out->leaf = r.is_leaf();
  out->split_dim = r.split_dim;
  out->split_value = r.split_value;
  out->exemplars = r.exemplars.count;
  out->mean_error = r.kga.mean_error;
  out->action_value = r.action_value;
  out->tau1 = r.tau1;
  if (out->leaf) {
    out->n_features = tree_.features();
    out->n_outputs = tree_.outputs();
    (void)tree_.weights(id, params_.ridge, out->weights);
  }
  return true;
}

}  // namespace cbla
