// The native stand-in of the Teensy API (Arduino.h, FlexCAN_T4.h, Wire.h,
// avr/eeprom.h of this folder) and its bench (teensy_standin/bench.h).
// Written for this project; the behaviour it copies from the Teensy 3 core
// and FlexCAN_T4 is described in docs/firmware.md ("The entry point,
// natively").
#include "teensy_standin/bench.h"

#include <sys/mman.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <memory>
#include <new>

#include "Arduino.h"
#include "FlexCAN_T4.h"
#include "Wire.h"
#include "avr/eeprom.h"
#include "bus/can_frame.h"
#include "physics/ir_model.h"
#include "physics/protocell_model.h"
#include "physics/tentacle_model.h"
#include "simbus/sim_bus.h"

// The .noinit section of the firmware (CBLA_NOINIT): the linker's bounds.
extern "C" {
extern uint8_t __start_cbla_noinit[] __attribute__((weak));
extern uint8_t __stop_cbla_noinit[] __attribute__((weak));
}

void (*_VectorsRam[NVIC_NUM_INTERRUPTS + 16])(void) = {};
TwoWire Wire;

namespace teensy_standin {
namespace {

// Board constants the stand-in needs (firmware/src/pins.h holds the
// firmware's own copy; the stand-in is the hardware, so it has its own).
constexpr uint8_t kLedPin = 5U;
constexpr uint8_t kSmaPins[3][2] = {{6, 9}, {10, 20}, {22, 23}};
constexpr uint8_t kLightPin = 14U;
constexpr uint8_t kIrPin = 15U;
constexpr uint8_t kMuxAddress = 0x70U;
constexpr uint8_t kAdxlAddress = 0x53U;
constexpr uint8_t kPins = 64U;

// Time each call takes on the board (72 MHz, see docs/firmware.md).
constexpr uint64_t kCallNs = 100U;               // a register access, millis(), digitalWrite()
constexpr uint64_t kAnalogReadNs = 10000U;       // 12 bits, hardware averaging of 4
constexpr uint64_t kI2cByteNs = 22500U;          // 9 bits at 400 kHz
constexpr uint64_t kI2cFrameNs = 5000U;          // start, stop
constexpr uint64_t kCoreStartupNs = 300000000U;  // ResetHandler's USB delays before setup()
constexpr uint64_t kCanFrameNs = 130000U;        // an unacknowledged attempt, about a frame at 1 Mbit/s

uint8_t mux_bit(uint8_t k) { return static_cast<uint8_t>(1U << k); }

// One life of the board: everything that a reset clears.
struct World {
  Bench* bench = nullptr;
  uint64_t until_us = 0U;
  uint64_t life_start_us = 0U;
  LifeRecord* record = nullptr;

  bool irq_enabled = true;
  int isr_depth = 0;
  bool hung = false;
  uint32_t idle_wakes = 0U;

  // Watchdog (WDOG, LPO 1 kHz).
  bool wdog_enabled = false;
  uint64_t wdog_timeout_ns = 0U;
  uint64_t wdog_last_ns = 0U;
  uint32_t wdog_seq = 0U;

  // Pins.
  uint16_t pin_value[kPins] = {};
  uint8_t read_bits = 10U;
  uint8_t write_bits = 8U;

  // Physics.
  std::unique_ptr<cbla::physics::ProtocellModel> protocell;
  std::unique_ptr<cbla::physics::IrModel> ir;
  std::unique_ptr<cbla::physics::TentacleModel> tentacles[3];
  uint64_t physics_ns = 0U;

  // I2C.
  uint8_t mux_mask = 0U;
  uint8_t adxl_regs[3][64] = {};
  uint8_t adxl_pointer[3] = {};
  bool accel_unplugged[3] = {};

  // EEPROM controller.
  uint64_t eeprom_busy_until_ns = 0U;
  bool eeprom_hung = false;

