#include "link/board_link.h"

#include <cstring>

namespace boardlink {

namespace {

constexpr uint8_t kOk = static_cast<uint8_t>(cbla_ReasonCode_REASON_OK);
constexpr uint8_t kUnknownNode = static_cast<uint8_t>(cbla_ReasonCode_REASON_UNKNOWN_NODE);
constexpr uint8_t kUnknownParam = static_cast<uint8_t>(cbla_ReasonCode_REASON_UNKNOWN_PARAM);
constexpr uint8_t kOutOfRange = static_cast<uint8_t>(cbla_ReasonCode_REASON_OUT_OF_RANGE);
constexpr uint8_t kBusy = static_cast<uint8_t>(cbla_ReasonCode_REASON_BUSY);
constexpr uint8_t kStorageError = static_cast<uint8_t>(cbla_ReasonCode_REASON_STORAGE_ERROR);
constexpr uint8_t kMalformed = static_cast<uint8_t>(cbla_ReasonCode_REASON_MALFORMED);
constexpr uint32_t kFaultConfigCorrupt = static_cast<uint32_t>(cbla_FaultCode_FAULT_CONFIG_CORRUPT);

constexpr pb_size_t kMaxValues = static_cast<pb_size_t>(sizeof(cbla_ConfigSet{}.values) / sizeof(cbla_ParamValue));
static_assert(kMaxValues == cbla::kParamCount, "a ConfigSet can carry every parameter once");
static_assert(sizeof(cbla_StepTelemetry{}.s) / sizeof(float) >= cbla::kMaxSensors, "telemetry S bound");
static_assert(sizeof(cbla_StepTelemetry{}.m) / sizeof(float) >= cbla::kMaxMotors, "telemetry M bound");
static_assert(sizeof(cbla_TreeRegion{}.coefficients) / sizeof(float) >= cbla::kMaxSensors * (cbla::kMaxInputs + 1U),
              "a leaf model fits one TreeRegion");
static_assert(sizeof(cbla_Heartbeat{}.engine_mode) / sizeof(cbla_Heartbeat{}.engine_mode[0]) >= kNodes, "modes");

bool param_id_ok(uint32_t id) { return id >= 1U && id <= cbla::kParamCount; }

// Equal as far as the bus can see: every parameter in the table reads the same.
bool same_params(const cbla::EngineParams& a, const cbla::EngineParams& b) {
  const cbla::ParamInfo* table = cbla::param_table();
  for (uint8_t i = 0U; i < cbla::kParamCount; ++i) {
    float va = 0.0f, vb = 0.0f;
    const bool ha = cbla::param_get(a, table[i].id, &va), hb = cbla::param_get(b, table[i].id, &vb);
    if (ha != hb || (ha && va != vb)) return false;
  }
  return true;
}

// Which parameter a whole-struct error points at (for ConfigReply.param).
cbla::ParamId param_of(cbla::ParamError e) {
  switch (e) {
    case cbla::ParamError::kSplitThreshold: return cbla::ParamId::kSplitThreshold;
    case cbla::ParamError::kSplitThresholdGrowth: return cbla::ParamId::kSplitThresholdGrowth;
    case cbla::ParamError::kSplitErrorThreshold: return cbla::ParamId::kSplitErrorThreshold;
    case cbla::ParamError::kSplitQualityThreshold: return cbla::ParamId::kSplitQualityThreshold;
    case cbla::ParamError::kSplitLockSteps: return cbla::ParamId::kSplitLockSteps;
    case cbla::ParamError::kKgaWindow: return cbla::ParamId::kKgaWindow;
    case cbla::ParamError::kKgaDelay: return cbla::ParamId::kKgaDelay;
    case cbla::ParamError::kValueSmoothing: return cbla::ParamId::kValueSmoothing;
    case cbla::ParamError::kEpsilonRange: return cbla::ParamId::kEpsilonMax;
    case cbla::ParamError::kEpsilonValueRange: return cbla::ParamId::kEpsilonValueLow;
    case cbla::ParamError::kIdleWindow: return cbla::ParamId::kIdleWindow;
    case cbla::ParamError::kIdleThresholds: return cbla::ParamId::kIdleEnterThreshold;
    case cbla::ParamError::kIdleMinActive: return cbla::ParamId::kIdleMinActiveSteps;
    case cbla::ParamError::kIdleActionProbability: return cbla::ParamId::kIdleActionProbability;
    case cbla::ParamError::kRidge: return cbla::ParamId::kRidge;
    case cbla::ParamError::kOk:
    case cbla::ParamError::kNotFinite: break;
  }
  return static_cast<cbla::ParamId>(0U);
}

void copy_text(char* dst, size_t cap, const char* src) {
  if (cap == 0U) return;
  size_t i = 0U;
  // ASCII only: a cut multi-byte character would break the UTF-8 check.
  for (; src != nullptr && src[i] != '\0' && i + 1U < cap; ++i) {
    const char c = src[i];
    dst[i] = (static_cast<unsigned char>(c) < 0x80U) ? c : '?';
  }
  dst[i] = '\0';
}

}  // namespace

bool BoardLink::init(const LinkConfig& config, ConfigStore* store, board::BoardSink* forward) {
  ready_ = false;
  if (config.node_id < bus::kMinNodeId || config.node_id > bus::kMaxNodeId || config.heartbeat_period_us == 0U) {
    return false;
  }
  cfg_ = config;
  store_ = store;
  forward_ = forward;
  board_ = nullptr;
  counters_ = LinkCounters{};
  fault_flags_ = 0U;
  max_step_us_ = 0U;
  can_tec_ = 0U;
  can_rec_ = 0U;
  ir_seq_ = 0U;
  dump_ = Dump{};
  for (uint8_t n = 0U; n < kNodes; ++n) decimation_[n] = cfg_.decimation[n];
  if (!tx_.init(tx_frames_, kTxCapacity) || !sender_.init(&tx_, cfg_.node_id)) return false;
  bus::RxConfig rc;
  rc.local_node_id = cfg_.node_id;
  rc.timeout_ms = cfg_.transfer_timeout_ms;
  if (!rx_.init(rx_slots_, kRxSlots, rc)) return false;
  ready_ = true;
  return true;
}

LoadResult BoardLink::attach(board::Board* b, uint64_t now_us) {
  board_ = b;
  boot_us_ = now_us;
  next_heartbeat_us_ = now_us;  // first heartbeat at once: announces the (re)start
  if (store_ == nullptr) return LoadResult::kNoStore;
  uint8_t buf[kBlobSize];
  size_t len = 0U;
  const bool got = store_->load(buf, sizeof(buf), &len);
  StoredLinkConfig stored;
  // Something stored but unreadable (len 0) is corrupt, never "nothing stored".
  const BlobError e = !got ? BlobError::kMissing : (len == 0U ? BlobError::kCorrupt : decode_blob(buf, len, &stored));
  if (e == BlobError::kMissing) {  // first boot (or an erased chip): not a fault
    if (cfg_.write_defaults_on_missing) (void)persist();  // first boot: the next load is kOk
    return LoadResult::kMissing;
  }
  if (e == BlobError::kCorrupt) {
    ++counters_.store_faults;
    (void)raise_fault(bus::kWholeBoard, kFaultConfigCorrupt, 0U);
    return LoadResult::kCorrupt;  // the stored bytes stay until a set overwrites them (post-mortem)
  }
  LoadResult res = LoadResult::kOk;
  for (uint8_t n = 0U; n < kNodes; ++n) {
    decimation_[n] = stored.decimation[n];
    if (!stored.present[n] || board_ == nullptr || !board_->has_node(n)) continue;
    // Validated when decoded, but this engine may have smaller KGA rings.
    if (board_->set_params(n, stored.params[n]) != cbla::ParamError::kOk) {
      ++counters_.store_faults;
      (void)raise_fault(n, kFaultConfigCorrupt, 1U);
      res = LoadResult::kRefused;
    }
  }
  return res;
}

bool BoardLink::node_exists(uint32_t node) const {
  return board_ != nullptr && node < kNodes && board_->has_node(static_cast<uint8_t>(node));
}

// ------------------------------------------------------------------ receive

void BoardLink::on_frame(const bus::CanFrame& frame, uint64_t now_us) {
  if (!ready_) return;
  ++counters_.rx_frames;
  bus::CanId id;
  if (bus::parse_id(frame.id, &id) == bus::IdError::kOk) {
    if (id.source == cfg_.node_id) {
      ++counters_.own_echoes;  // our own frame (self-reception) or a board sharing our id
      return;
    }
    // Acceptance filter, as a CAN controller's: a board consumes IrShares and
    // requests only, so other boards' telemetry never occupies a slot.
    switch (id.kind) {
      case bus::Kind::kIrShare:
      case bus::Kind::kConfigSet:
      case bus::Kind::kConfigGet:
      case bus::Kind::kTelemetryRate:
      case bus::Kind::kTreeRequest:
        break;
      default:
        ++counters_.rx_filtered;
        return;
    }
  }  // a bad identifier goes on to the reassembler, which counts it as malformed
  bus::RxTransfer t;
  if (rx_.push(frame, static_cast<uint32_t>(now_us / 1000U), &t)) handle(t, now_us);
}

void BoardLink::handle(const bus::RxTransfer& t, uint64_t now_us) {
  bus::Message msg;
  const uint8_t from = t.id.source;
  if (!bus::decode_transfer(t, &msg, &rx_.counters())) {
    if (t.id.kind != bus::Kind::kIrShare) reply(from, 0U, kMalformed, 0U, "undecodable request");
    return;
  }
  switch (msg.kind) {
    case bus::Kind::kIrShare:
      if (board_ != nullptr) {
        ++counters_.remote_ir;
        board_->on_remote_ir(from, msg.ir_share.value, now_us);
      }
      break;
    case bus::Kind::kConfigGet: config_get(from, msg.config_get.node); break;
    case bus::Kind::kConfigSet: config_set(from, msg.config_set); break;
    case bus::Kind::kTelemetryRate: telemetry_rate(from, msg.telemetry_rate); break;
    case bus::Kind::kTreeRequest: tree_request(from, msg.tree_request.node); break;
    default: break;
  }
}

void BoardLink::reply(uint8_t to, uint32_t node, uint8_t reason, uint8_t param, const char* text) {
  ++counters_.requests;
  cbla_ConfigReply r = cbla_ConfigReply_init_zero;
  r.node = static_cast<uint8_t>(node);
  r.accepted = reason == kOk;
  r.reason = reason;
  r.param = param;
  copy_text(r.reason_text, sizeof(r.reason_text), text);
  r.config_version = board_ != nullptr ? board_->config_version() : 0U;
  if (node_exists(node)) {
    const cbla::ParamInfo* table = cbla::param_table();
    for (uint8_t i = 0U; i < cbla::kParamCount && r.values_count < kMaxValues; ++i) {
      float v = 0.0f;
      if (board_->get_param(static_cast<uint8_t>(node), table[i].id, &v)) {
        r.values[r.values_count].id = static_cast<uint8_t>(table[i].id);
        r.values[r.values_count].value = v;
        ++r.values_count;
      }
    }
    r.telemetry_decimation = decimation_[node];
  }
  if (!bus::send(sender_, to, r)) ++counters_.replies_lost;
}

void BoardLink::config_get(uint8_t from, uint32_t node) {
  if (!node_exists(node)) {
    reply(from, node, kUnknownNode, 0U, "no such node");
    return;
  }
  reply(from, node, kOk, 0U, "");
}

// All or nothing: every value goes into a copy; only a copy that validates
// as a whole (and fits the engine's memory) replaces the node's params.
void BoardLink::config_set(uint8_t from, const cbla_ConfigSet& m) {
  if (!node_exists(m.node)) {
    ++counters_.config_rejected;
    reply(from, m.node, kUnknownNode, 0U, "no such node");
    return;
  }
  const pb_size_t n = m.values_count < kMaxValues ? m.values_count : kMaxValues;
  for (pb_size_t i = 0U; i < n; ++i) {
    if (!param_id_ok(m.values[i].id)) {
      ++counters_.config_rejected;
      reply(from, m.node, kUnknownParam, m.values[i].id, "unknown parameter");
      return;
    }
  }
  const cbla::Engine* e = board_->engine(m.node);
  if (e == nullptr) {
    reply(from, m.node, kUnknownNode, 0U, "no such node");
    return;
  }
  const cbla::EngineParams before = e->params();
  cbla::EngineParams trial = before;
  // Write every value first and validate the result once: a set whose values
  // are only consistent together (epsilon_min above the old max...) is fine.
  for (pb_size_t i = 0U; i < n; ++i) {
    bool known = false;
    const cbla::ParamError err =
        cbla::param_write(trial, static_cast<cbla::ParamId>(m.values[i].id), m.values[i].value, &known);
    if (err != cbla::ParamError::kOk) {
      ++counters_.config_rejected;
      reply(from, m.node, kOutOfRange, m.values[i].id, cbla::describe(err));
      return;
    }
  }
  const cbla::ParamError fit = e->check(trial);  // every range, and the KGA ring capacity
  if (fit != cbla::ParamError::kOk) {
    ++counters_.config_rejected;
    reply(from, m.node, kOutOfRange, static_cast<uint8_t>(param_of(fit)), cbla::describe(fit));
    return;
  }
  if (same_params(trial, before)) {
    // Nothing changes (an empty set, or the current values again): accepted,
    // but neither the engine nor the store is touched (EEPROM wear).
    ++counters_.config_accepted;
    ++counters_.config_unchanged;
    reply(from, m.node, kOk, 0U, "");
    return;
  }
  const cbla::ParamError applied = board_->set_params(m.node, trial);
  if (applied != cbla::ParamError::kOk) {
    ++counters_.config_rejected;
    reply(from, m.node, kOutOfRange, static_cast<uint8_t>(param_of(applied)), cbla::describe(applied));
    return;
  }
  if (!persist()) {
    // Not stored means not accepted: put the old values back, so what runs
    // is always what a restart would bring back.
    (void)board_->set_params(m.node, before);
    ++counters_.config_rejected;
    reply(from, m.node, kStorageError, 0U, "config store write failed");
    return;
  }
  ++counters_.config_accepted;
  reply(from, m.node, kOk, 0U, "");
}

void BoardLink::telemetry_rate(uint8_t from, const cbla_TelemetryRate& m) {
  const bool all = m.node == bus::kWholeBoard;
  if (!all && !node_exists(m.node)) {
    ++counters_.config_rejected;
    reply(from, m.node, kUnknownNode, 0U, "no such node");
    return;
  }
  uint16_t before[kNodes];
  bool changed = false;
  for (uint8_t n = 0U; n < kNodes; ++n) {
    before[n] = decimation_[n];
    if (all || m.node == n) decimation_[n] = m.decimation;
    changed = changed || decimation_[n] != before[n];
  }
  if (!changed) {
    ++counters_.config_accepted;
    ++counters_.config_unchanged;
    reply(from, all ? 0U : m.node, kOk, 0U, "");
    return;
  }
  if (!persist()) {
    for (uint8_t n = 0U; n < kNodes; ++n) decimation_[n] = before[n];
    ++counters_.config_rejected;
    reply(from, all ? 0U : m.node, kStorageError, 0U, "config store write failed");
    return;
  }
  ++counters_.config_accepted;
  reply(from, all ? 0U : m.node, kOk, 0U, "");
}

void BoardLink::tree_request(uint8_t from, uint32_t node) {
  if (!node_exists(node)) {
    reply(from, node, kUnknownNode, 0U, "no such node");
    return;
  }
  if (dump_.active) {
    reply(from, node, kBusy, 0U, "tree dump in progress");
    return;
  }
  const cbla::Engine* e = board_->engine(static_cast<uint8_t>(node));
  Dump d;
  if (e == nullptr || !plan_dump(*e, &d)) {
    reply(from, node, kBusy, 0U, "engine has no tree");
    return;
  }
  d.active = true;
  d.to = from;
  d.node = static_cast<uint8_t>(node);
  d.dump_id = next_dump_id_++;
  d.next = 0U;
  dump_ = d;
  ++counters_.requests;
  pump_dump();
}

bool BoardLink::plan_dump(const cbla::Engine& e, Dump* d) const {
  // Pre-order from the root with an explicit stack (no recursion): the
  // order is fixed now; region contents are read as each one is sent.
  uint8_t root = cbla::kNoRegion;
  for (uint8_t id = 0U; id < cbla::kMaxRegions; ++id) {
    cbla::RegionSnapshot s;
    if (e.snapshot(id, &s) && s.parent == cbla::kNoRegion) {
      root = id;
      break;
    }
  }
  if (root == cbla::kNoRegion) return false;
  d->count = 0U;
  uint8_t stack[cbla::kMaxRegions];
  uint8_t top = 0U;
  stack[top++] = root;
  while (top > 0U && d->count < cbla::kMaxRegions) {
    const uint8_t id = stack[--top];
    cbla::RegionSnapshot s;
    if (!e.snapshot(id, &s)) continue;
    d->order[d->count++] = id;
    if (!s.leaf) {
      // Right first so the left child comes out next.
      if (top < cbla::kMaxRegions && s.right < cbla::kMaxRegions) stack[top++] = s.right;
      if (top < cbla::kMaxRegions && s.left < cbla::kMaxRegions) stack[top++] = s.left;
    }
  }
  d->splits = e.tree().counters().splits;
  return true;
}

// Queues the next regions of the dump while the TX queue keeps its reserve
// free, so a 31-region dump (up to ~1100 frames) never crowds out IrShares,
// telemetry or replies.
void BoardLink::pump_dump() {
  while (dump_.active) {
    if (dump_.next >= dump_.count || board_ == nullptr) {
      dump_.active = false;
      return;
    }
    if (tx_.size() + bus::kMaxTransferFrames > kTxCapacity - kTreeReserve) return;
    const cbla::Engine* e = board_->engine(dump_.node);
    // A dump spans several engine steps. Values may move on between two
    // regions, but if the tree split meanwhile its shape no longer matches
    // the planned order: start over under a new dump id (the host keeps
    // only complete dumps, keyed by id).
    if (e != nullptr && e->tree().counters().splits != dump_.splits) {
      Dump again;
      again.active = plan_dump(*e, &again);
      again.to = dump_.to;
      again.node = dump_.node;
      again.dump_id = next_dump_id_++;
      dump_ = again;
      ++counters_.tree_restarts;
      continue;
    }
    cbla::RegionSnapshot s;
    if (e == nullptr || !e->snapshot(dump_.order[dump_.next], &s)) {
      dump_.active = false;  // cannot happen (regions are never freed); end the dump
      ++counters_.replies_lost;
      return;
    }
    cbla_TreeRegion m = cbla_TreeRegion_init_zero;
    m.dump_id = dump_.dump_id;
    m.node = dump_.node;
    m.region_index = dump_.next;
    m.region_count = dump_.count;
    m.region_id = s.id;
    m.parent = s.parent;
    m.exemplar_count = s.exemplars;
    m.mean_error = s.mean_error;
    m.action_value = s.action_value;
    m.tau1 = s.tau1;
    m.is_leaf = s.leaf;
    if (s.leaf) {
      m.left = cbla::kNoRegion;
      m.right = cbla::kNoRegion;
      // Engine weights are features x outputs (row = feature); the wire
      // wants |S| x (|SM| + 1), row = output.
      const uint16_t nf = s.n_features, no = s.n_outputs;
      if (static_cast<uint32_t>(nf) * no <= sizeof(m.coefficients) / sizeof(float) && nf <= cbla::kMaxFeatures &&
          no <= cbla::kMaxSensors) {
        for (uint16_t o = 0U; o < no; ++o) {
          for (uint16_t f = 0U; f < nf; ++f) m.coefficients[o * nf + f] = s.weights[f * no + o];
        }
        m.coefficients_count = static_cast<pb_size_t>(nf * no);
      }
    } else {
      m.left = s.left;
      m.right = s.right;
      m.split_dim = s.split_dim;
      m.split_value = s.split_value;
    }
    if (!bus::send(sender_, dump_.to, m)) {
      ++counters_.replies_lost;
      dump_.active = false;  // an invalid region would fail again: end the dump
      return;
    }
    ++counters_.tree_regions;
    ++dump_.next;
  }
}

bool BoardLink::persist() {
  if (store_ == nullptr) return true;  // nothing to keep it in: runtime-only config
  StoredLinkConfig c;
  for (uint8_t n = 0U; n < kNodes; ++n) {
    c.decimation[n] = decimation_[n];
    const cbla::Engine* e = board_ != nullptr ? board_->engine(n) : nullptr;
    c.present[n] = e != nullptr;
    if (e != nullptr) c.params[n] = e->params();
  }
  uint8_t buf[kBlobSize];
  size_t len = 0U;
  if (!encode_blob(c, buf, sizeof(buf), &len) || !store_->save(buf, len)) {
    ++counters_.store_faults;
    return false;
  }
  return true;
}

// ------------------------------------------------------------------ transmit


void BoardLink::on_step(const board::StepEvent& ev) {
  if (forward_ != nullptr) forward_->on_step(ev);
  if (!ready_ || ev.record == nullptr || ev.node >= kNodes) return;
  const uint16_t every = decimation_[ev.node];
  const cbla::StepRecord& r = *ev.record;
  if (every == 0U || r.step % every != 0U) return;
  cbla_StepTelemetry m = cbla_StepTelemetry_init_zero;
  m.node = ev.node;
  m.step = r.step;
  m.t_ms = static_cast<uint32_t>(ev.t_us / 1000U);
  const uint8_t ns = r.n_s <= cbla::kMaxSensors ? r.n_s : cbla::kMaxSensors;
  const uint8_t nm = r.n_m <= cbla::kMaxMotors ? r.n_m : cbla::kMaxMotors;
  m.s_count = ns;
  m.s_pred_count = ns;
  for (uint8_t i = 0U; i < ns; ++i) {
    m.s[i] = r.s_next[i];
    m.s_pred[i] = r.s_pred[i];
  }
  m.m_count = nm;
  for (uint8_t i = 0U; i < nm; ++i) m.m[i] = r.m[i];
  m.error = r.error;
  m.mean_error = r.mean_error;
  m.reward = r.reward;
  m.action_value = r.action_value;
  m.best_action_value = r.best_action_value;
  m.epsilon = r.epsilon;
  m.region = r.region;
  m.region_count = r.region_count;
  m.idle = r.idle;
  m.split = r.split == cbla::SplitOutcome::kSplit;
  if (bus::send(sender_, bus::kBroadcastId, m)) ++counters_.telemetry_sent;
  else ++counters_.telemetry_lost;
}

void BoardLink::on_ir_sample(uint16_t ir, uint64_t t_us) {
  if (forward_ != nullptr) forward_->on_ir_sample(ir, t_us);
  if (!ready_) return;
  cbla_IrShare m = cbla_IrShare_init_zero;
  m.value = ir <= bus::kIrMaxValue ? ir : bus::kIrMaxValue;
  m.seq = ir_seq_++;
  if (!bus::send(sender_, bus::kBroadcastId, m)) ++counters_.ir_lost;
}

void BoardLink::send_heartbeat(uint64_t now_us) {
  const bus::RxCounters& rx = rx_.counters();
  cbla_Heartbeat m = cbla_Heartbeat_init_zero;
  m.uptime_s = static_cast<uint32_t>((now_us - boot_us_) / 1000000U);
  m.engine_mode_count = kNodes;
  for (uint8_t n = 0U; n < kNodes; ++n) {
    const cbla::Engine* e = board_ != nullptr ? board_->engine(n) : nullptr;
    m.engine_mode[n] = static_cast<uint8_t>(e == nullptr ? cbla_EngineMode_ENGINE_ABSENT
                                                         : (e->idle() ? cbla_EngineMode_ENGINE_IDLE
                                                                      : cbla_EngineMode_ENGINE_ACTIVE));
  }
  m.step_overruns = board_ != nullptr ? board_->counters().step_overruns : 0U;
  m.rx_dropped = rx.dropped() + counters_.rx_rejected;
  m.crc_errors = rx.crc_errors;
  m.toggle_errors = rx.toggle_errors;
  m.timeouts = rx.timeouts;
  m.tx_overflow = tx_.counters().overflow;
  m.config_version = board_ != nullptr ? board_->config_version() : 0U;
  m.max_step_time_us = max_step_us_;
  m.fault_flags = fault_flags_;
  m.can_tx_error_count = can_tec_;
  m.can_rx_error_count = can_rec_;
  m.store_writes = store_ != nullptr ? store_->writes() : 0U;
  max_step_us_ = 0U;  // a maximum per heartbeat interval
  if (bus::send(sender_, bus::kBroadcastId, m)) ++counters_.heartbeats;
}

void BoardLink::poll(uint64_t now_us) {
  if (!ready_) return;
  rx_.expire(static_cast<uint32_t>(now_us / 1000U));
  if (board_ != nullptr && now_us >= next_heartbeat_us_) {
    send_heartbeat(now_us);
    next_heartbeat_us_ += cfg_.heartbeat_period_us;
    // After a stall, resume the 1 Hz rhythm instead of sending a burst.
    if (next_heartbeat_us_ <= now_us) next_heartbeat_us_ = now_us + cfg_.heartbeat_period_us;
  }
  pump_dump();
}

bool BoardLink::pop_frame(bus::CanFrame* out) {
  const bus::CanFrame* f = tx_.peek();
  if (f == nullptr) return false;
  if (out != nullptr) *out = *f;
  (void)tx_.pop();
  if (dump_.active) pump_dump();
  return true;
}

bool BoardLink::raise_fault(uint8_t node, uint32_t code, uint32_t detail) {
  if (code == 0U || code > static_cast<uint32_t>(_cbla_FaultCode_MAX) || code >= 32U) return false;
  fault_flags_ |= uint32_t{1} << code;
  cbla_FaultReport m = cbla_FaultReport_init_zero;
  m.node = node;
  m.code = static_cast<decltype(m.code)>(code);
  m.detail = detail;
  return bus::send(sender_, bus::kBroadcastId, m);
}

void BoardLink::clear_fault(uint32_t code) {
  if (code < 32U) fault_flags_ &= ~(uint32_t{1} << code);
}

}  // namespace boardlink
