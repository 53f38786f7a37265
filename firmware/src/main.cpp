// Teensy 3.1 entry point of one cluster board: the board application
// (firmware/lib/board) on TeensyHal, the bus layer (firmware/lib/bus) on
// FlexCAN_T4, configuration in EEPROM, the Kinetis watchdog, a status LED.
//
// loop(): refresh the watchdog, dispatch received CAN frames (queued by the
// FlexCAN interrupt, delivered by events()), run the board application
// (Board::tick every 10 ms), send what is queued, heartbeat once a second.
#include <Arduino.h>
#include <FlexCAN_T4.h>

#include "board/board.h"
#include "bus/messages.h"
#include "bus/transfer.h"
#include "cbla/params.h"
#include "config_store.h"
#include "pins.h"
#include "teensy_hal.h"

namespace {

constexpr uint32_t kCanBitrate = 1000000U;   // DESIGN.md: 1 Mbit/s classic CAN
constexpr uint32_t kTickMs = 10U;            // board tick; Protocell period is 5 ticks
constexpr uint32_t kHeartbeatMs = 1000U;
constexpr uint32_t kBusOffReinitMs = 2000U;  // hardware recovery failed for this long: re-init
constexpr uint32_t kBootPatternMs = 1500U;
// Watchdog timeout (LPO 1 kHz clock, so ms). Longest legitimate loop pass
// is a Protocell split step (~5 M instructions ≈ 0.1 s at 72 MHz, see
// docs/firmware.md), so 1 s only fires on a real hang.
constexpr uint16_t kWatchdogMs = 1000U;

FlexCAN_T4<CAN0, RX_SIZE_256, TX_SIZE_16> can0;
TeensyHal hal;
board::Board the_board;
StoredConfig stored;

bus::CanFrame tx_storage[96];  // two full 384-byte transfers plus singles
bus::TxQueue tx_queue;
bus::Sender sender;
bus::RxSlot rx_slots[4];
bus::Reassembler reassembler;

uint16_t decimation[board::kNodesPerBoard] = {};
uint32_t fault_flags = 0U;  // bit n = cbla_FaultCode n active
uint32_t max_tick_us = 0U;  // longest Board::tick() since the last heartbeat
uint32_t can_tx_errors = 0U, can_rx_errors = 0U;  // FlexCAN TEC/REC, last read
uint32_t bus_off_since_ms = 0U;
bool bus_off = false;
uint32_t rx_non_extended = 0U;  // standard or remote frames: not this bus's protocol
uint8_t ir_seq = 0U;
bool watchdog_reset = false;

// ------------------------------------------------------------ watchdog

// The Teensy core calls this from ResetHandler right after unlocking the
// WDOG, inside the window where its control registers may be written.
extern "C" void startup_early_hook(void) {
  WDOG_TOVALH = 0;
  WDOG_TOVALL = kWatchdogMs;
  WDOG_PRESC = 0;  // LPO 1 kHz, no prescaler
  WDOG_STCTRLH = WDOG_STCTRLH_ALLOWUPDATE | WDOG_STCTRLH_WDOGEN | WDOG_STCTRLH_WAITEN | WDOG_STCTRLH_STOPEN;
}

void watchdog_refresh() {
  // The two writes must follow within 20 bus clocks: no interrupt between.
  noInterrupts();
  WDOG_REFRESH = 0xA602;
  WDOG_REFRESH = 0xB480;
  interrupts();
}

// ------------------------------------------------------------ timing

void cycle_counter_begin() {
  ARM_DEMCR |= ARM_DEMCR_TRCENA;
  ARM_DWT_CTRL |= ARM_DWT_CTRL_CYCCNTENA;
}

uint32_t cycles_to_us(uint32_t cycles) { return cycles / (F_CPU / 1000000U); }

// ------------------------------------------------------------ status LED

enum class LedPattern : uint8_t { kBoot, kRunning, kIdle, kFault };

LedPattern led_pattern() {
  if (millis() < kBootPatternMs) return LedPattern::kBoot;
  if (fault_flags != 0U) return LedPattern::kFault;
  bool all_idle = true;
  for (uint8_t n = 0; n < board::kNodesPerBoard; ++n) {
    const cbla::Engine* e = the_board.engine(n);
    if (e != nullptr && !e->idle()) all_idle = false;
  }
  return all_idle ? LedPattern::kIdle : LedPattern::kRunning;
}

void status_led() {
  const uint32_t t = millis();
  bool on = false;
  switch (led_pattern()) {
    case LedPattern::kBoot: on = (t / 50U) % 2U == 0U; break;                   // 10 Hz flicker
    case LedPattern::kRunning: on = t % 1000U < 100U; break;                    // 1 Hz short flash
    case LedPattern::kIdle: on = t % 3000U < 1500U; break;                      // slow 3 s blink
    case LedPattern::kFault: on = t % 1000U < 100U || (t % 1000U >= 200U && t % 1000U < 300U); break;  // double flash
  }
  digitalWriteFast(pins::kStatusLed, on ? HIGH : LOW);
}

// ------------------------------------------------------------ bus out

void report_fault(uint8_t node, cbla_FaultCode code, uint32_t detail) {
  fault_flags |= 1UL << static_cast<uint32_t>(code);
  cbla_FaultReport m = cbla_FaultReport_init_zero;
  m.node = node;
  m.code = code;
  m.detail = detail;
  (void)bus::send(sender, 0U, m);  // a full queue is counted by the queue
}

void clear_fault(cbla_FaultCode code) { fault_flags &= ~(1UL << static_cast<uint32_t>(code)); }

void flush_tx() {
  if (bus_off) return;  // frames wait in the queue (or are refused) until recovery
  while (const bus::CanFrame* f = tx_queue.peek()) {
    CAN_message_t m;
    m.id = f->id;
    m.flags.extended = 1;
    m.len = f->len;
    for (uint8_t i = 0; i < f->len && i < sizeof(m.buf); ++i) m.buf[i] = f->data[i];
    // write() takes a free mailbox or FlexCAN_T4's 16-frame TX ring; when
    // both are full, keep ours for the next pass.
    if (can0.write(m) <= 0) break;
    (void)tx_queue.pop();
  }
}

class BusSink final : public board::BoardSink {
 public:
  void on_step(const board::StepEvent& ev) override {
    if (ev.record == nullptr || ev.node >= board::kNodesPerBoard) return;
    const uint16_t every = decimation[ev.node];
    if (every == 0U || ev.record->step % every != 0U) return;
    const cbla::StepRecord& r = *ev.record;
    cbla_StepTelemetry m = cbla_StepTelemetry_init_zero;
    m.node = ev.node;
    m.step = r.step;
    m.t_ms = static_cast<uint32_t>(ev.t_us / 1000U);
    m.s_count = r.n_s;
    m.s_pred_count = r.n_s;
    for (uint8_t i = 0; i < r.n_s && i < cbla::kMaxSensors; ++i) {
      m.s[i] = r.s_next[i];
      m.s_pred[i] = r.s_pred[i];
    }
    m.m_count = r.n_m;
    for (uint8_t i = 0; i < r.n_m && i < cbla::kMaxMotors; ++i) m.m[i] = r.m[i];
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
    (void)bus::send(sender, 0U, m);
  }
  void on_ir_sample(uint16_t ir, uint64_t) override {
    cbla_IrShare m = cbla_IrShare_init_zero;
    m.value = ir;
    m.seq = ir_seq++;
    (void)bus::send(sender, 0U, m);
  }
};
BusSink sink;

void send_heartbeat() {
  const bus::RxCounters& rx = reassembler.counters();
  cbla_Heartbeat m = cbla_Heartbeat_init_zero;
  m.uptime_s = millis() / 1000U;
  m.engine_mode_count = board::kNodesPerBoard;
  for (uint8_t n = 0; n < board::kNodesPerBoard; ++n) {
    const cbla::Engine* e = the_board.engine(n);
    m.engine_mode[n] = e == nullptr ? cbla_EngineMode_ENGINE_ABSENT
                                    : (e->idle() ? cbla_EngineMode_ENGINE_IDLE : cbla_EngineMode_ENGINE_ACTIVE);
  }
  m.step_overruns = the_board.counters().step_overruns;
  m.rx_dropped = rx.dropped() + rx_non_extended;
  m.crc_errors = rx.crc_errors;
  m.toggle_errors = rx.toggle_errors;
  m.timeouts = rx.timeouts;
  m.tx_overflow = tx_queue.counters().overflow;
  m.config_version = the_board.config_version();
  m.max_step_time_us = max_tick_us;
  m.fault_flags = fault_flags;
  max_tick_us = 0U;
  (void)bus::send(sender, 0U, m);
}

// ------------------------------------------------------------ bus in

void fill_reply_values(uint8_t node, cbla_ConfigReply* r) {
  r->values_count = 0;
  const cbla::ParamInfo* table = cbla::param_table();
  for (uint8_t i = 0; i < cbla::kParamCount && r->values_count < 20; ++i) {
    float v = 0.0f;
    if (the_board.get_param(node, table[i].id, &v)) {
      r->values[r->values_count].id = static_cast<decltype(r->values[0].id)>(table[i].id);
      r->values[r->values_count].value = v;
      ++r->values_count;
    }
  }
  r->telemetry_decimation = node < board::kNodesPerBoard ? decimation[node] : 0U;
  r->config_version = the_board.config_version();
}

void reply(uint8_t to, uint8_t node, bool accepted, cbla_ReasonCode reason, cbla_ParamId param, const char* text) {
  cbla_ConfigReply r = cbla_ConfigReply_init_zero;
  r.node = node;
  r.accepted = accepted;
  r.reason = reason;
  r.param = param;
  strncpy(r.reason_text, text, sizeof(r.reason_text) - 1U);
  if (the_board.has_node(node)) fill_reply_values(node, &r);
  (void)bus::send(sender, to, r);
}

// All values or none: checked on a copy first, then applied; if the board
// still refuses one midway, the ones already applied are put back.
void handle_config_set(uint8_t from, const cbla_ConfigSet& m) {
  if (!the_board.has_node(m.node)) {
    reply(from, m.node, false, cbla_ReasonCode_REASON_UNKNOWN_NODE, cbla_ParamId_PARAM_UNSPECIFIED, "no such node");
    return;
  }
  cbla::EngineParams trial = the_board.engine(m.node)->params();
  for (pb_size_t i = 0; i < m.values_count && i < 20; ++i) {
    bool known = false;
    const cbla::ParamId id = static_cast<cbla::ParamId>(m.values[i].id);
    const cbla::ParamError e = cbla::param_set(trial, id, m.values[i].value, &known);
    if (!known || e != cbla::ParamError::kOk) {
      reply(from, m.node, false, known ? cbla_ReasonCode_REASON_OUT_OF_RANGE : cbla_ReasonCode_REASON_UNKNOWN_PARAM,
            static_cast<cbla_ParamId>(m.values[i].id), known ? cbla::describe(e) : "unknown parameter");
      return;
    }
  }
  const cbla::EngineParams before = the_board.engine(m.node)->params();
  for (pb_size_t i = 0; i < m.values_count && i < 20; ++i) {
    bool known = false;
    const cbla::ParamId id = static_cast<cbla::ParamId>(m.values[i].id);
    const cbla::ParamError e = the_board.set_param(m.node, id, m.values[i].value, &known);
    if (e != cbla::ParamError::kOk) {
      for (pb_size_t j = i; j-- > 0;) {
        float old = 0.0f;
        const cbla::ParamId back = static_cast<cbla::ParamId>(m.values[j].id);
        if (cbla::param_get(before, back, &old)) (void)the_board.set_param(m.node, back, old, &known);
      }
      reply(from, m.node, false, cbla_ReasonCode_REASON_OUT_OF_RANGE, static_cast<cbla_ParamId>(m.values[i].id),
            cbla::describe(e));
      return;
    }
  }
  config_capture(the_board, &stored);
  if (!config_save(stored)) {
    reply(from, m.node, true, cbla_ReasonCode_REASON_STORAGE_ERROR, cbla_ParamId_PARAM_UNSPECIFIED,
          "applied, not saved");
    return;
  }
  reply(from, m.node, true, cbla_ReasonCode_REASON_OK, cbla_ParamId_PARAM_UNSPECIFIED, "");
}

void handle_telemetry_rate(uint8_t from, const cbla_TelemetryRate& m) {
  if (m.node != bus::kWholeBoard && !the_board.has_node(m.node)) {
    reply(from, m.node, false, cbla_ReasonCode_REASON_UNKNOWN_NODE, cbla_ParamId_PARAM_UNSPECIFIED, "no such node");
    return;
  }
  for (uint8_t n = 0; n < board::kNodesPerBoard; ++n) {
    if (m.node == bus::kWholeBoard || m.node == n) decimation[n] = m.decimation;
  }
  reply(from, m.node == bus::kWholeBoard ? 0U : m.node, true, cbla_ReasonCode_REASON_OK,
        cbla_ParamId_PARAM_UNSPECIFIED, "");
}

void handle_transfer(const bus::RxTransfer& t) {
  bus::Message msg;
  const uint8_t from = t.id.source;
  if (!bus::decode_transfer(t, &msg, &reassembler.counters())) {
    if (t.id.kind == bus::Kind::kConfigSet || t.id.kind == bus::Kind::kConfigGet ||
        t.id.kind == bus::Kind::kTelemetryRate) {
      reply(from, 0U, false, cbla_ReasonCode_REASON_MALFORMED, cbla_ParamId_PARAM_UNSPECIFIED, "undecodable");
    }
    return;
  }
  switch (msg.kind) {
    case bus::Kind::kIrShare:
      the_board.on_remote_ir(from, msg.ir_share.value, hal.now_us());
      break;
    case bus::Kind::kConfigSet:
      handle_config_set(from, msg.config_set);
      break;
    case bus::Kind::kConfigGet:
      if (the_board.has_node(msg.config_get.node)) {
        reply(from, msg.config_get.node, true, cbla_ReasonCode_REASON_OK, cbla_ParamId_PARAM_UNSPECIFIED, "");
      } else {
        reply(from, msg.config_get.node, false, cbla_ReasonCode_REASON_UNKNOWN_NODE, cbla_ParamId_PARAM_UNSPECIFIED,
              "no such node");
      }
      break;
    case bus::Kind::kTelemetryRate:
      handle_telemetry_rate(from, msg.telemetry_rate);
      break;
    default:
      break;  // other boards' heartbeats, telemetry, replies: nothing to do here
  }
}

// FlexCAN_T4 queues frames from its interrupt into the 256-frame RX ring;
// events() in loop() hands them to this callback, outside the ISR.
void on_can_frame(const CAN_message_t& m) {
  if (!m.flags.extended || m.flags.remote || m.len > bus::kMaxFrameData) {
    ++rx_non_extended;
    return;
  }
  bus::CanFrame f;
  f.id = m.id & bus::kExtendedIdMask;
  f.len = m.len;
  for (uint8_t i = 0; i < m.len; ++i) f.data[i] = m.buf[i];
  bus::RxTransfer t;
  if (reassembler.push(f, millis(), &t)) handle_transfer(t);
}

void can_begin() {
  can0.begin();
  can0.setBaudRate(kCanBitrate);
  can0.setMaxMB(16);
  can0.enableFIFO();
  can0.enableFIFOInterrupt();
  can0.onReceive(on_can_frame);
}

// FlexCAN ESR1.FLTCONF (bits 5..4): 00 error active, 01 passive, 1x bus off.
// The controller recovers by itself (CTRL1.BOFFREC = 0) after 128 × 11
// recessive bits; if it stays off (transceiver unpowered, bus shorted) the
// controller is re-initialised now and then.
void check_bus_state() {
  const uint32_t esr1 = FLEXCANb_ESR1(CAN0);  // the register macros FlexCAN_T4 itself uses
  const uint32_t ecr = FLEXCANb_ECR(CAN0);
  can_tx_errors = ecr & 0xFFU;
  can_rx_errors = (ecr >> 8) & 0xFFU;
  const bool off = ((esr1 >> 4) & 0x3U) >= 2U;
  if (off && !bus_off) {
    bus_off = true;
    bus_off_since_ms = millis();
    fault_flags |= 1UL << cbla_FaultCode_FAULT_BUS_OFF;
  } else if (off && millis() - bus_off_since_ms > kBusOffReinitMs) {
    can_begin();
    bus_off_since_ms = millis();
  } else if (!off && bus_off) {
    bus_off = false;
    report_fault(bus::kWholeBoard, cbla_FaultCode_FAULT_BUS_OFF, millis() - bus_off_since_ms);
    clear_fault(cbla_FaultCode_FAULT_BUS_OFF);
  }
}

void report_sensor_faults() {
  const uint8_t changed = hal.take_fault_changes();
  for (uint8_t k = 0; k < board::kTentacles; ++k) {
    if ((changed & (1U << k)) == 0U) continue;
    if (hal.sensor_fault(k)) report_fault(static_cast<uint8_t>(1U + k), cbla_FaultCode_FAULT_SENSOR_TIMEOUT, k);
  }
  if (!hal.any_sensor_fault()) clear_fault(cbla_FaultCode_FAULT_SENSOR_TIMEOUT);
}

}  // namespace