  // CAN controller.
  std::unique_ptr<cbla::simbus::SimBus> bus;
  int board_port = cbla::simbus::kInvalidPort;
  int peer_port = cbla::simbus::kInvalidPort;
  struct Mailbox {
    uint32_t id = 0U;
    uint8_t len = 0U;
    uint8_t data[8] = {};
    uint64_t loaded_ns = 0U;
  } mailbox[kMailboxes];
  int inflight_mb = -1;
  uint64_t next_attempt_ns = 0U;
  CAN_message_t fifo[kHardwareFifoDepth];
  uint8_t fifo_head = 0U, fifo_count = 0U;
  bool fifo_irq = false;
  void (*can_isr)(void) = nullptr;
  bool error_irq_pending = false;
  uint32_t tec = 0U, rec = 0U;
  bool bus_off = false;
  uint64_t bus_off_until_ns = 0U;
  bool alone = false;
  uint64_t alone_until_ns = 0U;
};

World* g_world = nullptr;

Bench& bench() { return *g_world->bench; }
uint64_t now_ns() { return g_world->bench->now_ns; }
uint64_t now_us() { return now_ns() / 1000U; }

void record_pin(uint8_t pin, uint16_t value, bool steady, bool reset) {
  Bench& b = bench();
  if (b.n_pins >= kMaxPinEvents) return;
  PinEvent& e = b.pins[b.n_pins++];
  e.t_us = now_us();
  e.pin = pin;
  e.value = value;
  e.steady = steady;
  e.reset = reset;
}

[[noreturn]] void end_life(ResetCause cause, bool warm) {
  World& w = *g_world;
  Bench& b = bench();
  // A reset returns every pin to an input: the gate pull-downs switch the
  // MOSFETs off.
  for (uint8_t p = 0; p < kPins; ++p) {
    if (w.pin_value[p] != 0U) record_pin(p, 0U, true, true);
  }
  const size_t n = static_cast<size_t>(__stop_cbla_noinit - __start_cbla_noinit);
  b.noinit_valid = warm && __start_cbla_noinit != nullptr && n <= kNoinitBytes;
  if (b.noinit_valid) std::memcpy(b.noinit, __start_cbla_noinit, n);
  w.record->end_us = now_us();
  w.record->ended_by = cause;
  b.next_cause = cause;
  _exit(0);
}

bool any_sma_on() {
  for (const auto& t : kSmaPins)
    for (uint8_t p : t)
      if (g_world->pin_value[p] != 0U) return true;
  return false;
}

void sync_physics() {
  World& w = *g_world;
  const uint64_t t = now_ns();
  if (t <= w.physics_ns) return;
  const float dt = static_cast<float>(t - w.physics_ns) * 1.0e-9f;
  const float ts = static_cast<float>(t) * 1.0e-9f;
  float dist = 0.0f;
  for (auto& m : w.tentacles) {
    m->update(ts, dt);
    dist += m->ir_disturbance_counts();
  }
  w.ir->set_disturbance_counts(dist);
  w.ir->update(ts, dt, nullptr);
  w.protocell->update(ts, dt, nullptr);
  w.physics_ns = t;
}

void service_interrupts();

// ------------------------------------------------------------ CAN controller

void try_transmit() {
  World& w = *g_world;
  if (w.inflight_mb >= 0 || w.bus_off) return;
  int best = -1;
  for (uint8_t mb = kFirstTxMailbox; mb < kMailboxes; ++mb) {
    if (FLEXCAN_get_code(can_mb_cs(mb).value_) != FLEXCAN_MB_CODE_TX_ONCE) continue;
    if (best < 0 || w.mailbox[mb].id < w.mailbox[best].id) best = mb;
  }
  if (best < 0) return;
  if (w.alone) {
    // No acknowledgement: the controller retransmits, TEC climbs by 8 per
    // attempt up to error passive (128), where an ACK error no longer
    // raises it (ISO 11898-1), so it never goes bus-off for this.
    if (now_ns() < w.next_attempt_ns) return;
    w.next_attempt_ns = now_ns() + kCanFrameNs;
    if (w.tec < 128U) w.tec += 8U;
    return;
  }
  bus::CanFrame f;
  f.id = w.mailbox[best].id;
  f.len = w.mailbox[best].len;
  std::memcpy(f.data, w.mailbox[best].data, f.len);
  if (w.bus->send(w.board_port, f)) w.inflight_mb = best;
}

void on_own_delivery() {
  World& w = *g_world;
  if (w.inflight_mb < 0) return;
  const int mb = w.inflight_mb;
  w.inflight_mb = -1;
  if (now_ns() - w.mailbox[mb].loaded_ns > 1000000000ULL) ++bench().stale_mailbox_sends;
  can_mb_cs(static_cast<uint8_t>(mb)).value_ = FLEXCAN_MB_CS_CODE(FLEXCAN_MB_CODE_TX_INACTIVE);
  if (w.tec > 0U) --w.tec;
}

void on_board_rx(const cbla::simbus::Delivery& d) {
  World& w = *g_world;
  if (w.bus_off) return;
  ++bench().frames_to_board;
  if (w.rec > 0U) --w.rec;
  if (w.fifo_count >= kHardwareFifoDepth) {
    can_iflag1().value_ |= FLEXCAN_IFLAG1_BUF7I;  // overflow: the frame is lost
    ++bench().fifo_overflows;
    return;
  }
  CAN_message_t& m = w.fifo[(w.fifo_head + w.fifo_count) % kHardwareFifoDepth];
  m = CAN_message_t{};
  m.id = d.frame.id;
  m.flags.extended = true;
  m.len = d.frame.len;
  std::memcpy(m.buf, d.frame.data, d.frame.len);
  m.mb = FIFO;
  ++w.fifo_count;
  can_iflag1().value_ |= FLEXCAN_IFLAG1_BUF5I;
  if (w.fifo_count >= 5U) can_iflag1().value_ |= FLEXCAN_IFLAG1_BUF6I;
}

void on_peer_rx(const cbla::simbus::Delivery& d) {
  Bench& b = bench();
  if (b.n_frames >= kMaxFrames) return;
  PeerFrame& p = b.frames[b.n_frames++];
  p.t_us = g_world->life_start_us + d.timestamp_us;
  p.id = d.frame.id;
  p.len = d.frame.len;
  std::memcpy(p.data, d.frame.data, d.frame.len);
}

// ------------------------------------------------------------ time

void run_action(Action& a) {
  World& w = *g_world;
  switch (a.kind) {
    case ActionKind::kPeerFrame: {
      bus::CanFrame f;
      f.id = a.id;
      f.len = a.len;
      std::memcpy(f.data, a.data, a.len);
      (void)w.bus->send(w.peer_port, f);
      break;
    }
    case ActionKind::kBusOff:
      w.bus_off = true;
      w.bus_off_until_ns = now_ns() + a.duration_us * 1000U;
      w.tec = 256U;
      can_esr1().value_ |= 0x4U;  // BOFFINT, latched
      w.error_irq_pending = true;
      w.fifo_count = 0U;
      break;
    case ActionKind::kAlone:
      w.alone = true;
      w.alone_until_ns = now_ns() + a.duration_us * 1000U;
      break;
    case ActionKind::kEepromHang: w.eeprom_hung = true; break;
    case ActionKind::kAccelUnplugged:
      if (a.arg < 3U) w.accel_unplugged[a.arg] = true;
      break;
    case ActionKind::kPowerCycle:
      bench().now_ns += a.duration_us * 1000U;  // off for that long
      end_life(ResetCause::kPowerOn, false);
    default: break;  // the others run in the main context (spend)
  }
}

bool main_context_action(const Action& a) {
  return a.kind == ActionKind::kStall || a.kind == ActionKind::kStallIrqOff || a.kind == ActionKind::kHang ||
         a.kind == ActionKind::kHangWhenSmaOn || a.kind == ActionKind::kFault || a.kind == ActionKind::kFaultWhenSmaOn;
}

void spend(uint64_t ns);

void run_main_context_actions() {
  World& w = *g_world;
  if (w.isr_depth > 0) return;
  Bench& b = bench();
  for (uint32_t i = 0; i < b.n_actions; ++i) {
    Action& a = b.actions[i];
    if (a.done || !main_context_action(a) || now_us() < a.at_us) continue;
    if ((a.kind == ActionKind::kHangWhenSmaOn || a.kind == ActionKind::kFaultWhenSmaOn) && !any_sma_on()) continue;
    a.done = true;
    switch (a.kind) {
      case ActionKind::kStall: spend(a.duration_us * 1000U); break;
      case ActionKind::kStallIrqOff: {
        const bool was = w.irq_enabled;
        w.irq_enabled = false;
        spend(a.duration_us * 1000U);
        w.irq_enabled = was;
        break;
      }
      case ActionKind::kHang:
      case ActionKind::kHangWhenSmaOn: w.hung = true; break;
      case ActionKind::kFault:
      case ActionKind::kFaultWhenSmaOn:
        hard_fault_isr();
        for (;;) spend(1000000U);  // a fault handler does not return
      default: break;
    }
  }
}

uint64_t next_wake_ns(uint64_t target) {
  World& w = *g_world;
  uint64_t next = target;
  const uint64_t bus_next = w.bus->next_event_us();
  if (bus_next != std::numeric_limits<uint64_t>::max()) {
    const uint64_t t = (w.life_start_us + bus_next) * 1000U;
    if (t < next) next = t;
  }
  if (w.wdog_enabled && w.wdog_last_ns + w.wdog_timeout_ns < next) next = w.wdog_last_ns + w.wdog_timeout_ns;
  if (w.bus_off && w.bus_off_until_ns < next) next = w.bus_off_until_ns;
  if (w.alone && w.alone_until_ns < next) next = w.alone_until_ns;
  if (w.alone && w.next_attempt_ns > now_ns() && w.next_attempt_ns < next) next = w.next_attempt_ns;
  const Bench& b = bench();
  for (uint32_t i = 0; i < b.n_actions; ++i) {
    const Action& a = b.actions[i];
    // Actions whose time has come but that wait (for the main context, for a
    // wire to switch on) are checked at every step anyway.
    if (!a.done && a.at_us * 1000U > now_ns() && a.at_us * 1000U < next) next = a.at_us * 1000U;
  }
  const uint64_t end = w.until_us * 1000U;
  if (end < next) next = end;
  return next > now_ns() ? next : now_ns();
}

// Advances board time by ns, running what happens meanwhile: the bus, the
// CAN interrupt (when enabled), the watchdog, the scripted actions.
void spend(uint64_t ns) {
  World& w = *g_world;
  Bench& b = bench();
  uint64_t target = now_ns() + ns;
  for (;;) {
    if (w.hung && w.isr_depth == 0) target = std::numeric_limits<uint64_t>::max();
    const uint64_t before = now_ns();
    uint64_t next = next_wake_ns(target);
    // Something due now that cannot happen yet (an action waiting for the
    // main context): time still moves on.
    if (next == before && before < target && ++w.idle_wakes > 4U) next = before + 1000U;
    if (next != before) w.idle_wakes = 0U;
    b.now_ns = next;
    // The bus in whole microseconds, rounded up (its events are).
    w.bus->advance_to((now_ns() + 999U) / 1000U - w.life_start_us);
    if (w.bus_off && now_ns() >= w.bus_off_until_ns) {
      w.bus_off = false;
      w.tec = 0U;
      w.error_irq_pending = true;
    }
    if (w.alone && now_ns() >= w.alone_until_ns) w.alone = false;
    try_transmit();
    for (uint32_t i = 0; i < b.n_actions; ++i) {
      Action& a = b.actions[i];
      if (a.done || main_context_action(a) || now_us() < a.at_us) continue;
      a.done = true;
      run_action(a);
    }
    if (w.wdog_enabled && now_ns() >= w.wdog_last_ns + w.wdog_timeout_ns) end_life(ResetCause::kWatchdog, true);
    if (now_us() >= w.until_us) end_life(ResetCause::kNone, true);
    service_interrupts();
    run_main_context_actions();
    if (now_ns() >= target) return;
  }
}

void service_interrupts() {
  World& w = *g_world;
  if (!w.irq_enabled || w.isr_depth > 0 || w.can_isr == nullptr) return;
  void (*vector)(void) = _VectorsRam[16 + IRQ_CAN_MESSAGE];
  if (vector == nullptr) return;
  for (int guard = 0; guard < 64 && ((w.fifo_irq && w.fifo_count > 0U) || w.error_irq_pending); ++guard) {
    w.error_irq_pending = false;
    ++w.isr_depth;
    vector();
    --w.isr_depth;
  }
}

void cost(uint64_t ns) { spend(ns); }

// ------------------------------------------------------------ register hooks

void wdog_refresh_hook(Reg32* r, uint32_t v) {
  World& w = *g_world;
  r->value_ = v;
  if (v == 0xA602U) {
    w.wdog_seq = 1U;
  } else if (v == 0xB480U && w.wdog_seq == 1U) {
    w.wdog_last_ns = now_ns();
    w.wdog_seq = 0U;
  } else {
    w.wdog_seq = 0U;  // a wrong sequence resets the board on the MK20
    end_life(ResetCause::kWatchdog, true);
  }
}

void wdog_ctrl_hook(Reg32* r, uint32_t v) {
  World& w = *g_world;
  r->value_ = v;
  CoreRegs& c = core_regs();
  w.wdog_enabled = (c.wdog_stctrlh.value_ & WDOG_STCTRLH_WDOGEN) != 0U;
  const uint64_t ticks = (static_cast<uint64_t>(c.wdog_tovalh.value_) << 16) | c.wdog_tovall.value_;
  w.wdog_timeout_ns = ticks * 1000000U;  // LPO 1 kHz, no prescaler
  w.wdog_last_ns = now_ns();
}

void aircr_hook(Reg32* r, uint32_t v) {
  r->value_ = v;
  if (v == 0x05FA0004U) end_life(ResetCause::kSoftware, true);  // VECTKEY | SYSRESETREQ
}

void esr1_hook(Reg32* r, uint32_t v) {
  // The latched flags (ERRINT, BOFFINT, RWRNINT, TWRNINT...) clear when 1 is written.
  constexpr uint32_t kW1c = 0x00030006U;
  r->value_ &= ~(v & kW1c);
}

void iflag_hook(Reg32* r, uint32_t v) { r->value_ &= ~v; }

void mb_cs_hook(Reg32* r, uint32_t v) {
  World& w = *g_world;
  for (uint8_t mb = 0; mb < kMailboxes; ++mb) {
    if (&can_mb_cs(mb) != r) continue;
    // Deactivating a mailbox whose frame is on the bus cannot stop it.
    if (w.inflight_mb == mb) return;
    r->value_ = v;
  }
}

struct CanRegs {
  Reg32 mb_cs[kMailboxes] = {Reg32(mb_cs_hook), Reg32(mb_cs_hook), Reg32(mb_cs_hook), Reg32(mb_cs_hook),
                             Reg32(mb_cs_hook), Reg32(mb_cs_hook), Reg32(mb_cs_hook), Reg32(mb_cs_hook),
                             Reg32(mb_cs_hook), Reg32(mb_cs_hook), Reg32(mb_cs_hook), Reg32(mb_cs_hook),
                             Reg32(mb_cs_hook), Reg32(mb_cs_hook), Reg32(mb_cs_hook), Reg32(mb_cs_hook)};
  Reg32 esr1{esr1_hook};
  Reg32 iflag1{iflag_hook};
};

CanRegs& can_regs() {
  static CanRegs r;
  return r;
}

// ------------------------------------------------------------ a life

void start_world(Bench* b, uint64_t until_us) {
  static World world;
  g_world = &world;
  World& w = world;
  w.bench = b;
  w.until_us = until_us;
  w.life_start_us = b->now_ns / 1000U;
  w.record = &b->life[b->lives < 16U ? b->lives : 15U];
  *w.record = LifeRecord{};
  w.record->start_us = w.life_start_us;
  ++b->lives;
  w.physics_ns = b->now_ns;
  const uint64_t seed = b->seed * 1000U + b->lives;
  w.protocell = std::make_unique<cbla::physics::ProtocellModel>(cbla::physics::ProtocellParams{}, seed);
  w.ir = std::make_unique<cbla::physics::IrModel>(cbla::physics::IrParams{}, seed + 1U);
  for (uint8_t k = 0; k < 3U; ++k)
    w.tentacles[k] = std::make_unique<cbla::physics::TentacleModel>(cbla::physics::TentacleParams{}, seed + 2U + k);
  w.bus = std::make_unique<cbla::simbus::SimBus>();
  w.board_port = w.bus->attach("board", 2U, 0U);
  w.peer_port = w.bus->attach("peer", 256U, 0U);
  w.bus->set_rx_callback(w.board_port, on_board_rx);
  w.bus->set_rx_callback(w.peer_port, on_peer_rx);
  (void)w.bus->add_listener([](const cbla::simbus::Delivery& d) {
    if (d.src_port == g_world->board_port) on_own_delivery();
  });
  for (uint8_t mb = 0; mb < kMailboxes; ++mb) can_mb_cs(mb).value_ = 0U;

  CoreRegs& c = core_regs();
  c.wdog_stctrlh = Reg32(wdog_ctrl_hook);
  c.wdog_tovalh = Reg32(wdog_ctrl_hook);
  c.wdog_tovall = Reg32(wdog_ctrl_hook);
  c.wdog_presc = Reg32(wdog_ctrl_hook);
  c.wdog_refresh = Reg32(wdog_refresh_hook);
  c.scb_aircr = Reg32(aircr_hook);
  c.rcm_srs0.value_ = b->next_cause == ResetCause::kWatchdog  ? RCM_SRS0_WDOG
                      : b->next_cause == ResetCause::kPowerOn ? RCM_SRS0_POR
                                                              : 0U;
  c.rcm_srs1.value_ = b->next_cause == ResetCause::kSoftware ? RCM_SRS1_SW : 0U;

  // RAM that is not initialised: .noinit keeps its content over a warm
  // reset and is garbage after a power-on.
  const size_t n = static_cast<size_t>(__stop_cbla_noinit - __start_cbla_noinit);
  if (__start_cbla_noinit != nullptr && n <= kNoinitBytes) {
    if (b->noinit_valid)
      std::memcpy(__start_cbla_noinit, b->noinit, n);
    else
      for (size_t i = 0; i < n; ++i) __start_cbla_noinit[i] = static_cast<uint8_t>(0xA5U ^ (i * 37U) ^ b->lives);
  }
  b->noinit_valid = false;
}

[[noreturn]] void life(Bench* b, uint64_t until_us) {
  start_world(b, until_us);
  World& w = *g_world;
  // ResetHandler: the watchdog is unlocked and the sketch's hook runs,
  // then the core initialises and waits for USB before calling setup().
  startup_early_hook();
  spend(kCoreStartupNs);
  setup();
  w.record->setup_done_us = now_us();
  for (;;) {
    loop();
    ++w.record->loop_passes;
    spend(b->loop_pass_us * 1000U);
  }
}

}  // namespace

// ------------------------------------------------------------ Arduino API

CoreRegs& core_regs() {
  static CoreRegs r;
  return r;
}

uint32_t cycle_count() { return static_cast<uint32_t>(now_ns() * (F_CPU / 1000000U) / 1000U); }

Reg32& can_mb_cs(uint8_t mb) { return can_regs().mb_cs[mb < kMailboxes ? mb : 0U]; }
Reg32& can_esr1() {
  World& w = *g_world;
  Reg32& r = can_regs().esr1;
  r.value_ = (r.value_ & ~0x30U) | (w.bus_off ? 0x20U : (w.tec >= 128U || w.rec >= 128U ? 0x10U : 0U));
  return r;
}
Reg32& can_iflag1() { return can_regs().iflag1; }
uint32_t can_ecr() {
  World& w = *g_world;
  const uint32_t tec = w.tec > 255U ? 255U : w.tec;
  return tec | ((w.rec > 255U ? 255U : w.rec) << 8);
}

void can_reset_controller() {
  World& w = *g_world;
  for (uint8_t mb = 0; mb < kMailboxes; ++mb)
    can_mb_cs(mb).value_ = mb >= kFirstTxMailbox ? FLEXCAN_MB_CS_CODE(FLEXCAN_MB_CODE_TX_INACTIVE) : 0U;
  w.inflight_mb = -1;
  w.fifo_count = 0U;
  can_iflag1().value_ = 0U;
  w.tec = 0U;
  w.rec = 0U;
}

void can_enable_fifo_interrupt(bool on, void (*isr)(void)) {
  g_world->fifo_irq = on;
  g_world->can_isr = isr;
}

bool can_load_mailbox(uint8_t mb, uint32_t id, bool /*extended*/, uint8_t len, const uint8_t* data) {
  World& w = *g_world;
  if (mb < kFirstTxMailbox || mb >= kMailboxes) return false;
  if (FLEXCAN_get_code(can_mb_cs(mb).value_) != FLEXCAN_MB_CODE_TX_INACTIVE) return false;
  w.mailbox[mb].id = id;
  w.mailbox[mb].len = len > 8U ? 8U : len;
  std::memcpy(w.mailbox[mb].data, data, w.mailbox[mb].len);
  w.mailbox[mb].loaded_ns = now_ns();
  can_mb_cs(mb).value_ = FLEXCAN_MB_CS_CODE(FLEXCAN_MB_CODE_TX_ONCE);
  cost(kCallNs);
  return true;
}

bool can_fifo_pop(CAN_message_t* out) {
  World& w = *g_world;
  if (w.fifo_count == 0U) return false;
  *out = w.fifo[w.fifo_head];
  w.fifo_head = static_cast<uint8_t>((w.fifo_head + 1U) % kHardwareFifoDepth);
  --w.fifo_count;
  if (w.fifo_count == 0U) can_iflag1().value_ &= ~FLEXCAN_IFLAG1_BUF5I;
  if (w.fifo_count < 5U) can_iflag1().value_ &= ~FLEXCAN_IFLAG1_BUF6I;
  return true;
}

void note_callback_in_isr() { ++bench().callbacks_in_isr; }
void note_ring_drop() { ++bench().ring_drops; }
bool in_isr() { return g_world->isr_depth > 0; }

}  // namespace teensy_standin

