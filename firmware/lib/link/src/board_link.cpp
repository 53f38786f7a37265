// BoardLink's frame path and lifecycle: init, attaching the board (loading
// the stored configuration), frame filtering and dispatch, polling, the TX
// queue, faults. The request handlers are in config_service.cpp and
// tree_dump.cpp, what the board publishes in telemetry.cpp.
#include "link/board_link.h"

#include <cstring>

#include "link_wire.h"

namespace boardlink {

bool BoardLink::init(const LinkConfig& config, ConfigStore* store, board::BoardSink* forward) {
  ready_ = false;
  if (config.node_id < bus::kMinNodeId || config.node_id > bus::kMaxNodeId || config.heartbeat_period_us == 0U ||
      config.activity_period_us == 0U) {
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
  for (IrSource& s : ir_sources_) s = IrSource{};
  driver_ = DriverCounters{};
  dump_ = Dump{};
  installation_ = Installation{};
  running_ = Installation{};
  installation_stored_ = false;
  confirm_token_ = 0U;
  std::memset(heard_, 0, sizeof(heard_));
  heard_window_start_us_ = 0U;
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
  next_activity_us_ = now_us;
  heard_window_start_us_ = now_us;
  // Until a host commissions the board, what it runs is what the next start uses.
  running_ = b != nullptr ? installation_of(b->config()) : Installation{};
  installation_ = running_;
  installation_stored_ = false;
  if (store_ == nullptr) return LoadResult::kNoStore;
  uint8_t buf[kBlobSize];
  size_t len = 0U;
  const bool got = store_->load(buf, sizeof(buf), &len);
  StoredLinkConfig stored;
  // Something stored but unreadable (len 0) is corrupt, never "nothing stored".
  const BlobError e = !got ? BlobError::kMissing : (len == 0U ? BlobError::kCorrupt : decode_blob(buf, len, &stored));
  if (e == BlobError::kMissing) {                         // first boot (or an erased chip): not a fault
    if (cfg_.write_defaults_on_missing) (void)persist();  // first boot: the next load is kOk
    return LoadResult::kMissing;
  }
  if (e == BlobError::kCorrupt) {
    ++counters_.store_faults;
    (void)raise_fault(bus::kWholeBoard, kFaultConfigCorrupt, 0U);
    return LoadResult::kCorrupt;  // the stored bytes stay until a set overwrites them (post-mortem)
  }
  if (stored.has_installation) {
    installation_ = stored.installation;
    installation_stored_ = true;
    std::memcpy(running_.name, installation_.name, sizeof(running_.name));  // a name needs no restart
  }
  LoadResult res = LoadResult::kOk;
  if (store_->newer_copy_damaged()) {  // not the configuration last saved: say so
    ++counters_.store_faults;
    (void)raise_fault(bus::kWholeBoard, kFaultConfigCorrupt, 2U);
    res = LoadResult::kOlder;
  }
  for (uint8_t n = 0U; n < kNodes; ++n) {
    decimation_[n] = stored.decimation[n];
    if (!stored.present[n] || board_ == nullptr || !board_->has_node(n)) continue;
    // Validated when decoded, but this engine may have smaller KGA rings.
    if (!board_->set_params(n, stored.params[n]).ok()) {
      ++counters_.store_faults;
      (void)raise_fault(n, kFaultConfigCorrupt, 1U);
      res = LoadResult::kRefused;
    }
  }
  return res;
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
    note_heard(id.source, now_us);  // ids in use, for InstallationSet
    // Acceptance filter, as a CAN controller's: a board consumes IrShares and
    // requests only, so other boards' telemetry never occupies a slot.
    switch (id.kind) {
      case bus::Kind::kIrShare:
      case bus::Kind::kActivityShare:
      case bus::Kind::kConfigSet:
      case bus::Kind::kConfigGet:
      case bus::Kind::kTelemetryRate:
      case bus::Kind::kTreeRequest:
      case bus::Kind::kInstallationGet:
      case bus::Kind::kInstallationSet: break;
      default: ++counters_.rx_filtered; return;
    }
  }  // a bad identifier goes on to the reassembler, which counts it as malformed
  bus::RxTransfer t;
  if (rx_.push(frame, static_cast<uint32_t>(now_us / 1000U), &t)) handle(t, now_us);
}

void BoardLink::handle(const bus::RxTransfer& t, uint64_t now_us) {
  bus::Message msg;
  const uint8_t from = t.id.source;
  if (!bus::decode_transfer(t, &msg, &rx_)) {
    if (t.id.kind == bus::Kind::kInstallationGet || t.id.kind == bus::Kind::kInstallationSet) {
      installation_reply(from, kMalformed, "undecodable request", 0U);
    } else if (t.id.kind != bus::Kind::kIrShare && t.id.kind != bus::Kind::kActivityShare) {
      reply(from, 0U, kMalformed, 0U, "undecodable request");
    }
    return;
  }
  switch (msg.kind) {
    case bus::Kind::kIrShare:
      note_ir_seq(from, static_cast<uint8_t>(msg.ir_share.seq & 0xFFU), now_us);
      if (board_ != nullptr) {
        ++counters_.remote_ir;
        board_->on_remote_ir(from, msg.ir_share.value, now_us);
      }
      break;
    case bus::Kind::kActivityShare:
      if (board_ != nullptr) {
        ++counters_.remote_activity;
        board_->on_remote_activity(from, msg.activity_share.value, now_us);
      }
      break;
    case bus::Kind::kConfigGet: config_get(from, msg.config_get.node); break;
    case bus::Kind::kConfigSet: config_set(from, msg.config_set); break;
    case bus::Kind::kTelemetryRate: telemetry_rate(from, msg.telemetry_rate); break;
    case bus::Kind::kTreeRequest: tree_request(from, msg.tree_request.node); break;
    case bus::Kind::kInstallationGet: installation_reply(from, kOk, "", 0U); break;
    case bus::Kind::kInstallationSet:
      installation_set(from, t.id.destination == bus::kBroadcastId, msg.installation_set, now_us);
      break;
    default: break;
  }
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
  // Only a board with virtual inputs shares its activity: without them the
  // bus carries what it always did.
  if (board_ != nullptr && board_->shares_activity() && now_us >= next_activity_us_) {
    send_activity();
    next_activity_us_ += cfg_.activity_period_us;
    if (next_activity_us_ <= now_us) next_activity_us_ = now_us + cfg_.activity_period_us;
  }
  pump_dump();
}

void BoardLink::note_ir_seq(uint8_t source, uint8_t seq, uint64_t now_us) {
  IrSource* e = nullptr;
  for (IrSource& s : ir_sources_) {
    if (s.source == source) {
      e = &s;
      break;
    }
    if (s.source == 0U && e == nullptr) e = &s;  // first free entry, if the source is new
  }
  if (e == nullptr) return;  // more senders than entries: not tracked
  if (e->source == source) {
    const int gap = ir_seq_gap(e->last_seq, seq, now_us - e->last_us);
    if (gap > 0) e->missed += static_cast<uint32_t>(gap);
    // An untrusted seq does not become the reference, unless the sender has
    // been silent long enough to have restarted.
    if (gap < 0 && now_us - e->last_us < kIrRestartUs) return;
  }
  e->source = source;
  e->last_seq = seq;
  e->last_us = now_us;
}

uint32_t BoardLink::ir_shares_missed(uint8_t source) const {
  for (const IrSource& s : ir_sources_)
    if (s.source == source && source != 0U) return s.missed;
  return 0U;
}

uint32_t BoardLink::ir_shares_missed() const {
  uint32_t n = 0U;
  for (const IrSource& s : ir_sources_) n += s.missed;
  return n;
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
