// The Teensy entry point (firmware/src: setup(), loop(), TeensyHal, the
// EEPROM store) run natively on the stand-in of the Teensy API
// (firmware/sim/teensy_standin): the simulator's physics behind the pins,
// the simulated bus behind FlexCAN_T4, a peer on the bus that the test
// scripts. Every board life runs in its own process, so a reset loses RAM
// (teensy_standin/bench.h).
#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <limits>
#include <vector>

#include "bus/can_id.h"
#include "bus/messages.h"
#include "bus/transfer.h"
#include "cbla/param_ids.h"
#include "teensy_standin/bench.h"

namespace {

using teensy_standin::Action;
using teensy_standin::ActionKind;
using teensy_standin::Bench;
using teensy_standin::ResetCause;

constexpr uint8_t kBoard = 5U;  // the suite's flash-time id (firmware_main.cpp)
constexpr uint8_t kPeer = 9U;
constexpr uint8_t kStatusLed = 13U;
constexpr uint8_t kSmaPins[6] = {6, 9, 10, 20, 22, 23};
constexpr uint64_t kS = 1000000U;
constexpr uint64_t kCooldownUs = 8U * kS;  // SafetyLimits::sma_min_cooldown_s

struct Received {
  uint64_t t_us = 0U;
  uint8_t source = 0U;
  uint8_t destination = 0U;
  bus::Message msg{};
};

// One board on the bench, with a peer that sends what the test queues.
class Rig {
 public:
  Rig() : b_(teensy_standin::bench_create()) {
    teensy_standin::erase_eeprom(b_);
    EXPECT_TRUE(q_.init(frames_.data(), static_cast<uint16_t>(frames_.size())));
    EXPECT_TRUE(sender_.init(&q_, kPeer));
  }
  ~Rig() { teensy_standin::bench_destroy(b_); }
  Rig(const Rig&) = delete;
  Rig& operator=(const Rig&) = delete;

  Bench& bench() { return *b_; }

  // The peer sends message m at t_us (its frames back to back).
  template <typename T>
  void send(uint64_t t_us, const T& m, uint8_t dest = kBoard) {
    ASSERT_TRUE(bus::send(sender_, dest, m));
    while (const bus::CanFrame* f = q_.peek()) {
      b_->add_peer_frame(t_us, f->id, f->data, f->len);
      (void)q_.pop();
    }
  }
  void ir_share(uint64_t t_us, uint8_t seq, uint16_t value = 300U) {
    cbla_IrShare m = cbla_IrShare_init_zero;
    m.value = value;
    m.seq = seq;
    send(t_us, m, 0U);
  }
  void act(ActionKind kind, uint64_t at_us, uint64_t duration_us = 0U, uint8_t arg = 0U) {
    Action a;
    a.kind = kind;
    a.at_us = at_us;
    a.duration_us = duration_us;
    a.arg = arg;
    b_->add(a);
  }

  void run(uint64_t until_us) {
    ASSERT_TRUE(teensy_standin::run(b_, until_us)) << b_->failure;
    decode();
  }