using teensy_standin::cost;
using teensy_standin::g_world;
using teensy_standin::now_ns;

void pinMode(uint8_t, uint8_t) { cost(teensy_standin::kCallNs); }

void digitalWrite(uint8_t pin, uint8_t value) {
  cost(teensy_standin::kCallNs);
  if (pin >= teensy_standin::kPins) return;
  const uint16_t v = value != 0U ? 1U : 0U;
  if (g_world->pin_value[pin] != v) {
    g_world->pin_value[pin] = v;
    teensy_standin::record_pin(pin, v, true, false);
  }
}

uint8_t digitalRead(uint8_t pin) { return pin < teensy_standin::kPins && g_world->pin_value[pin] != 0U ? 1U : 0U; }

void analogReadResolution(unsigned int bits) { g_world->read_bits = static_cast<uint8_t>(bits); }
void analogReadAveraging(unsigned int) {}
void analogWriteResolution(uint32_t bits) { g_world->write_bits = static_cast<uint8_t>(bits); }
void analogWriteFrequency(uint8_t, float) {}

int analogRead(uint8_t pin) {
  teensy_standin::sync_physics();
  teensy_standin::World& w = *g_world;
  int counts = 0;
  if (pin == teensy_standin::kLightPin) counts = w.protocell->read_counts();
  if (pin == teensy_standin::kIrPin) counts = w.ir->read_counts();
  cost(teensy_standin::kAnalogReadNs);
  return w.read_bits >= 12U ? counts : counts >> (12U - w.read_bits);
}

