// Teensy 3.1 entry point of one cluster board: the board application
// (firmware/lib/board) on TeensyHal, its bus service (boardlink::BoardLink,
// firmware/lib/link: requests, telemetry, heartbeat, IR sharing, stored
// config) on FlexCAN_T4, identity and config in EEPROM, the Kinetis
// watchdog, a status LED.
//
// loop(): refresh the watchdog, hand received CAN frames to the link
// (queued by the FlexCAN interrupt, delivered by events(), all of them),
// run the board application (Board::tick at every pass: it acts at its own
// period boundaries), let the link poll (heartbeat, timeouts, tree dumps),
// withdraw frames no node acknowledges, send what the link has queued.
//
// Safety at every start (docs/firmware.md, "Resets and faults"): the SMA
// pins are held off until hal.begin() and every wire is treated as just
// switched off (board::SmaGuard); a fault switches every actuator off first,
// then resets the board; a reset before setup() finished is a failed
// start-up (FAULT_INIT_FAILED detail 3), after which the boot skips its
// EEPROM writes so that a hanging write cannot become a watchdog boot loop.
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
constexpr uint32_t kBusOffReinitMs = 2000U;  // hardware recovery failed for this long: re-init
constexpr uint32_t kBootPatternMs = 1500U;
// A frame no node has acknowledged for this long is withdrawn from its
// mailbox (alone on the bus, the controller would retransmit it forever and
// send it, stale, when a peer returns). Two IrShare periods and far above
// any arbitration delay at 1 Mbit/s.
constexpr uint32_t kStaleTxMs = 100U;
// Received frames handed to the link per loop pass at most: the whole RX ring.
constexpr uint16_t kMaxRxPerPass = 256U;
// Watchdog timeout (LPO 1 kHz clock, so ms). The longest legitimate loop
// pass is a Protocell split tick (1.91 M instructions, about 40-55 ms with
// the flash wait states, docs/firmware.md), so 1 s only fires on a real hang.
constexpr uint16_t kWatchdogMs = 1000U;

#ifndef CBLA_NOINIT
// Not zeroed at start-up (the core's linker script keeps .noinit* out of
// .bss): survives a watchdog or software reset, garbage after a power-on.
#define CBLA_NOINIT __attribute__((section(".noinit")))
#endif
constexpr uint32_t kSetupRunning = 0x5E7A0B01U;
constexpr uint32_t kSetupDone = 0x5E7A0B02U;
CBLA_NOINIT volatile uint32_t boot_stage;

FlexCAN_T4<CAN0, RX_SIZE_256, TX_SIZE_16> can0;
TeensyHal hal;
board::Board the_board;
StoredConfig stored;
EepromConfigStore link_store;
// Static: the link holds the TX queue and reassembly slots (a few KB).
boardlink::BoardLink bus_link;

uint32_t can_tx_errors = 0U, can_rx_errors = 0U;  // FlexCAN TEC/REC, last read
uint32_t bus_off_since_ms = 0U;                   // start of the outage (kept over re-inits)
uint32_t bus_off_reinit_ms = 0U;                  // last re-initialisation during it
bool bus_off = false;
bool watchdog_reset = false;
bool software_reset = false;  // our fault handler's SYSRESETREQ
// The previous start-up did not reach its end (a reset inside setup()).
bool previous_setup_failed = false;
// Driver-side losses for the heartbeat (docs/firmware.md, "Counters").
boardlink::DriverCounters driver{};
volatile uint32_t rx_isr_frames = 0U;  // frames FlexCAN_T4's interrupt took from the FIFO
volatile uint32_t rx_fifo_overflows = 0U;
uint32_t rx_delivered = 0U;  // frames events() handed to on_can_frame
uint32_t rx_ring_lost = 0U;
uint32_t last_abort_ms = 0U;  // a frame was withdrawn unsent (alone on the bus)
bool tx_aborted_recently = false;
void (*flexcan_library_isr)(void) = nullptr;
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
  if (bus_link.fault_flags() != 0U || bus_off || tx_aborted_recently) return LedPattern::kFault;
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
uint32_t loaded_id[kLastTxMailbox + 1U] = {};     // id last written to each TX mailbox
uint32_t loaded_at_ms[kLastTxMailbox + 1U] = {};  // when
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
    loaded_at_ms[mb] = millis();
    (void)bus_link.pop_frame(nullptr);
  }
}

// Mailboxes whose frame has waited kStaleTxMs unacknowledged are
// deactivated (CS code TX_INACTIVE; the controller cannot withdraw a frame
// it is sending, which then goes or fails as usual) and counted.
void withdraw_stale_frames() {
  const uint32_t now = millis();
  for (uint8_t mb = kIrMailbox; mb <= kLastTxMailbox; ++mb) {
    if (mailbox_idle(mb) || now - loaded_at_ms[mb] < kStaleTxMs) continue;
    FLEXCANb_MBn_CS(CAN0, mb) = FLEXCAN_MB_CS_CODE(FLEXCAN_MB_CODE_TX_INACTIVE);
    ++driver.can_tx_aborted;
    last_abort_ms = now;
  }
  tx_aborted_recently = driver.can_tx_aborted != 0U && now - last_abort_ms < 2000U;
}