  // The board's messages the peer received, decoded.
  std::vector<Received> of(bus::Kind kind, uint64_t from_us = 0U, uint64_t to_us = UINT64_MAX) const {
    std::vector<Received> out;
    for (const Received& r : rx_)
      if (r.msg.kind == kind && r.source == kBoard && r.t_us >= from_us && r.t_us < to_us) out.push_back(r);
    return out;
  }
  // The last heartbeat before t_us.
  cbla_Heartbeat heartbeat_before(uint64_t t_us) const {
    cbla_Heartbeat h = cbla_Heartbeat_init_zero;
    bool found = false;
    for (const Received& r : of(bus::Kind::kHeartbeat, 0U, t_us)) {
      h = r.msg.heartbeat;
      found = true;
    }
    EXPECT_TRUE(found) << "no heartbeat before " << t_us;
    return h;
  }
  std::vector<cbla_FaultReport> faults(uint32_t code, uint64_t from_us = 0U) const {
    std::vector<cbla_FaultReport> out;
    for (const Received& r : of(bus::Kind::kFaultReport, from_us))
      if (r.msg.fault_report.code == code) out.push_back(r.msg.fault_report);
    return out;
  }
  uint64_t first_sma_on(uint64_t from_us) const {
    uint64_t t = UINT64_MAX;
    for (uint8_t p : kSmaPins) t = std::min(t, teensy_standin::first_pin_change(*b_, p, true, from_us));
    return t;
  }
  // Status LED on-intervals (start, length) that begin within [from, to).
  std::vector<std::pair<uint64_t, uint64_t>> led_pulses(uint64_t from_us, uint64_t to_us) const {
    std::vector<std::pair<uint64_t, uint64_t>> out;
    uint64_t on_at = UINT64_MAX;
    for (uint32_t i = 0; i < b_->n_pins; ++i) {
      const teensy_standin::PinEvent& e = b_->pins[i];
      if (e.pin != kStatusLed) continue;
      if (e.value != 0U) {
        on_at = e.t_us;
      } else if (on_at != UINT64_MAX) {
        if (on_at >= from_us && on_at < to_us) out.emplace_back(on_at, e.t_us - on_at);
        on_at = UINT64_MAX;
      }
    }
    return out;
  }

 private:
  void decode() {
    rx_.clear();
    std::vector<bus::RxSlot> slots(32);
    bus::Reassembler r;
    bus::RxConfig rc;
    rc.local_node_id = kPeer;
    rc.promiscuous = true;
    ASSERT_TRUE(r.init(slots.data(), static_cast<uint8_t>(slots.size()), rc));
    for (uint32_t i = 0; i < b_->n_frames; ++i) {
      const teensy_standin::PeerFrame& p = b_->frames[i];
      bus::CanFrame f;
      f.id = p.id;
      f.len = p.len;
      std::memcpy(f.data, p.data, p.len);
      bus::RxTransfer t;
      if (!r.push(f, static_cast<uint32_t>(p.t_us / 1000U), &t)) continue;
      Received x;
      x.t_us = p.t_us;
      x.source = t.id.source;
      x.destination = t.id.destination;
      if (bus::decode_transfer(t, &x.msg, &r)) rx_.push_back(x);
    }
  }