void analogWrite(uint8_t pin, int value) {
  teensy_standin::World& w = *g_world;
  cost(teensy_standin::kCallNs);
  if (pin >= teensy_standin::kPins) return;
  const int max = 1 << w.write_bits;
  // As the core: <= 0 drives the pin low, >= 2^bits high, else PWM.
  const uint16_t v = static_cast<uint16_t>(value <= 0 ? 0 : (value >= max ? 4096 : (value << (12 - w.write_bits))));
  const bool steady = value <= 0 || value >= max;
  teensy_standin::sync_physics();
  if (w.pin_value[pin] != v) {
    w.pin_value[pin] = v;
    teensy_standin::record_pin(pin, v, steady, false);
  }
  const float duty = static_cast<float>(v) / 4096.0f;
  if (pin == teensy_standin::kLedPin) w.protocell->set_duty(duty * 100.0f);
  for (uint8_t k = 0; k < 3U; ++k) {
    const uint8_t l = teensy_standin::kSmaPins[k][0], r = teensy_standin::kSmaPins[k][1];
    if (pin == l || pin == r)
      w.tentacles[k]->set_drive(static_cast<float>(w.pin_value[l]) / 4096.0f,
                                static_cast<float>(w.pin_value[r]) / 4096.0f);
  }
}