// FlexCAN_T4 queues frames from its interrupt into the 256-frame RX ring
// (can_begin() calls events() before the interrupt is enabled, so the
// interrupt never calls this itself); events() in loop() hands them to
// this callback, one per call, outside the ISR.
void on_can_frame(const CAN_message_t& m) {
  ++rx_delivered;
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

}  // namespace

// FlexCAN_T4's hook for every frame its interrupt takes from the FIFO
// (weak in the library): counted, to find the frames its ring dropped.
void ext_output1(const CAN_message_t&) { rx_isr_frames = rx_isr_frames + 1U; }

namespace {

// In front of FlexCAN_T4's interrupt handler: the handler clears the RX
// FIFO's overflow flag (IFLAG1.BUF7I) without a trace, so it is read first.
void can_isr() {
  if ((FLEXCANb_IFLAG1(CAN0) & FLEXCAN_IFLAG1_BUF7I) != 0U) rx_fifo_overflows = rx_fifo_overflows + 1U;
  if (flexcan_library_isr != nullptr) flexcan_library_isr();
}

void can_begin() {
  can0.begin();
  // begin() installs the library's handler: put ours in front of it.
  flexcan_library_isr = _VectorsRam[16 + IRQ_CAN_MESSAGE];
  _VectorsRam[16 + IRQ_CAN_MESSAGE] = can_isr;
  can0.setBaudRate(kCanBitrate);
  can0.setMaxMB(16);
  can0.enableFIFO();
  // Until events() has run once, the library's interrupt calls the receive
  // callback itself, inside the interrupt: a frame arriving during setup()
  // would run the bus service there, racing setup(). One call first, so
  // every frame waits in the ring for loop().
  (void)can0.events();
  can0.onReceive(on_can_frame);
  can0.enableFIFOInterrupt();
}

// Hands every frame in FlexCAN_T4's ring to on_can_frame (events() gives
// one per call) and accounts for the frames the ring dropped: taken by the
// interrupt, neither delivered nor still queued. The interrupt count is read
// before the last events() call, so a frame arriving meanwhile can only
// make the figure low for a pass, never high.
void receive_frames() {
  uint16_t n = 0U;
  uint32_t taken = 0U;
  uint32_t queued = 0U;
  do {
    noInterrupts();
    taken = rx_isr_frames;
    interrupts();
    queued = static_cast<uint32_t>(can0.events() >> 12);
  } while (queued > 0U && ++n < kMaxRxPerPass);
  const uint32_t accounted = rx_delivered + queued;
  if (taken > accounted && taken - accounted > rx_ring_lost) rx_ring_lost = taken - accounted;
  noInterrupts();
  driver.can_rx_lost = rx_ring_lost + rx_fifo_overflows;
  interrupts();
}

// FlexCAN ESR1.FLTCONF (bits 5..4): 00 error active, 01 passive, 1x bus off.
// The controller recovers by itself (CTRL1.BOFFREC = 0) after 128 × 11
// recessive bits; if it stays off (transceiver unpowered, bus shorted) the
// controller is re-initialised now and then.
//
// FlexCAN_T4's interrupt clears ESR1's latched flags (BOFFINT, bit 2) and
// keeps each changed ESR1 in a history (error()): a bus-off that began and
// ended between two passes shows only there, so the history is read too.
constexpr uint32_t kEsr1BusOffInt = 1U << 2;
bool esr1_bus_off(uint32_t esr1) { return ((esr1 >> 4) & 0x3U) >= 2U || (esr1 & kEsr1BusOffInt) != 0U; }

void check_bus_state() {
  bool off_in_history = false;
  CAN_error_t err;
  for (uint8_t i = 0U; i < 16U && can0.error(err, false); ++i)
    off_in_history = off_in_history || esr1_bus_off(err.ESR1);
  const uint32_t esr1 = FLEXCANb_ESR1(CAN0);  // the register macros FlexCAN_T4 itself uses
  const uint32_t ecr = FLEXCANb_ECR(CAN0);
  can_tx_errors = ecr & 0xFFU;
  can_rx_errors = (ecr >> 8) & 0xFFU;
  bus_link.note_controller_errors(can_tx_errors, can_rx_errors);
  const bool off = ((esr1 >> 4) & 0x3U) >= 2U;
  if (off && !bus_off) {
    bus_off = true;
    ++driver.can_bus_off_events;
    bus_off_since_ms = bus_off_reinit_ms = millis();
  } else if (off && millis() - bus_off_reinit_ms > kBusOffReinitMs) {
    can_begin();
    bus_off_reinit_ms = millis();  // the outage goes on: its start stays
  } else if (!off && !bus_off && off_in_history) {
    // Off and back within one pass: counted and reported (detail 0 ms).
    ++driver.can_bus_off_events;
    (void)bus_link.raise_fault(bus::kWholeBoard, cbla_FaultCode_FAULT_BUS_OFF, 0U);
    bus_link.clear_fault(cbla_FaultCode_FAULT_BUS_OFF);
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

// A fault (the core's handler would spin until the watchdog fires, 1 s with
// the wires as they were): every actuator off first, then a reset.
extern "C" void hard_fault_isr(void) {
  hal.park_all();
  SCB_AIRCR = 0x05FA0004U;  // VECTKEY | SYSRESETREQ
  for (;;) {}
}
extern "C" void memmanage_fault_isr(void) { hard_fault_isr(); }
extern "C" void bus_fault_isr(void) { hard_fault_isr(); }
extern "C" void usage_fault_isr(void) { hard_fault_isr(); }

void setup() {
  watchdog_reset = (RCM_SRS0 & RCM_SRS0_WDOG) != 0U;
  software_reset = (RCM_SRS1 & RCM_SRS1_SW) != 0U;
  // .noinit is only meaningful after a warm reset; after a power-on it is
  // garbage, which matches kSetupRunning by chance with odds of 2^-32.
  previous_setup_failed = (watchdog_reset || software_reset) && boot_stage == kSetupRunning;
  boot_stage = kSetupRunning;
  if (previous_setup_failed) init_failed = true;
  // The EEPROM is written at boot only when the last start-up finished: a
  // write that hangs the board must not do it again at every boot.
  const bool may_write = !previous_setup_failed;
  cycle_counter_begin();
  hal.begin();

  ConfigLoad load = config_load(&stored);
  bool identity_dirty = false;
  if (load == ConfigLoad::kForeign && may_write) {
    // Another sketch's data: not a damaged configuration of ours. Replaced
    // once (identity with defaults, both link slots erased), no fault.
    (void)config_erase_link_area();
    identity_dirty = true;
  }
  // Commissioned over the bus (`cbla commission`, docs/installation.md):
  // the installation in the link's blob wins over the identity area.
  boardlink::Installation inst;
  const bool commissioned = boardlink::load_installation(&link_store, &inst);
#ifdef CBLA_BOARD_ID
  // `-DCBLA_BOARD_ID=n` at flash time sets the id of a board not yet
  // commissioned over the bus (an id set over the bus, with its
  // confirmation step, is never undone by the flashed one). Saved whatever
  // the load found, so a later flash without the flag keeps it.
  static_assert(CBLA_BOARD_ID >= 1 && CBLA_BOARD_ID <= 127, "CAN node ids are 1..127");
  if (!commissioned && stored.board_id != CBLA_BOARD_ID) {
    stored.board_id = CBLA_BOARD_ID;
    identity_dirty = true;
  }
#endif
  board::BoardConfig cfg;
  config_apply(stored, &cfg);
  if (commissioned) boardlink::apply_installation(inst, &cfg);

  boardlink::LinkConfig lc;
  lc.node_id = cfg.board_id;
  lc.write_defaults_on_missing = may_write;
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
  if (load == ConfigLoad::kBlank) identity_dirty = true;  // first boot: write the defaults
  if (identity_dirty && may_write && !config_save(stored))
    (void)bus_link.raise_fault(bus::kWholeBoard, cbla_FaultCode_FAULT_CONFIG_CORRUPT, 2U);  // EEPROM write failed
  // detail 0: the watchdog; 1: the fault handler's reset.
  if (watchdog_reset || software_reset)
    (void)bus_link.raise_fault(bus::kWholeBoard, cbla_FaultCode_FAULT_WATCHDOG_RESET, software_reset ? 1U : 0U);
  if (previous_setup_failed) (void)bus_link.raise_fault(bus::kWholeBoard, cbla_FaultCode_FAULT_INIT_FAILED, 3U);
  if (link_fallback) (void)bus_link.raise_fault(bus::kWholeBoard, cbla_FaultCode_FAULT_INIT_FAILED, 1U);
  if (!the_board.ready()) (void)bus_link.raise_fault(bus::kWholeBoard, cbla_FaultCode_FAULT_INIT_FAILED, 2U);
  report_sensor_faults();
  watchdog_refresh();
  boot_stage = kSetupDone;
}

void loop() {
  watchdog_refresh();
  receive_frames();
  // Every pass: the board acts at its own period boundaries (a 10 ms tick
  // grid of its own made the Protocell periods 40-60 ms).
  const uint32_t c0 = ARM_DWT_CYCCNT;
  the_board.tick();
  bus_link.note_step_time_us(cycles_to_us(ARM_DWT_CYCCNT - c0));
  report_sensor_faults();
  check_bus_state();
  bus_link.note_driver_counters(driver);
  bus_link.poll(hal.now_us());  // heartbeat (1 Hz), reassembly timeouts, paced tree dumps
  withdraw_stale_frames();
  flush_tx();
  status_led();
}
