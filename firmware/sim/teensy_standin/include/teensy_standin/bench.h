// The test bench of the native stand-in: one Teensy board running the real
// entry point (firmware/src: setup(), loop()) against the stand-in of the
// Teensy API, with the simulator's physics behind its pins and the
// simulated CAN bus behind FlexCAN_T4, plus a peer on that bus that the test
// scripts.
//
// A reset loses the board's RAM as a real one does: every life of the board
// (power-on or reset to the next reset or the end of the run) runs in a
// child process forked from the test, whose copy of the firmware's globals
// is still as the static initialisers left it. What outlives a reset sits in
// Bench, in memory shared with the child: the EEPROM, the clock, the
// .noinit section after a warm reset, the reset cause, and what the test
// observes (pin changes, the frames the peer received, counters).
#pragma once
#include <stddef.h>
#include <stdint.h>

namespace teensy_standin {

constexpr size_t kEepromBytes = 2048U;
constexpr size_t kMaxActions = 2048U;
constexpr size_t kMaxPinEvents = 32768U;
constexpr size_t kMaxFrames = 16384U;
constexpr size_t kNoinitBytes = 1024U;

enum class ActionKind : uint8_t {
  kPeerFrame,       // the peer sends `frame` (queued on the bus at `at_us`)
  kStall,           // the loop pass running at at_us takes `duration_us` longer (a long tick)
  kStallIrqOff,     // the same with interrupts disabled (the hardware FIFO fills)
  kHang,            // the firmware stops refreshing anything from at_us on (until the watchdog)
  kHangWhenSmaOn,   // kHang, at the first instant after at_us an SMA wire is on
  kFault,           // a hard fault at at_us (the handler the firmware installed runs)
  kFaultWhenSmaOn,  // kFault, at the first instant after at_us an SMA wire is on
  kBusOff,          // the controller is bus-off for duration_us (BOFFINT latched)
  kAlone,           // from at_us for duration_us no node acknowledges: frames stay in their mailboxes
  kEepromHang,      // from at_us the EEPROM controller never becomes ready again
  kPowerCycle,      // power off at at_us (cold: RAM and .noinit lost), back after duration_us
  kAccelUnplugged,  // tentacle `arg` stops answering on I2C from at_us
};

struct Action {
  ActionKind kind = ActionKind::kPeerFrame;
  uint64_t at_us = 0U;
  uint64_t duration_us = 0U;
  uint32_t id = 0U;  // kPeerFrame: 29-bit identifier
  uint8_t len = 0U;
  uint8_t data[8] = {};
  uint8_t arg = 0U;
  bool done = false;
};

enum class ResetCause : uint8_t { kNone, kPowerOn, kWatchdog, kSoftware };

struct PinEvent {
  uint64_t t_us = 0U;
  uint8_t pin = 0U;
  uint16_t value = 0U;  // analogWrite value (0..4096) or digital level (0/1)
  bool steady = false;  // the pin is a steady level, not PWM (0, or >= 4096 at 12 bits)
  bool reset = false;   // the pin fell with a reset
};

struct PeerFrame {
  uint64_t t_us = 0U;  // delivery at the peer
  uint32_t id = 0U;
  uint8_t len = 0U;
  uint8_t data[8] = {};
};

struct LifeRecord {
  uint64_t start_us = 0U;
  uint64_t end_us = 0U;
  uint64_t setup_done_us = 0U;  // 0: setup() never returned
  ResetCause ended_by = ResetCause::kNone;
  uint32_t loop_passes = 0U;
};

struct Bench {
  // Set by the test before run().
  uint8_t eeprom[kEepromBytes] = {};
  Action actions[kMaxActions] = {};
  uint32_t n_actions = 0U;
  uint64_t loop_pass_us = 20U;           // CPU time of one loop() pass besides the calls it makes
  uint64_t eeprom_write_busy_us = 200U;  // EEERDY low per written piece (K20: ~0.1-1.5 ms)
  bool accel_present[3] = {true, true, true};
  uint64_t seed = 1U;

  // Kept across lives.
  uint64_t now_ns = 0U;
  ResetCause next_cause = ResetCause::kPowerOn;
  uint8_t noinit[kNoinitBytes] = {};
  bool noinit_valid = false;
  uint32_t lives = 0U;
  LifeRecord life[16] = {};

  // Observations.
  PinEvent pins[kMaxPinEvents] = {};
  uint32_t n_pins = 0U;
  PeerFrame frames[kMaxFrames] = {};
  uint32_t n_frames = 0U;
  uint32_t callbacks_in_isr = 0U;  // onReceive callbacks run inside the interrupt
  uint32_t ring_drops = 0U;        // frames the full RX ring dropped
  uint32_t fifo_overflows = 0U;    // frames the full hardware FIFO lost
  uint32_t frames_to_board = 0U;   // frames the board's controller received
  uint32_t eeprom_pieces_written = 0U;
  uint64_t longest_eeprom_wait_us = 0U;
  uint32_t stale_mailbox_sends = 0U;  // frames sent more than 1 s after they were loaded
  uint8_t adxl_bw_rate[3] = {};       // last BW_RATE (0x2C) written to each ADXL345
  char failure[160] = {};             // the child could not run (message)

  void add(const Action& a) {
    if (n_actions < kMaxActions) actions[n_actions++] = a;
  }
  void add_peer_frame(uint64_t at_us, uint32_t id, const uint8_t* data, uint8_t len);
};

// Allocates a Bench in memory shared with the child processes (zeroed
// EEPROM is not erased EEPROM: erase_eeprom() gives the 0xFF of a new chip).
Bench* bench_create();
void bench_destroy(Bench* b);
void erase_eeprom(Bench* b);

// Runs the board from its current state until board time until_us, life
// after life (each reset starts a new child). False with b->failure set
// if a child could not run.
bool run(Bench* b, uint64_t until_us);

// Helpers over the observations.
// Time of the first pin event of `pin` at or after from_us with a value
// matching on (value > 0) / off (value == 0); UINT64_MAX if none.
uint64_t first_pin_change(const Bench& b, uint8_t pin, bool on, uint64_t from_us);
// The pin's value at t_us (last event at or before it).
uint16_t pin_value_at(const Bench& b, uint8_t pin, uint64_t t_us);

}  // namespace teensy_standin