uint32_t millis(void) {
  cost(teensy_standin::kCallNs);
  return static_cast<uint32_t>(now_ns() / 1000000U);
}

uint32_t micros(void) {
  cost(teensy_standin::kCallNs);
  return static_cast<uint32_t>(now_ns() / 1000U);  // wraps after 71.6 min, as the core's
}

void delay(uint32_t ms) { cost(static_cast<uint64_t>(ms) * 1000000U); }
void delayMicroseconds(uint32_t us) { cost(static_cast<uint64_t>(us) * 1000U); }

void noInterrupts(void) { g_world->irq_enabled = false; }
void interrupts(void) {
  g_world->irq_enabled = true;
  teensy_standin::service_interrupts();
}

// The core's fault handler: spins (polling USB) until the watchdog resets.
extern "C" __attribute__((weak)) void hard_fault_isr(void) {
  for (;;) cost(1000000U);
}

// ------------------------------------------------------------ FlexCAN_T4

namespace {
teensy_standin::FlexCanCore* g_can0 = nullptr;
void flexcan_isr_can0() {
  if (g_can0 != nullptr) g_can0->interrupt();
}
}  // namespace

__attribute__((weak)) void ext_output1(const CAN_message_t&) {}

namespace teensy_standin {

void FlexCanCore::begin() {
  g_can0 = this;
  can_reset_controller();
  _VectorsRam[16 + IRQ_CAN_MESSAGE] = flexcan_isr_can0;
  can_enable_fifo_interrupt(false, flexcan_isr_can0);
  cost(20000U);  // freeze mode, soft reset
}

void FlexCanCore::enable_fifo_interrupt(bool on) { can_enable_fifo_interrupt(on, flexcan_isr_can0); }

void FlexCanCore::callbacks(const CAN_message_t& m) {
  if (handler_ == nullptr) return;
  if (in_isr()) note_callback_in_isr();
  handler_(m);
}

void FlexCanCore::queue_rx(const CAN_message_t& m) {
  if (!events_used_) {  // the library calls the callback from its interrupt until events() runs
    callbacks(m);
    return;
  }
  if (ring_count_ >= ring_capacity_) {  // full: the circular buffer overwrites its oldest
    ring_head_ = static_cast<uint16_t>((ring_head_ + 1U) % ring_capacity_);
    --ring_count_;
    note_ring_drop();
  }
  ring_[(ring_head_ + ring_count_) % ring_capacity_] = m;
  ++ring_count_;
}

uint64_t FlexCanCore::events() {
  events_used_ = true;
  cost(kCallNs);
  if (ring_count_ > 0U) {
    const CAN_message_t m = ring_[ring_head_];
    ring_head_ = static_cast<uint16_t>((ring_head_ + 1U) % ring_capacity_);
    --ring_count_;
    callbacks(m);
  }
  return static_cast<uint64_t>(ring_count_) << 12;
}

int FlexCanCore::write(uint8_t mb, const CAN_message_t& msg) {
  if (mb < kFirstTxMailbox || mb >= kMailboxes) return 0;
  return can_load_mailbox(mb, msg.id, msg.flags.extended, msg.len, msg.buf) ? 1 : 0;
}

bool FlexCanCore::error(CAN_error_t* err) {
  if (history_count_ == 0U) return false;
  err->ESR1 = esr1_history_[history_head_];
  err->ECR = ecr_history_[history_head_];
  history_head_ = static_cast<uint16_t>((history_head_ + 1U) % kErrorHistory);
  --history_count_;
  err->TX_ERR_COUNTER = static_cast<uint8_t>(err->ECR & 0xFFU);
  err->RX_ERR_COUNTER = static_cast<uint8_t>(err->ECR >> 8);
  return true;
}

void FlexCanCore::interrupt() {
  CAN_message_t m;
  if (can_fifo_pop(&m)) {
    can_iflag1() = FLEXCAN_IFLAG1_BUF7I & can_iflag1();  // the library clears the overflow flag
    ext_output1(m);
    queue_rx(m);
  }
  Reg32& esr1 = can_esr1();
  const uint32_t v = esr1;
  if ((last_esr1_ & 0x7FFBFU) != (v & 0x7FFBFU) && history_count_ < kErrorHistory) {
    const uint16_t at = static_cast<uint16_t>((history_head_ + history_count_) % kErrorHistory);
    esr1_history_[at] = v;
    ecr_history_[at] = static_cast<uint16_t>(can_ecr());
    ++history_count_;
    last_esr1_ = v;
  }
  esr1 |= v;  // clears the latched flags
}

}  // namespace teensy_standin

