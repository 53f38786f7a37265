// Teensy 3.1 entry point of one cluster board: the board application
// (firmware/lib/board) on TeensyHal, its bus service (boardlink::BoardLink,
// firmware/lib/link: requests, telemetry, heartbeat, IR sharing, stored
// config) on FlexCAN_T4, identity and config in EEPROM, the Kinetis
// watchdog, a status LED.
//
// loop(): refresh the watchdog, hand received CAN frames to the link
// (queued by the FlexCAN interrupt, delivered by events()), run the board
// application (Board::tick every 10 ms), let the link poll (heartbeat,
// timeouts, tree dumps), send what it has queued.
#include <Arduino.h>
#include <FlexCAN_T4.h>

#include "board/board.h"
#include "bus/can_frame.h"
#include "bus/can_id.h"
#include "config_store.h"
#include "link/board_link.h"
#include "pins.h"
#include "teensy_hal.h"

namespace {

constexpr uint32_t kCanBitrate = 1000000U;   // 1 Mbit/s classic CAN (proto/README.md)
constexpr uint32_t kTickMs = 10U;            // board tick; Protocell period is 5 ticks
constexpr uint32_t kBusOffReinitMs = 2000U;  // hardware recovery failed for this long: re-init
constexpr uint32_t kBootPatternMs = 1500U;
// Watchdog timeout (LPO 1 kHz clock, so ms). Longest legitimate loop pass
// is a Protocell split step (~2.7 M instructions ≈ 37 ms at 72 MHz, see
// docs/firmware.md), so 1 s only fires on a real hang.
constexpr uint16_t kWatchdogMs = 1000U;

FlexCAN_T4<CAN0, RX_SIZE_256, TX_SIZE_16> can0;
TeensyHal hal;
board::Board the_board;
StoredConfig stored;
EepromConfigStore link_store;
// Static: the link holds the TX queue and reassembly slots (a few KB).
boardlink::BoardLink bus_link;

uint32_t can_tx_errors = 0U, can_rx_errors = 0U;  // FlexCAN TEC/REC, last read
uint32_t bus_off_since_ms = 0U;
bool bus_off = false;
bool watchdog_reset = false;
// setup() could not start the bus service or the board application: the
// board shows it on its LED and reports FAULT_INIT_FAILED instead of
// staying silent (docs/firmware.md, "Status LED").
bool init_failed = false;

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

enum class LedPattern : uint8_t { kBoot, kRunning, kIdle, kFault, kInitFailed };

LedPattern led_pattern() {
  if (init_failed) return LedPattern::kInitFailed;
  if (millis() < kBootPatternMs) return LedPattern::kBoot;
  if (bus_link.fault_flags() != 0U || bus_off) return LedPattern::kFault;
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
    case LedPattern::kBoot: on = (t / 50U) % 2U == 0U; break;  // 10 Hz flicker
    case LedPattern::kRunning: on = t % 1000U < 100U; break;   // 1 Hz short flash
    case LedPattern::kIdle: on = t % 3000U < 1500U; break;     // slow 3 s blink
    case LedPattern::kFault: on = t % 1000U < 100U || (t % 1000U >= 200U && t % 1000U < 300U); break;  // double flash
    case LedPattern::kInitFailed: on = t % 200U < 150U; break;  // 5 Hz, mostly on
  }
  digitalWriteFast(pins::kStatusLed, on ? HIGH : LOW);
}

// ------------------------------------------------------------ bus

// TX mailboxes. With the RX FIFO on, MB0..7 belong to the FIFO and MB8..15
// transmit (FlexCAN_T4's enableFIFO sets them up). MB8 is kept free for
// IrShares; MB9..15 carry everything. Frames wait in BoardLink's priority
// queue, never in FlexCAN_T4's FIFO-ordered TX ring, so an IrShare cannot get
// stuck behind telemetry there; among loaded mailboxes the controller sends
// the lowest id first (CTRL1.LBUF = 0, as setBaudRate leaves it). At most one
// frame per CAN id is loaded at a time: equal ids go out in mailbox order,
// which could put a transfer's frames out of sequence.
constexpr uint8_t kIrMailbox = 8U;
constexpr uint8_t kLastTxMailbox = 15U;
uint32_t loaded_id[kLastTxMailbox + 1U] = {};  // id last written to each TX mailbox
static_assert(kIrMailbox < kLastTxMailbox, "one mailbox for IrShares, at least one for the rest");