  Bench* b_;
  std::vector<bus::CanFrame> frames_ = std::vector<bus::CanFrame>(512);
  bus::TxQueue q_;
  bus::Sender sender_;
  std::vector<Received> rx_;
};

bool flag(const cbla_Heartbeat& h, uint32_t code) { return (h.fault_flags & (1U << code)) != 0U; }

float value_of(const cbla_ConfigReply& r, cbla::ParamId id) {
  for (pb_size_t i = 0; i < r.values_count; ++i)
    if (r.values[i].id == static_cast<uint8_t>(id)) return r.values[i].value;
  return -1.0f;
}

// ------------------------------------------------------------ boot and loop

TEST(EntryPoint, BootsAndRunsSixtySecondsOfBoardTime) {
  Rig rig;
  cbla_ConfigGet g = cbla_ConfigGet_init_zero;
  g.node = 0U;
  rig.send(20U * kS, g);
  rig.run(61U * kS);
  const Bench& b = rig.bench();
  ASSERT_EQ(b.lives, 1U);
  EXPECT_GT(b.life[0].setup_done_us, 300000U);  // after the core's start-up delays
  EXPECT_LT(b.life[0].setup_done_us, 400000U);
  EXPECT_GT(b.life[0].loop_passes, 100000U);
  // The bus service through FlexCAN_T4: 1 Hz heartbeats, 20 Hz IrShares, the reply.
  EXPECT_GE(rig.of(bus::Kind::kHeartbeat).size(), 60U);
  EXPECT_GE(rig.of(bus::Kind::kIrShare).size(), 60U * 20U - 20U);
  EXPECT_LE(rig.of(bus::Kind::kIrShare).size(), 61U * 20U);
  const auto replies = rig.of(bus::Kind::kConfigReply, 20U * kS);
  ASSERT_EQ(replies.size(), 1U);
  EXPECT_EQ(replies[0].destination, kPeer);
  EXPECT_LT(replies[0].t_us, 20U * kS + 50000U);
  EXPECT_GT(value_of(replies[0].msg.config_reply, cbla::ParamId::kSplitThreshold), 0.0f);
  const cbla_Heartbeat h = rig.heartbeat_before(61U * kS);
  EXPECT_EQ(h.step_overruns, 0U);
  EXPECT_GE(h.uptime_s, 59U);
  EXPECT_GT(h.max_step_time_us, 0U);
  EXPECT_EQ(h.fault_flags, 0U);
  // First boot: the identity (flash-time id 5) and the defaults are written.
  EXPECT_EQ(b.eeprom[0], 0x1AU);
  EXPECT_EQ(b.eeprom[1], 0xCBU);
  EXPECT_EQ(b.eeprom[5], kBoard);
  EXPECT_EQ(b.callbacks_in_isr, 0U);
}

TEST(EntryPoint, StatusLedShowsBootThenRunning) {
  Rig rig;
  rig.run(8U * kS);
  // Boot: 10 Hz flicker (50 ms on, 50 ms off) during the first 1.5 s.
  const auto boot = rig.led_pulses(400000U, 1400000U);
  ASSERT_GE(boot.size(), 9U);
  for (const auto& [t, len] : boot) {
    EXPECT_NEAR(static_cast<double>(len), 50000.0, 1000.0) << t;
  }
  // Running: a 100 ms flash each second.
  const auto run = rig.led_pulses(2U * kS, 8U * kS);
  ASSERT_EQ(run.size(), 6U);
  for (size_t i = 0; i < run.size(); ++i) {
    EXPECT_NEAR(static_cast<double>(run[i].second), 100000.0, 1000.0);
    if (i > 0U) {
      EXPECT_NEAR(static_cast<double>(run[i].first - run[i - 1U].first), 1.0e6, 1000.0);
    }
  }
}

TEST(EntryPoint, StatusLedDoubleFlashesOnAFault) {
  Rig rig;
  rig.act(ActionKind::kAccelUnplugged, 3U * kS, 0U, 1U);  // tentacle 2's accelerometer stops answering
  rig.run(8U * kS);
  EXPECT_FALSE(rig.faults(cbla_FaultCode_FAULT_SENSOR_TIMEOUT, 3U * kS).empty());
  const auto p = rig.led_pulses(5U * kS, 8U * kS);
  ASSERT_EQ(p.size(), 6U);  // two 100 ms flashes, 200 ms apart, each second
  for (size_t i = 0; i < p.size(); ++i) {
    EXPECT_NEAR(static_cast<double>(p[i].second), 100000.0, 1000.0);
    if (i % 2U == 1U) {
      EXPECT_NEAR(static_cast<double>(p[i].first - p[i - 1U].first), 200000.0, 1000.0);
    }
  }
}

// T11: Board::tick at every Protocell boundary, not on a 10 ms grid of its own.
TEST(EntryPoint, ProtocellPeriodIsFiftyMilliseconds) {
  Rig rig;
  cbla_TelemetryRate tr = cbla_TelemetryRate_init_zero;
  tr.node = 0U;
  tr.decimation = 1U;
  rig.send(1U * kS, tr);
  // Now and then a loop pass of 3 ms (an EEPROM word, an I2C retry...).
  for (uint64_t t = 1500000U; t < 6U * kS; t += 137000U) rig.act(ActionKind::kStall, t, 3000U);
  rig.run(6U * kS);
  const auto steps = rig.of(bus::Kind::kStepTelemetry, 2U * kS);
  std::vector<uint32_t> t;
  for (const Received& r : steps)
    if (r.msg.step_telemetry.node == 0U) t.push_back(r.msg.step_telemetry.t_ms);
  ASSERT_GE(t.size(), 70U);
  for (size_t i = 1; i < t.size(); ++i) {
    EXPECT_NEAR(static_cast<double>(t[i] - t[i - 1U]), 50.0, 4.0) << "step " << i;
  }
}

TEST(EntryPoint, LongLoopPassIsCountedAsOverrun) {
  Rig rig;
  rig.act(ActionKind::kStall, 5U * kS, 130000U);  // a 130 ms pass: two Protocell boundaries late
  rig.run(8U * kS);
  EXPECT_EQ(rig.heartbeat_before(5U * kS).step_overruns, 0U);
  EXPECT_GE(rig.heartbeat_before(8U * kS).step_overruns, 1U);
  EXPECT_GE(rig.heartbeat_before(8U * kS).max_step_time_us, 0U);
}

// ------------------------------------------------------------ EEPROM

TEST(EntryPoint, ConfigurationSurvivesAPowerCycle) {
  Rig rig;
  cbla_ConfigSet s = cbla_ConfigSet_init_zero;
  s.node = 0U;
  s.values_count = 1U;
  s.values[0].id = static_cast<uint8_t>(cbla::ParamId::kSplitThreshold);
  s.values[0].value = 33.0f;
  rig.send(3U * kS, s);
  rig.act(ActionKind::kPowerCycle, 6U * kS, 500000U);
  cbla_ConfigGet g = cbla_ConfigGet_init_zero;
  g.node = 0U;
  rig.send(9U * kS, g);
  rig.run(10U * kS);
  ASSERT_EQ(rig.bench().lives, 2U);
  const auto replies = rig.of(bus::Kind::kConfigReply);
  ASSERT_EQ(replies.size(), 2U);
  EXPECT_EQ(replies[0].msg.config_reply.reason, cbla_ReasonCode_REASON_OK);
  EXPECT_LT(replies[1].t_us, 9U * kS + 50000U);
  EXPECT_FLOAT_EQ(value_of(replies[1].msg.config_reply, cbla::ParamId::kSplitThreshold), 33.0f);
  const cbla_Heartbeat h = rig.heartbeat_before(10U * kS);
  EXPECT_EQ(h.fault_flags, 0U);
  EXPECT_EQ(h.store_writes, 2U);  // the first boot's defaults, then the set
}

// T4: content another sketch left is not this firmware's: replaced once,
// with the flash-time id, and not a fault at every boot.
TEST(EntryPoint, ForeignEepromIsReplacedWithTheFlashTimeId) {
  Rig rig;
  for (size_t i = 0; i < teensy_standin::kEepromBytes; ++i) rig.bench().eeprom[i] = static_cast<uint8_t>(i * 7U + 3U);
  rig.act(ActionKind::kPowerCycle, 4U * kS, 500000U);
  rig.run(8U * kS);
  ASSERT_EQ(rig.bench().lives, 2U);
  EXPECT_EQ(rig.bench().eeprom[0], 0x1AU);
  EXPECT_EQ(rig.bench().eeprom[5], kBoard);
  const cbla_Heartbeat second = rig.heartbeat_before(8U * kS);
  EXPECT_FALSE(flag(second, cbla_FaultCode_FAULT_CONFIG_CORRUPT));
  EXPECT_EQ(second.fault_flags, 0U);
  EXPECT_TRUE(rig.faults(cbla_FaultCode_FAULT_CONFIG_CORRUPT, 4U * kS).empty());
}

// T9: an EEPROM controller that never becomes ready costs bounded time,
// never a watchdog boot loop.
TEST(EntryPoint, HungEepromDoesNotBecomeABootLoop) {
  Rig rig;
  rig.act(ActionKind::kEepromHang, 0U);
  rig.run(6U * kS);
  EXPECT_EQ(rig.bench().lives, 1U);
  EXPECT_GE(rig.of(bus::Kind::kHeartbeat).size(), 4U);
  EXPECT_LT(rig.bench().life[0].setup_done_us, 600000U);
}

// ------------------------------------------------------------ T1

TEST(EntryPoint, FrameDuringSetupWaitsForTheLoop) {
  Rig rig;
  // ConfigGets every 0.5 ms through the whole of setup() (first boot: it
  // writes the EEPROM, several milliseconds).
  for (uint64_t t = 300000U; t < 330000U; t += 500U) {
    cbla_ConfigGet g = cbla_ConfigGet_init_zero;
    g.node = 0U;
    rig.send(t, g);
  }
  rig.run(2U * kS);
  const Bench& b = rig.bench();
  ASSERT_GT(b.life[0].setup_done_us, 302000U);
  EXPECT_EQ(b.callbacks_in_isr, 0U);
  // Every request the controller received after can_begin() is answered.
  size_t during_setup = 0;
  for (const Received& r : rig.of(bus::Kind::kConfigReply))
    if (r.t_us >= b.life[0].setup_done_us) ++during_setup;
  EXPECT_GE(during_setup, 2U);
}

// ------------------------------------------------------------ T2

TEST(EntryPoint, WatchdogResetWhileAWireIsOnKeepsItsCooldown) {
  Rig rig;
  rig.act(ActionKind::kHangWhenSmaOn, 0U);
  rig.run(45U * kS);
  const Bench& b = rig.bench();
  ASSERT_GE(b.lives, 2U);
  ASSERT_EQ(b.life[0].ended_by, ResetCause::kWatchdog);
  const uint64_t reset_at = b.life[0].end_us;
  const uint64_t on_again = rig.first_sma_on(reset_at + 1U);
  ASSERT_NE(on_again, UINT64_MAX) << "no wire switched on after the reset";
  EXPECT_GE(on_again, reset_at + kCooldownUs);
  EXPECT_FALSE(rig.faults(cbla_FaultCode_FAULT_WATCHDOG_RESET, reset_at).empty());
}

TEST(EntryPoint, FaultHandlerSwitchesEveryActuatorOffAtOnce) {
  Rig rig;
  rig.act(ActionKind::kFaultWhenSmaOn, 0U);
  rig.run(45U * kS);
  const Bench& b = rig.bench();
  ASSERT_GE(b.lives, 2U);
  uint64_t fault_at = 0U;
  for (uint32_t i = 0; i < b.n_actions; ++i)
    if (b.actions[i].kind == ActionKind::kFaultWhenSmaOn) {
      ASSERT_TRUE(b.actions[i].done);
    }
  // The fault happened when the first wire was on.
  fault_at = rig.first_sma_on(0U);
  ASSERT_NE(fault_at, UINT64_MAX);
  const uint64_t reset_at = b.life[0].end_us;
  EXPECT_LT(reset_at - fault_at, 1000U) << "the board went on with a wire on after a fault";
  for (uint8_t p : kSmaPins) {
    EXPECT_EQ(teensy_standin::pin_value_at(b, p, reset_at), 0U);
  }
  EXPECT_EQ(teensy_standin::pin_value_at(b, 5U, reset_at), 0U);  // the LED too
  EXPECT_GE(rig.first_sma_on(reset_at + 1U), reset_at + kCooldownUs);
}

// A reset before setup() finished (here a fault in it) is a failed start-up:
// the next boot reports FAULT_INIT_FAILED and blinks 5 Hz, mostly on.
TEST(EntryPoint, FailedStartupIsReportedAndBlinks) {
  Rig rig;
  rig.act(ActionKind::kFault, 301000U);
  rig.run(5U * kS);
  const Bench& b = rig.bench();
  ASSERT_EQ(b.lives, 2U);
  EXPECT_EQ(b.life[0].setup_done_us, 0U);
  const auto f = rig.faults(cbla_FaultCode_FAULT_INIT_FAILED);
  ASSERT_EQ(f.size(), 1U);
  EXPECT_EQ(f[0].detail, 3U);
  EXPECT_TRUE(flag(rig.heartbeat_before(5U * kS), cbla_FaultCode_FAULT_INIT_FAILED));
  const auto p = rig.led_pulses(b.life[1].start_us + 2U * kS, 5U * kS);
  ASSERT_GE(p.size(), 10U);
  for (const auto& [t, len] : p) {
    EXPECT_NEAR(static_cast<double>(len), 150000.0, 1000.0) << t;
  }
}

// T10: "on" is a steady level (analogWrite 4096 at 12 bits), not 4095/4096 PWM.
TEST(EntryPoint, SmaOnIsASteadyLevel) {
  Rig rig;
  rig.run(30U * kS);
  const Bench& b = rig.bench();
  size_t on = 0;
  for (uint32_t i = 0; i < b.n_pins; ++i) {
    const teensy_standin::PinEvent& e = b.pins[i];
    bool sma = false;
    for (uint8_t p : kSmaPins) sma = sma || e.pin == p;
    if (!sma || e.value == 0U) continue;
    ++on;
    EXPECT_TRUE(e.steady);
    EXPECT_EQ(e.value, 4096U);
  }
  EXPECT_GT(on, 0U);
}

// T12: the board samples each accelerometer every 0.1 s (10 Hz), so the
// part's bandwidth must stay below 5 Hz or frond vibration aliases into the
// Tentacle's means: ADXL345 rate code 0x06 (6.25 Hz, 3.125 Hz bandwidth) or lower.
TEST(EntryPoint, AccelerometerBandwidthIsBelowTheSamplingNyquist) {
  Rig rig;
  rig.run(2U * kS);
  for (uint8_t k = 0; k < 3U; ++k) {
    EXPECT_GE(rig.bench().adxl_bw_rate[k], 0x01U) << "tentacle " << int{k} << " never configured";
    EXPECT_LE(rig.bench().adxl_bw_rate[k] & 0x0FU, 0x06U) << "tentacle " << int{k};
  }
}

// ------------------------------------------------------------ T6-T8, R12

TEST(EntryPoint, AloneOnTheBusStaleFramesAreWithdrawnAndCounted) {
  Rig rig;
  rig.act(ActionKind::kAlone, 5U * kS, 5U * kS);
  rig.run(14U * kS);
  EXPECT_EQ(rig.bench().stale_mailbox_sends, 0U);
  // IrShares after the return are fresh: their seq goes on from the last sent ones.
  const cbla_Heartbeat h = rig.heartbeat_before(14U * kS);
  EXPECT_GT(h.can_tx_aborted, 0U);
  EXPECT_GE(rig.of(bus::Kind::kIrShare, 10U * kS).size(), 70U);
}

TEST(EntryPoint, BusOffShorterThanALoopPassIsCounted) {
  Rig rig;
  rig.act(ActionKind::kStall, 5U * kS, 60000U);
  rig.act(ActionKind::kBusOff, 5U * kS + 10000U, 3000U);
  rig.run(8U * kS);
  EXPECT_EQ(rig.heartbeat_before(8U * kS).can_bus_off_events, 1U);
  EXPECT_EQ(rig.faults(cbla_FaultCode_FAULT_BUS_OFF, 5U * kS).size(), 1U);
}

TEST(EntryPoint, FramesLostInTheDriverAreCounted) {
  Rig rig;
  // A 300 ms pass while 400 IrShares arrive: the 256-frame ring drops the oldest.
  rig.act(ActionKind::kStall, 5U * kS, 300000U);
  for (uint32_t i = 0; i < 400U; ++i) rig.ir_share(5U * kS + 1000U + i * 300U, static_cast<uint8_t>(i));
  // Interrupts off for 3 ms while 20 more arrive: the 6-frame hardware FIFO overflows.
  rig.act(ActionKind::kStallIrqOff, 6U * kS, 3000U);
  for (uint32_t i = 0; i < 20U; ++i) rig.ir_share(6U * kS + 200U + i * 140U, static_cast<uint8_t>(i));
  rig.run(8U * kS);
  const Bench& b = rig.bench();
  EXPECT_GT(b.ring_drops, 0U);
  EXPECT_GT(b.fifo_overflows, 0U);
  // Every frame the ring dropped; a FIFO overflow as one event (the
  // controller flags that it lost frames, not how many).
  const uint32_t lost = rig.heartbeat_before(8U * kS).can_rx_lost;
  EXPECT_GE(lost, b.ring_drops + 1U);
  EXPECT_LE(lost, b.ring_drops + b.fifo_overflows);
}

// R12: a board counts the neighbours' IrShares it missed (gaps in their seq).
TEST(EntryPoint, MissedIrSharesAreCounted) {
  Rig rig;
  uint32_t sent = 0;
  for (uint32_t s = 0; s < 300U; ++s) {  // seq wraps at 256; every 7th share is not sent
    if (s % 7U == 3U) continue;
    rig.ir_share(2U * kS + s * 20000U, static_cast<uint8_t>(s & 0xFFU));
    ++sent;
  }
  rig.run(9U * kS);
  EXPECT_EQ(rig.heartbeat_before(9U * kS).ir_shares_missed, 300U - sent);
}

}  // namespace