// ------------------------------------------------------------ Wire

void TwoWire::begin() {}
void TwoWire::setClock(uint32_t hz) { clock_hz_ = hz; }
void TwoWire::beginTransmission(uint8_t address) {
  address_ = address;
  tx_len_ = 0U;
}
size_t TwoWire::write(uint8_t data) {
  if (tx_len_ >= sizeof(tx_)) return 0U;
  tx_[tx_len_++] = data;
  return 1U;
}

namespace {
// The one ADXL345 the mux lets through, or -1.
int selected_adxl() {
  teensy_standin::World& w = *g_world;
  int found = -1;
  for (uint8_t k = 0; k < 3U; ++k) {
    if ((w.mux_mask & teensy_standin::mux_bit(k)) == 0U) continue;
    if (!w.bench->accel_present[k] || w.accel_unplugged[k]) continue;
    if (found >= 0) return -1;  // two parts answering at once: garbage, treat as no answer
    found = k;
  }
  return found;
}
}  // namespace

uint8_t TwoWire::endTransmission(uint8_t) {
  teensy_standin::World& w = *g_world;
  cost(teensy_standin::kI2cFrameNs + teensy_standin::kI2cByteNs * (1U + tx_len_));
  if (address_ == teensy_standin::kMuxAddress) {
    if (tx_len_ >= 1U) w.mux_mask = tx_[0];
    return 0U;
  }
  if (address_ != teensy_standin::kAdxlAddress) return 2U;
  const int k = selected_adxl();
  if (k < 0) return 2U;  // address NACK
  if (tx_len_ >= 1U) w.adxl_pointer[k] = tx_[0] & 0x3FU;
  if (tx_len_ >= 2U) w.adxl_regs[k][tx_[0] & 0x3FU] = tx_[1];
  if (tx_len_ >= 2U && tx_[0] == 0x2CU) w.bench->adxl_bw_rate[k] = tx_[1];
  return 0U;
}

