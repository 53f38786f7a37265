#include "board/board.h"

#include <cmath>

namespace board {

// The portable part's budget is 40 KB of the Teensy's 64 KB RAM
// (docs/firmware.md, "Memory budget"); the Board object holds all of it
// (engine storage for 4 nodes, split scratch).
static_assert(sizeof(Board) <= 40U * 1024U, "board RAM budget");

namespace {
bool in_range(float v, float lo, float hi) { return std::isfinite(v) && v >= lo && v <= hi; }
uint64_t to_us(float s) { return static_cast<uint64_t>(s * 1.0e6f + 0.5f); }
// A wire of a motion: left wire for left and centre, right for right and centre.
bool wire_used(uint8_t motion, uint8_t wire) {
  if (motion == 3U) return true;
  return (wire == 0U && motion == 1U) || (wire == 1U && motion == 2U);
}
// A Tentacle's actuator output in its range, for the activity values: the
// share of its two wires a motion drives (rest 0, left or right 0.5, centre
// 1; the paper's "sum of all actuator outputs"). The motion's index is a
// name, not a magnitude: right is not twice left.
float wires_driven(uint8_t motion) {
  const uint8_t n = static_cast<uint8_t>((wire_used(motion, 0U) ? 1U : 0U) + (wire_used(motion, 1U) ? 1U : 0U));
  return static_cast<float>(n) * 0.5f;
}
}  // namespace

const char* BoardConfig::validate() const {
  if (tentacles > kTentacles) return "tentacles must be 0..3";
  if (!protocell && tentacles == 0U) return "a board needs at least one node";
  if (!in_range(protocell_period_s, 0.01f, 10.0f)) return "protocell_period_s must be in [0.01, 10]";
  if (!in_range(tentacle_period_s, 1.0f, 120.0f)) return "tentacle_period_s must be in [1, 120]";
  if (!in_range(sample_period_s, 0.01f, 1.0f) || sample_period_s > tentacle_period_s)
    return "sample_period_s must be in [0.01, 1] and below tentacle_period_s";
  if (!in_range(sma_activation_s, 0.1f, 10.0f) || sma_activation_s >= tentacle_period_s)
    return "sma_activation_s must be in [0.1, 10] and shorter than tentacle_period_s";
  if (!in_range(protocell_candidate_span, 0.0f, 100.0f)) return "protocell_candidate_span must be in [0, 100]";
  if (protocell_inputs < 1U || protocell_inputs > ProtocellNode::kMaxInputs)
    return "protocell_inputs must be 1, 2 or 3";
  if (!in_range(neighbour_timeout_s, 0.01f, 60.0f)) return "neighbour_timeout_s must be in [0.01, 60]";
  if (!in_range(activity_timeout_s, 0.1f, 60.0f)) return "activity_timeout_s must be in [0.1, 60]";
  if (neighbour_count > kMaxNeighbours) return "too many neighbours";
  for (uint8_t i = 0U; i < neighbour_count && i < kMaxNeighbours; ++i) {
    if (neighbours[i] == board_id || neighbours[i] == kNoNeighbour) return "bad neighbour id";
  }
  if (const char* unsafe = safety.validate()) return unsafe;
  if (cbla::validate(protocell_params) != cbla::ParamError::kOk) return "protocell params invalid";
  if (cbla::validate(tentacle_params) != cbla::ParamError::kOk) return "tentacle params invalid";
  return nullptr;
}

bool Board::init(Hal* hal, BoardSink* sink, const BoardConfig& config, const char** why) {
  ready_ = false;
  const char* reason = (hal == nullptr) ? "no hal" : config.validate();
  if (reason != nullptr) {
    if (why != nullptr) *why = reason;
    return false;
  }
  hal_ = hal;
  sink_ = sink;
  cfg_ = config;
  for (uint8_t n = 0U; n < kNodesPerBoard; ++n) {
    restart_[n] = false;
    if (!has_node(n)) continue;
    if (!init_engine(n, n == 0U ? cfg_.protocell_params : cfg_.tentacle_params, why)) return false;
  }
  protocell_node_.set_candidate_span(cfg_.protocell_candidate_span);
  protocell_node_.set_duty_limit(cfg_.safety.led_duty_cap_pct);
  protocell_period_us_ = to_us(cfg_.protocell_period_s);
  tentacle_period_us_ = to_us(cfg_.tentacle_period_s);
  sample_period_us_ = to_us(cfg_.sample_period_s);
  sma_limits_ = SmaLimitsUs::from(cfg_.safety);
  sma_activation_us_ = to_us(cfg_.sma_activation_s);
  const uint64_t now = hal_->now_us();
  next_protocell_us_ = now;
  next_tentacle_us_ = now;
  next_sample_us_ = now;
  protocell_started_ = tentacle_started_ = false;
  round_next_ = kNoRound;
  period_start_us_ = period_end_us_ = now;
  // Every boot starts new SMA guards: nothing of the previous run's wire
  // history is known, so each wire waits a full cool-down (safety.h).
  for (auto& tentacle_guards : guards_) {
    for (SmaGuard& g : tentacle_guards) g = SmaGuard{};
  }
  for (RemoteIr& r : remote_) r = RemoteIr{};
  for (RemoteActivity& r : remote_activity_) r = RemoteActivity{};
  led_sum_ = 0.0f;
  ready_ = true;
  return true;
}

bool Board::init_engine(uint8_t n, const cbla::EngineParams& params, const char** why) {
  // The neighbours' IR is an input only where there are neighbours: a lone
  // board would otherwise feed its own IR in twice, and the IR would count
  // double in every error and every cut (the paper's inputs are [light, IR]
  // and [accel x, y, z, IR]). Likewise the neighbours' activity only where
  // there are neighbours, the cluster's only where a Tentacle has another
  // node beside it.
  const bool has_neighbours = cfg_.neighbour_count > 0U;
  const bool has_other_nodes = cfg_.protocell || cfg_.tentacles >= 2U;
  cbla::EngineOptions opt;
  opt.policy = cfg_.policy;
  // Independent, reproducible stream per board and node.
  opt.seed = cfg_.seed * 1000003ULL + static_cast<uint64_t>(cfg_.board_id) * 16ULL + n;
  opt.split_budget = n == 0U ? kProtocellSplitBudget : kTentacleSplitBudget;
  bool ok = false;
  const char* ewhy = nullptr;
  if (n == 0U) {
    protocell_node_.set_inputs(has_neighbours || cfg_.protocell_inputs < 3U ? cfg_.protocell_inputs : 2U,
                               params.virtual_inputs && has_neighbours);
    ok = engines_[0].init(
        protocell_node_.spec(), params,
        protocell_mem_.memory(protocell_scratch_.indices, protocell_scratch_.kCapacity, protocell_node_.spec().n_s),
        opt, &ewhy);
  } else if (n < kNodesPerBoard) {
    TentacleNode& node = tentacle_nodes_[n - 1U];
    node.set_inputs(has_neighbours ? 5U : 4U, params.virtual_inputs && has_other_nodes);
    cbla::SplitScratch<TentacleMem::kScratchEntries>& scratch = tentacle_scratch_[n - 1U];
    ok =
        engines_[n].init(node.spec(), params,
                         tentacle_mem_[n - 1U].memory(scratch.indices, scratch.kCapacity, node.spec().n_s), opt, &ewhy);
  }
  if (!ok && why != nullptr) *why = ewhy != nullptr ? ewhy : "engine init failed";
  return ok;
}

bool Board::shares_activity() const {
  for (uint8_t n = 0U; n < kNodesPerBoard; ++n) {
    if (ready_ && has_node(n) && engines_[n].params().virtual_inputs) return true;
  }
  return false;
}

bool Board::has_node(uint8_t node) const {
  if (node == 0U) return cfg_.protocell;
  return node < kNodesPerBoard && node <= cfg_.tentacles;
}

const cbla::Engine* Board::engine(uint8_t node) const { return (ready_ && has_node(node)) ? &engines_[node] : nullptr; }

bool Board::sma_on(uint8_t tentacle, uint8_t wire) const {
  if (tentacle >= kTentacles || wire >= kWiresPerTentacle) return false;
  return guards_[tentacle][wire].on();
}

void Board::on_remote_ir(uint8_t source, uint16_t value, uint64_t rx_us) {
  for (uint8_t i = 0U; i < cfg_.neighbour_count && i < kMaxNeighbours; ++i) {
    if (cfg_.neighbours[i] == source) {
      remote_[i].source = source;
      remote_[i].value = value > 4095U ? 4095U : value;
      remote_[i].rx_us = rx_us;
      remote_[i].valid = true;
      return;
    }
  }
  ++counters_.remote_ir_ignored;
}

float Board::neighbours_ir(uint64_t now_us, float own_ir, bool* stale) const {
  *stale = false;
  if (cfg_.neighbour_count == 0U) return own_ir;  // a lone board: its own IR stands in
  const uint64_t timeout = to_us(cfg_.neighbour_timeout_s);
  float sum = 0.0f;
  uint8_t n = 0U;
  for (uint8_t i = 0U; i < cfg_.neighbour_count && i < kMaxNeighbours; ++i) {
    const RemoteIr& r = remote_[i];
    if (r.valid && now_us >= r.rx_us && now_us - r.rx_us <= timeout) {
      sum += static_cast<float>(r.value);
      ++n;
    }
  }
  if (n == 0U) {
    *stale = true;  // never freeze an old value silently
    return own_ir;
  }
  return sum / static_cast<float>(n);
}

void Board::on_remote_activity(uint8_t source, uint8_t value, uint64_t rx_us) {
  for (uint8_t i = 0U; i < cfg_.neighbour_count && i < kMaxNeighbours; ++i) {
    if (cfg_.neighbours[i] == source) {
      remote_activity_[i].value = value;
      remote_activity_[i].rx_ms = static_cast<uint32_t>(rx_us / 1000U);
      remote_activity_[i].valid = true;
      return;
    }
  }
  ++counters_.remote_activity_ignored;
}

uint8_t Board::activity() const {
  float sum = 0.0f;
  uint8_t n = 0U;
  if (cfg_.protocell) {
    sum += led_applied_ / protocell_node_.spec().m[0].hi;
    ++n;
  }
  for (uint8_t k = 0U; k < cfg_.tentacles && k < kTentacles; ++k) {
    sum += wires_driven(motion_[k]);
    ++n;
  }
  if (n == 0U) return 0U;
  const float v = sum / static_cast<float>(n) * static_cast<float>(kActivityMax) + 0.5f;
  if (!(v > 0.0f)) return 0U;
  return v >= static_cast<float>(kActivityMax) ? kActivityMax : static_cast<uint8_t>(v);
}

float Board::neighbours_activity(uint64_t now_us, bool* stale) const {
  *stale = false;
  const uint32_t timeout_ms = static_cast<uint32_t>(to_us(cfg_.activity_timeout_s) / 1000U);
  const uint32_t now_ms = static_cast<uint32_t>(now_us / 1000U);
  float sum = 0.0f;
  uint8_t n = 0U;
  for (uint8_t i = 0U; i < cfg_.neighbour_count && i < kMaxNeighbours; ++i) {
    const RemoteActivity& r = remote_activity_[i];
    if (r.valid && now_ms - r.rx_ms <= timeout_ms) {
      sum += static_cast<float>(r.value);
      ++n;
    }
  }
  if (n == 0U) {
    *stale = true;  // as the IR: the board's own stands in, never an old value
    return static_cast<float>(activity());
  }
  return sum / static_cast<float>(n);
}

float Board::cluster_activity(uint8_t tentacle) const {
  float sum = 0.0f;
  uint8_t n = 0U;
  if (cfg_.protocell) {
    const float led_hi = protocell_node_.spec().m[0].hi;
    sum += ir_n_ > 0U ? led_sum_ / static_cast<float>(ir_n_) : led_applied_ / led_hi;
    ++n;
  }
  for (uint8_t j = 0U; j < cfg_.tentacles && j < kTentacles; ++j) {
    if (j == tentacle) continue;
    sum += wires_driven(motion_[j]);
    ++n;
  }
  return n == 0U ? 0.0f : sum / static_cast<float>(n);
}

void Board::emit(uint8_t node, NodeKind kind, uint64_t t, uint64_t t_select, const cbla::StepRecord& rec, bool stale,
                 float applied) {
  if (sink_ == nullptr) return;
  StepEvent ev;
  ev.node = node;
  ev.kind = kind;
  ev.t_us = t;
  ev.t_select_us = t_select;
  ev.record = &rec;
  ev.neighbours_stale = stale;
  ev.applied_m = applied;
  sink_->on_step(ev);
}

void Board::protocell_boundary(uint64_t now) {
  const uint16_t ir = hal_->read_ir();
  if (sink_ != nullptr) sink_->on_ir_sample(ir, now);
  const float light = static_cast<float>(hal_->read_ambient_light());
  bool stale = false;
  const float irn = neighbours_ir(now, static_cast<float>(ir), &stale);
  if (stale) ++counters_.stale_neighbour_samples;
  protocell_node_.set_state(light, static_cast<float>(ir), irn);
  if (protocell_node_.has_neighbours_activity()) {
    // A stale entry is dropped, so a silent neighbour's old value can never
    // look fresh again when the 32-bit ms clock wraps (49.7 days).
    const uint32_t timeout_ms = static_cast<uint32_t>(to_us(cfg_.activity_timeout_s) / 1000U);
    const uint32_t now_ms = static_cast<uint32_t>(now / 1000U);
    for (RemoteActivity& r : remote_activity_) {
      if (r.valid && now_ms - r.rx_ms > timeout_ms) r.valid = false;
    }
    bool activity_stale = false;
    const float a = neighbours_activity(now, &activity_stale);
    if (activity_stale) ++counters_.stale_activity_samples;
    protocell_node_.set_neighbours_activity(a / static_cast<float>(kActivityMax) * kVirtualInputFullScale);
  }
  float s[ProtocellNode::kMaxAllInputs];
  protocell_node_.report(s);
  cbla::Engine& e = engines_[0];
  if (!protocell_started_ || restart_[0]) {
    e.start(s);
    protocell_started_ = true;
    restart_[0] = false;
  } else {
    cbla::StepRecord rec;
    // The engine learns from the duty the LED really had (after the limit).
    if (e.learn(s, &rec, &led_applied_)) {
      emit(0U, NodeKind::kProtocell, now, protocell_select_us_, rec, protocell_stale_ || stale, led_applied_);
    } else {
      ++counters_.engine_errors;
    }
  }
  protocell_stale_ = stale;
  float cand[ProtocellNode::kCandidates];
  select_and_actuate(e, protocell_node_, s, cand, ProtocellNode::kCandidates);
  protocell_select_us_ = now;
  led_applied_ = limit_led(protocell_node_.requested(), cfg_.safety, &safety_counters_);
  hal_->set_led_duty(led_applied_);
}

void Board::select_and_actuate(cbla::Engine& e, cbla::Node& node, const float* s, float* cand, uint16_t cap) {
  const uint16_t n = node.possible_actions(s, cand, cap);
  float idle[1];
  node.idle_action(idle);
  float m[1] = {0.0f};
  if (!e.select(cand, n, idle, m)) {
    ++counters_.engine_errors;
    m[0] = idle[0];
  }
  node.actuate(m);
}

void Board::tentacle_sample(uint64_t now) {
  const uint16_t ir = hal_->read_ir();
  bool stale = false;
  const float irn = neighbours_ir(now, static_cast<float>(ir), &stale);
  if (stale) {
    ++counters_.stale_neighbour_samples;
    period_stale_ = true;
  }
  ir_sum_ += static_cast<float>(ir);
  irn_sum_ += irn;
  led_sum_ += led_applied_ / protocell_node_.spec().m[0].hi;
  ++ir_n_;
  for (uint8_t k = 0U; k < cfg_.tentacles && k < kTentacles; ++k) {
    AccelCounts a;
    if (hal_->read_accel(k, &a)) {
      acc_sum_[k][0] += static_cast<float>(a.x);
      acc_sum_[k][1] += static_cast<float>(a.y);
      acc_sum_[k][2] += static_cast<float>(a.z);
      ++acc_n_[k];
    } else {
      ++counters_.accel_failures;
    }
  }
}

void Board::tentacle_boundary(uint64_t now) {
  // Means over the period that just ended (one instant sample at start-up),
  // held by each node until its engine steps (tentacle_step).
  if (ir_n_ == 0U) tentacle_sample(now);
  const float ir_mean = ir_sum_ / static_cast<float>(ir_n_);
  const float irn_mean = irn_sum_ / static_cast<float>(ir_n_);
  // Before any Tentacle chooses its next motion: the period that ended.
  float cluster[kTentacles] = {};
  for (uint8_t k = 0U; k < cfg_.tentacles && k < kTentacles; ++k) cluster[k] = cluster_activity(k);
  for (uint8_t k = 0U; k < cfg_.tentacles && k < kTentacles; ++k) {
    TentacleNode& node = tentacle_nodes_[k];
    node.set_cluster_activity(cluster[k] * kVirtualInputFullScale);
    float s5[5] = {0.0f, 0.0f, 256.0f, ir_mean, irn_mean};
    if (acc_n_[k] > 0U) {
      for (uint8_t j = 0U; j < 3U; ++j) s5[j] = acc_sum_[k][j] / static_cast<float>(acc_n_[k]);
    }
    node.set_state(s5);
  }
  round_stale_ = period_stale_;
  round_next_ = 0U;
  period_start_us_ = period_end_us_;
  period_end_us_ = now;
  for (uint8_t k = 0U; k < kTentacles; ++k) {
    acc_sum_[k][0] = acc_sum_[k][1] = acc_sum_[k][2] = 0.0f;
    acc_n_[k] = 0U;
  }
  ir_sum_ = irn_sum_ = led_sum_ = 0.0f;
  ir_n_ = 0U;
  period_stale_ = false;
}

void Board::tentacle_step(uint64_t now) {
  const uint8_t k = round_next_;
  if (k >= cfg_.tentacles || k >= kTentacles) {
    round_next_ = kNoRound;
    return;
  }
  TentacleNode& node = tentacle_nodes_[k];
  cbla::Engine& e = engines_[k + 1U];
  float s[TentacleNode::kMaxAllInputs];
  node.report(s);
  if (!tentacle_started_ || restart_[k + 1U]) {
    e.start(s);
    restart_[k + 1U] = false;
  } else {
    cbla::StepRecord rec;
    if (e.learn(s, &rec)) {
      // Reported over its period (S(t+1) was taken at its end), as if
      // stepped at the boundary.
      emit(static_cast<uint8_t>(k + 1U), NodeKind::kTentacle, period_end_us_, period_start_us_, rec, round_stale_,
           static_cast<float>(node.motion()));
    } else {
      ++counters_.engine_errors;
    }
  }
  float cand[4];
  select_and_actuate(e, node, s, cand, 4U);
  motion_[k] = node.motion();
  ++round_next_;
  if (round_next_ >= cfg_.tentacles) {
    // The round is complete: every Tentacle's new motion starts now, together.
    round_next_ = kNoRound;
    tentacle_started_ = true;
    motion_start_us_ = now;
  }
}

void Board::drive_smas(uint64_t now) {
  const uint64_t activation = sma_activation_us_;
  // No wire is driven while a round is replacing the motions (a window that
  // reaches the next boundary ends there).
  const bool in_window = tentacle_started_ && round_next_ == kNoRound && now - motion_start_us_ < activation;
  for (uint8_t k = 0U; k < cfg_.tentacles && k < kTentacles; ++k) {
    for (uint8_t w = 0U; w < kWiresPerTentacle; ++w) {
      const bool want = in_window && wire_used(motion_[k], w);
      const bool was = guards_[k][w].on();
      const bool on = guards_[k][w].update(want, now, sma_limits_, &safety_counters_);
      if (on != was) hal_->set_sma(k, w, on);
    }
  }
}

void Board::tick() {
  if (!ready_) return;
  const uint64_t now = hal_->now_us();
  bool protocell_stepped = false;
  if (cfg_.protocell && now >= next_protocell_us_) {
    if (now - next_protocell_us_ >= protocell_period_us_) ++counters_.step_overruns;
    protocell_boundary(now);
    protocell_stepped = true;
    // Keep the grid (no drift); skip missed periods rather than bunching them.
    do {
      next_protocell_us_ += protocell_period_us_;
    } while (next_protocell_us_ <= now);
  }
  if (cfg_.tentacles > 0U) {
    if (now >= next_tentacle_us_) {
      if (now - next_tentacle_us_ >= tentacle_period_us_) ++counters_.step_overruns;
      while (round_next_ != kNoRound) tentacle_step(now);  // a round the ticks did not finish
      tentacle_boundary(now);
      do {
        next_tentacle_us_ += tentacle_period_us_;
      } while (next_tentacle_us_ <= now);
      next_sample_us_ = now + sample_period_us_;
    } else if (now >= next_sample_us_) {
      tentacle_sample(now);
      do {
        next_sample_us_ += sample_period_us_;
      } while (next_sample_us_ <= now);
    }
    // The Tentacles step one per tick, in ticks that do not step the
    // Protocell (unless the round has waited a whole Protocell period), so
    // no tick carries more than one engine step: a few ticks' offset (30 ms
    // at 10 ms ticks) on a 12.5 s period. The sensor means are the period's
    // as it ended; the motions start together when the round is complete.
    const uint64_t round_start = next_tentacle_us_ - tentacle_period_us_;
    if (round_next_ != kNoRound && (!protocell_stepped || now - round_start >= protocell_period_us_)) {
      tentacle_step(now);
    }
    drive_smas(now);
  }
  // One slice of every pending region split (its outcome is reported with
  // the engine's next step).
  for (uint8_t n = 0U; n < kNodesPerBoard; ++n) {
    if (has_node(n)) (void)engines_[n].work();
  }
}

ConfigResult Board::set_param(uint8_t node, cbla::ParamId id, float value) {
  if (!ready_ || !has_node(node)) {
    ++counters_.config_rejected;
    return {ConfigStatus::kNoSuchNode, cbla::ParamError::kOk};
  }
  cbla::EngineParams p = engines_[node].params();
  bool known = false;
  const cbla::ParamError err = cbla::param_set(p, id, value, &known);
  if (!known) {
    ++counters_.config_rejected;
    return {ConfigStatus::kUnknownParam, cbla::ParamError::kOk};
  }
  if (err != cbla::ParamError::kOk) {
    ++counters_.config_rejected;
    return {ConfigStatus::kRejected, err};
  }
  return set_params(node, p);
}

ConfigResult Board::set_params(uint8_t node, const cbla::EngineParams& params) {
  if (!ready_ || !has_node(node)) {
    ++counters_.config_rejected;
    return {ConfigStatus::kNoSuchNode, cbla::ParamError::kOk};
  }
  const bool inputs_change = params.virtual_inputs != engines_[node].params().virtual_inputs;
  const cbla::ParamError applied = engines_[node].check(params);  // validates + ring capacity
  if (applied != cbla::ParamError::kOk) {
    ++counters_.config_rejected;
    return {ConfigStatus::kRejected, applied};
  }
  if (inputs_change) {
    // Other inputs are another sensory space: the node learns it afresh (its
    // engine is re-initialised in its own memory; nothing is allocated).
    if (!init_engine(node, params, nullptr)) {
      ++counters_.config_rejected;
      (void)init_engine(node, engines_[node].params(), nullptr);  // back to what it ran
      return {ConfigStatus::kRejected, cbla::ParamError::kVirtualInputs};
    }
    restart_[node] = true;
  } else if (engines_[node].set_params(params) != cbla::ParamError::kOk) {
    ++counters_.config_rejected;  // check() passed, so this is not expected
    return {ConfigStatus::kRejected, cbla::ParamError::kOk};
  }
  if (node == 0U)
    cfg_.protocell_params = params;
  else
    cfg_.tentacle_params = params;  // the board config keeps the last tentacle setting
  ++config_version_;
  return {ConfigStatus::kOk, cbla::ParamError::kOk};
}

bool Board::get_param(uint8_t node, cbla::ParamId id, float* value) const {
  if (!ready_ || !has_node(node) || value == nullptr) return false;
  return cbla::param_get(engines_[node].params(), id, value);
}

bool Board::set_safety(const SafetyLimits& limits) {
  if (limits.validate() != nullptr) {
    ++counters_.config_rejected;
    return false;
  }
  cfg_.safety = limits;
  sma_limits_ = SmaLimitsUs::from(limits);
  protocell_node_.set_duty_limit(limits.led_duty_cap_pct);
  ++config_version_;
  return true;
}

}  // namespace board