bool mailbox_idle(uint8_t mb) { return FLEXCAN_get_code(FLEXCANb_MBn_CS(CAN0, mb)) == FLEXCAN_MB_CODE_TX_INACTIVE; }

// The mailbox for `f`, or -1 if it has to wait.
int pick_mailbox(const bus::CanFrame& f) {
  for (uint8_t mb = kIrMailbox; mb <= kLastTxMailbox; ++mb) {
    if (!mailbox_idle(mb) && loaded_id[mb] == f.id) return -1;  // its predecessor is still pending
  }
  bus::CanId id;
  const bool ir = bus::parse_id(f.id, &id) == bus::IdError::kOk && id.kind == bus::Kind::kIrShare;
  if (ir && mailbox_idle(kIrMailbox)) return kIrMailbox;
  for (uint8_t mb = kIrMailbox + 1U; mb <= kLastTxMailbox; ++mb) {
    if (mailbox_idle(mb)) return mb;
  }
  return -1;
}

void flush_tx() {
  if (bus_off) return;  // frames wait in the link's queue (or are refused) until recovery
  while (const bus::CanFrame* f = bus_link.peek()) {
    const int mb = pick_mailbox(*f);
    if (mb < 0) break;  // the head waits; the queue behind it is lower priority
    CAN_message_t m;
    m.id = f->id;
    m.flags.extended = 1;
    m.len = f->len;
    for (uint8_t i = 0; i < f->len && i < sizeof(m.buf); ++i) m.buf[i] = f->data[i];
    // The mailbox is idle, so write() loads it at once (it never queues).
    if (can0.write(static_cast<FLEXCAN_MAILBOX>(mb), m) != 1) break;
    loaded_id[mb] = f->id;
    (void)bus_link.pop_frame(nullptr);
  }
}

// FlexCAN_T4 queues frames from its interrupt into the 256-frame RX ring;
// events() in loop() hands them to this callback, outside the ISR.
void on_can_frame(const CAN_message_t& m) {
  if (!m.flags.extended || m.flags.remote || m.len > bus::kMaxFrameData) {
    bus_link.note_rx_rejected();  // standard or remote frames: not this bus's protocol
    return;
  }
  bus::CanFrame f;
  f.id = m.id & bus::kExtendedIdMask;
  f.len = m.len;
  for (uint8_t i = 0; i < m.len; ++i) f.data[i] = m.buf[i];
  bus_link.on_frame(f, hal.now_us());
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
  bus_link.note_controller_errors(can_tx_errors, can_rx_errors);
  const bool off = ((esr1 >> 4) & 0x3U) >= 2U;
  if (off && !bus_off) {
    bus_off = true;
    bus_off_since_ms = millis();
  } else if (off && millis() - bus_off_since_ms > kBusOffReinitMs) {
    can_begin();
    bus_off_since_ms = millis();
  } else if (!off && bus_off) {
    bus_off = false;
    // Reported once the bus is back (nothing could be sent meanwhile).
    (void)bus_link.raise_fault(bus::kWholeBoard, cbla_FaultCode_FAULT_BUS_OFF, millis() - bus_off_since_ms);
    bus_link.clear_fault(cbla_FaultCode_FAULT_BUS_OFF);
  }
}

void report_sensor_faults() {
  const uint8_t changed = hal.take_fault_changes();
  for (uint8_t k = 0; k < board::kTentacles; ++k) {
    if ((changed & (1U << k)) == 0U) continue;
    if (hal.sensor_fault(k)) {
      (void)bus_link.raise_fault(static_cast<uint8_t>(1U + k), cbla_FaultCode_FAULT_SENSOR_TIMEOUT, k);
    }
  }
  if (!hal.any_sensor_fault()) bus_link.clear_fault(cbla_FaultCode_FAULT_SENSOR_TIMEOUT);
}

}  // namespace