uint8_t TwoWire::requestFrom(uint8_t address, uint8_t quantity, uint8_t) {
  teensy_standin::World& w = *g_world;
  rx_len_ = rx_pos_ = 0U;
  cost(teensy_standin::kI2cFrameNs + teensy_standin::kI2cByteNs * (1U + quantity));
  if (address != teensy_standin::kAdxlAddress) return 0U;
  const int k = selected_adxl();
  if (k < 0 || quantity > sizeof(rx_)) return 0U;
  uint8_t regs[64];
  std::memcpy(regs, w.adxl_regs[k], sizeof(regs));
  regs[0x00] = 0xE5U;
  teensy_standin::sync_physics();
  const cbla::physics::AccelCounts a = w.tentacles[k]->read_accel();
  const int16_t xyz[3] = {a.x, a.y, a.z};
  for (uint8_t i = 0; i < 3U; ++i) {
    regs[0x32 + 2 * i] = static_cast<uint8_t>(static_cast<uint16_t>(xyz[i]) & 0xFFU);
    regs[0x33 + 2 * i] = static_cast<uint8_t>(static_cast<uint16_t>(xyz[i]) >> 8);
  }
  for (uint8_t i = 0; i < quantity; ++i) rx_[i] = regs[(w.adxl_pointer[k] + i) & 0x3FU];
  rx_len_ = quantity;
  return quantity;
}

int TwoWire::available() { return rx_len_ - rx_pos_; }
int TwoWire::read() { return rx_pos_ < rx_len_ ? rx_[rx_pos_++] : -1; }

// ------------------------------------------------------------ EEPROM

namespace {
bool eeprom_ready() {
  const teensy_standin::World& w = *g_world;
  return !w.eeprom_hung && now_ns() >= w.eeprom_busy_until_ns;
}
// The core's flexram_wait(): no timeout.
void flexram_wait() {
  const uint64_t t0 = now_ns();
  while (!eeprom_ready()) {
    const uint64_t until = g_world->eeprom_busy_until_ns;
    cost(g_world->eeprom_hung || until <= now_ns() ? 1000000U : until - now_ns());
  }
  const uint64_t waited = (now_ns() - t0) / 1000U;
  if (waited > g_world->bench->longest_eeprom_wait_us) g_world->bench->longest_eeprom_wait_us = waited;
}
void write_piece(uint32_t offset, const uint8_t* src, uint32_t n) {
  uint8_t* e = g_world->bench->eeprom;
  if (std::memcmp(e + offset, src, n) == 0) return;  // unchanged: not written
  std::memcpy(e + offset, src, n);
  ++g_world->bench->eeprom_pieces_written;
  g_world->eeprom_busy_until_ns = now_ns() + g_world->bench->eeprom_write_busy_us * 1000U;
  flexram_wait();
}
}  // namespace

