// What BoardLink publishes from the board: decimated StepTelemetry, the
// IrShare of every IR sample, the 1 Hz Heartbeat.
#include "link/board_link.h"

#include "link_wire.h"

namespace boardlink {

static_assert(sizeof(cbla_StepTelemetry{}.s) / sizeof(float) >= cbla::kMaxSensors, "telemetry S bound");
static_assert(sizeof(cbla_StepTelemetry{}.m) / sizeof(float) >= cbla::kMaxMotors, "telemetry M bound");
static_assert(sizeof(cbla_Heartbeat{}.engine_mode) / sizeof(cbla_Heartbeat{}.engine_mode[0]) >= kNodes, "modes");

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
  if (bus::send(sender_, bus::kBroadcastId, m))
    ++counters_.telemetry_sent;
  else
    ++counters_.telemetry_lost;
}

void BoardLink::on_ir_sample(uint16_t ir, uint64_t t_us) {
  if (forward_ != nullptr) forward_->on_ir_sample(ir, t_us);
  if (!ready_) return;
  cbla_IrShare m = cbla_IrShare_init_zero;
  m.value = ir <= bus::kIrMaxValue ? ir : bus::kIrMaxValue;
  m.seq = ir_seq_++;
  if (!bus::send(sender_, bus::kBroadcastId, m)) ++counters_.ir_lost;
}

void BoardLink::send_activity() {
  cbla_ActivityShare m = cbla_ActivityShare_init_zero;
  m.value = board_->activity();
  m.seq = activity_seq_++;
  if (bus::send(sender_, bus::kBroadcastId, m))
    ++counters_.activity_sent;
  else
    ++counters_.activity_lost;
}

void BoardLink::send_heartbeat(uint64_t now_us) {
  const bus::RxCounters& rx = rx_.counters();
  cbla_Heartbeat m = cbla_Heartbeat_init_zero;
  m.uptime_s = static_cast<uint32_t>((now_us - boot_us_) / 1000000U);
  m.engine_mode_count = kNodes;
  for (uint8_t n = 0U; n < kNodes; ++n) {
    const cbla::Engine* e = board_ != nullptr ? board_->engine(n) : nullptr;
    m.engine_mode[n] =
        static_cast<uint8_t>(e == nullptr ? cbla_EngineMode_ENGINE_ABSENT
                                          : (e->idle() ? cbla_EngineMode_ENGINE_IDLE : cbla_EngineMode_ENGINE_ACTIVE));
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
  m.ir_shares_missed = ir_shares_missed();
  m.can_tx_aborted = driver_.can_tx_aborted;
  m.can_bus_off_events = driver_.can_bus_off_events;
  m.can_rx_lost = driver_.can_rx_lost;
  max_step_us_ = 0U;  // a maximum per heartbeat interval
  if (bus::send(sender_, bus::kBroadcastId, m)) ++counters_.heartbeats;
}

}  // namespace boardlink