void setup() {
  watchdog_reset = (RCM_SRS0 & RCM_SRS0_WDOG) != 0U;
  cycle_counter_begin();
  hal.begin();

  ConfigLoad load = config_load(&stored);
  // Commissioned over the bus (`cbla commission`, docs/installation.md):
  // the installation in the link's blob wins over the identity area.
  boardlink::Installation inst;
  const bool commissioned = boardlink::load_installation(&link_store, &inst);
#ifdef CBLA_BOARD_ID
  // `-DCBLA_BOARD_ID=n` at flash time sets the id of a board not yet
  // commissioned over the bus (an id set over the bus, with its
  // confirmation step, is never undone by the flashed one).
  static_assert(CBLA_BOARD_ID >= 1 && CBLA_BOARD_ID <= 127, "CAN node ids are 1..127");
  if (!commissioned && stored.board_id != CBLA_BOARD_ID) {
    stored.board_id = CBLA_BOARD_ID;
    if (load == ConfigLoad::kOk) (void)config_save(stored);
  }
#endif
  board::BoardConfig cfg;
  config_apply(stored, &cfg);
  if (commissioned) boardlink::apply_installation(inst, &cfg);

  boardlink::LinkConfig lc;
  lc.node_id = cfg.board_id;
  bool link_fallback = false;
  if (!bus_link.init(lc, &link_store)) {
    // The stored id is not a CAN node id: come up as the commissioning
    // default, so that the failure can at least be reported.
    lc.node_id = StoredConfig{}.board_id;
    link_fallback = true;
    init_failed = true;
    if (!bus_link.init(lc, &link_store)) link_fallback = false;  // no bus service at all: the LED only
  }
  can_begin();

  const char* why = nullptr;
  bool identity_refused = false;
  if (!the_board.init(&hal, bus_link.sink(), cfg, &why)) {
    // A stored identity the board refuses: fall back to the defaults.
    stored = StoredConfig{};
    cfg = board::BoardConfig{};
    config_apply(stored, &cfg);
    identity_refused = true;
    if (!the_board.init(&hal, bus_link.sink(), cfg, &why)) init_failed = true;  // not even with the defaults
  }
  // Engine parameters and telemetry decimation from the link's blob; a
  // corrupt blob gives the defaults and FAULT_CONFIG_CORRUPT.
  (void)bus_link.attach(&the_board, hal.now_us());
  if (identity_refused) (void)bus_link.raise_fault(bus::kWholeBoard, cbla_FaultCode_FAULT_CONFIG_CORRUPT, 1U);
  if (load == ConfigLoad::kCorrupt)
    (void)bus_link.raise_fault(bus::kWholeBoard, cbla_FaultCode_FAULT_CONFIG_CORRUPT, 0U);
  if (load == ConfigLoad::kBlank) (void)config_save(stored);  // first boot: write the defaults
  if (watchdog_reset) (void)bus_link.raise_fault(bus::kWholeBoard, cbla_FaultCode_FAULT_WATCHDOG_RESET, 0U);
  if (link_fallback) (void)bus_link.raise_fault(bus::kWholeBoard, cbla_FaultCode_FAULT_INIT_FAILED, 1U);
  if (!the_board.ready()) (void)bus_link.raise_fault(bus::kWholeBoard, cbla_FaultCode_FAULT_INIT_FAILED, 2U);
  report_sensor_faults();
  watchdog_refresh();
}

void loop() {
  static uint32_t next_tick_ms = 0U;
  watchdog_refresh();
  can0.events();  // delivers queued RX frames to on_can_frame, drains FlexCAN_T4's TX ring
  const uint32_t now = millis();
  if (static_cast<int32_t>(now - next_tick_ms) >= 0) {
    next_tick_ms = now + kTickMs;
    const uint32_t c0 = ARM_DWT_CYCCNT;
    the_board.tick();
    bus_link.note_step_time_us(cycles_to_us(ARM_DWT_CYCCNT - c0));
    report_sensor_faults();
  }
  check_bus_state();
  bus_link.poll(hal.now_us());  // heartbeat (1 Hz), reassembly timeouts, paced tree dumps
  flush_tx();
  status_led();
}