extern "C" {

uint8_t eeprom_read_byte(const uint8_t* addr) {
  const uintptr_t o = reinterpret_cast<uintptr_t>(addr);
  return o < teensy_standin::kEepromBytes ? g_world->bench->eeprom[o] : 0U;
}

void eeprom_read_block(void* buf, const void* addr, uint32_t len) {
  uintptr_t o = reinterpret_cast<uintptr_t>(addr);
  uint8_t* d = static_cast<uint8_t*>(buf);
  cost(teensy_standin::kCallNs * len / 8U);
  for (uint32_t i = 0; i < len && o < teensy_standin::kEepromBytes; ++i, ++o) d[i] = g_world->bench->eeprom[o];
}

void eeprom_write_byte(uint8_t* addr, uint8_t value) {
  const uintptr_t o = reinterpret_cast<uintptr_t>(addr);
  if (o < teensy_standin::kEepromBytes) write_piece(static_cast<uint32_t>(o), &value, 1U);
}

void eeprom_write_word(uint16_t* addr, uint16_t value) {
  const uintptr_t o = reinterpret_cast<uintptr_t>(addr);
  const uint8_t b[2] = {static_cast<uint8_t>(value & 0xFFU), static_cast<uint8_t>(value >> 8)};
  if (o + 1U < teensy_standin::kEepromBytes) write_piece(static_cast<uint32_t>(o), b, 2U);
}

void eeprom_write_block(const void* buf, void* addr, uint32_t len) {
  uint32_t o = static_cast<uint32_t>(reinterpret_cast<uintptr_t>(addr));
  const uint8_t* s = static_cast<const uint8_t*>(buf);
  if (o >= teensy_standin::kEepromBytes) return;
  if (o + len > teensy_standin::kEepromBytes) len = static_cast<uint32_t>(teensy_standin::kEepromBytes) - o;
  // The core's pieces: aligned 32 bits, else aligned 16, else 8.
  while (len > 0U) {
    const uint32_t lsb = o & 3U;
    const uint32_t n = (lsb == 0U && len >= 4U) ? 4U : ((lsb == 0U || lsb == 2U) && len >= 2U) ? 2U : 1U;
    write_piece(o, s, n);
    o += n;
    s += n;
    len -= n;
  }
}

int eeprom_is_ready(void) {
  cost(teensy_standin::kCallNs);
  return eeprom_ready() ? 1 : 0;
}

}  // extern "C"

// ------------------------------------------------------------ the bench

namespace teensy_standin {

void Bench::add_peer_frame(uint64_t at, uint32_t frame_id, const uint8_t* bytes, uint8_t n) {
  Action a;
  a.kind = ActionKind::kPeerFrame;
  a.at_us = at;
  a.id = frame_id;
  a.len = n > 8U ? 8U : n;
  std::memcpy(a.data, bytes, a.len);
  add(a);
}

Bench* bench_create() {
  void* p = mmap(nullptr, sizeof(Bench), PROT_READ | PROT_WRITE, MAP_SHARED | MAP_ANONYMOUS, -1, 0);
  if (p == MAP_FAILED) return nullptr;
  return new (p) Bench();
}

void bench_destroy(Bench* b) {
  if (b == nullptr) return;
  b->~Bench();
  munmap(b, sizeof(Bench));
}

void erase_eeprom(Bench* b) { std::memset(b->eeprom, 0xFF, sizeof(b->eeprom)); }

bool run(Bench* b, uint64_t until_us) {
  std::fflush(nullptr);
  while (b->now_ns / 1000U < until_us) {
    if (b->lives >= 16U) {
      std::snprintf(b->failure, sizeof(b->failure), "more than 16 lives (a reset loop)");
      return false;
    }
    const pid_t pid = fork();
    if (pid < 0) {
      std::snprintf(b->failure, sizeof(b->failure), "fork failed");
      return false;
    }
    if (pid == 0) life(b, until_us);
    int status = 0;
    if (waitpid(pid, &status, 0) != pid || !WIFEXITED(status) || WEXITSTATUS(status) != 0) {
      std::snprintf(b->failure, sizeof(b->failure), "board process ended abnormally (status %d)", status);
      return false;
    }
    if (b->lives > 0U && b->life[b->lives - 1U].ended_by == ResetCause::kNone) break;
  }
  return true;
}

uint64_t first_pin_change(const Bench& b, uint8_t pin, bool on, uint64_t from_us) {
  for (uint32_t i = 0; i < b.n_pins; ++i) {
    const PinEvent& e = b.pins[i];
    if (e.pin == pin && e.t_us >= from_us && (e.value != 0U) == on) return e.t_us;
  }
  return std::numeric_limits<uint64_t>::max();
}

uint16_t pin_value_at(const Bench& b, uint8_t pin, uint64_t t_us) {
  uint16_t v = 0U;
  for (uint32_t i = 0; i < b.n_pins && b.pins[i].t_us <= t_us; ++i)
    if (b.pins[i].pin == pin) v = b.pins[i].value;
  return v;
}

}  // namespace teensy_standin