void setup() {
  watchdog_reset = (RCM_SRS0 & RCM_SRS0_WDOG) != 0U;
  cycle_counter_begin();
  hal.begin();

  ConfigLoad load = config_load(&stored);
#ifdef CBLA_BOARD_ID
  // Commissioning: `-DCBLA_BOARD_ID=n` at flash time sets this board's id
  // (there is no bus message that changes a board id, by design: a typo on
  // the bus must not make two boards share one).
  static_assert(CBLA_BOARD_ID >= 1 && CBLA_BOARD_ID <= 127, "CAN node ids are 1..127");
  if (stored.board_id != CBLA_BOARD_ID) {
    stored.board_id = CBLA_BOARD_ID;
    if (load == ConfigLoad::kOk) (void)config_save(stored);
  }
#endif
  board::BoardConfig cfg;
  config_apply(stored, &cfg);
  for (uint8_t n = 0; n < board::kNodesPerBoard; ++n) decimation[n] = stored.telemetry_decimation;

  tx_queue.init(tx_storage, sizeof(tx_storage) / sizeof(tx_storage[0]));
  sender.init(&tx_queue, stored.board_id);
  bus::RxConfig rx;
  rx.local_node_id = stored.board_id;
  reassembler.init(rx_slots, sizeof(rx_slots) / sizeof(rx_slots[0]), rx);
  can_begin();

  const char* why = nullptr;
  if (!the_board.init(&hal, &sink, cfg, &why)) {
    // A stored config the board refuses: fall back to the defaults.
    stored = StoredConfig{};
    config_apply(stored, &cfg);
    (void)the_board.init(&hal, &sink, cfg, &why);
    report_fault(bus::kWholeBoard, cbla_FaultCode_FAULT_CONFIG_CORRUPT, 1U);
  }
  if (load == ConfigLoad::kCorrupt) report_fault(bus::kWholeBoard, cbla_FaultCode_FAULT_CONFIG_CORRUPT, 0U);
  if (load == ConfigLoad::kBlank) (void)config_save(stored);  // first boot: write the defaults
  if (watchdog_reset) report_fault(bus::kWholeBoard, cbla_FaultCode_FAULT_WATCHDOG_RESET, 0U);
  report_sensor_faults();
  watchdog_refresh();
}

void loop() {
  static uint32_t next_tick_ms = 0U;
  static uint32_t next_heartbeat_ms = kHeartbeatMs;
  watchdog_refresh();
  can0.events();  // delivers queued RX frames to on_can_frame, drains FlexCAN_T4's TX ring
  const uint32_t now = millis();
  if (static_cast<int32_t>(now - next_tick_ms) >= 0) {
    next_tick_ms = now + kTickMs;
    const uint32_t c0 = ARM_DWT_CYCCNT;
    the_board.tick();
    const uint32_t us = cycles_to_us(ARM_DWT_CYCCNT - c0);
    if (us > max_tick_us) max_tick_us = us;
    report_sensor_faults();
    reassembler.expire(now);
  }
  check_bus_state();
  if (static_cast<int32_t>(now - next_heartbeat_ms) >= 0) {
    next_heartbeat_ms += kHeartbeatMs;
    send_heartbeat();
  }
  flush_tx();
  status_led();
}
