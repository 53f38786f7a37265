// SimBus: timing, arbitration, FIFO order, statistics, faults, offline ports.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <vector>

#include "simbus/sim_bus.h"

using cbla::simbus::BusStats;
using cbla::simbus::Delivery;
using cbla::simbus::frame_bits;
using cbla::simbus::SimBus;
using cbla::simbus::SimBusConfig;
using cbla::simbus::SimBusFaults;

namespace {

bus::CanFrame frame(uint32_t id, uint8_t len = 8, uint8_t fill = 0) {
  bus::CanFrame f;
  f.id = id;
  f.len = len;
  for (int i = 0; i < len; ++i) f.data[i] = fill;
  return f;
}

std::vector<Delivery> drain(SimBus& bus, int port) {
  std::vector<Delivery> out;
  Delivery d;
  while (bus.receive(port, &d)) out.push_back(d);
  return out;
}

}  // namespace

TEST(SimBus, FrameOccupiesItsExactBitTime) {
  SimBus bus;
  const int a = bus.attach("a");
  const int b = bus.attach("b");
  const int rx = bus.attach("rx");
  // id 0 with 8 zero bytes is 150 bits (see test_can_bits): delivered at the
  // end of EOF (147 us at 1 Mbit/s), bus free after intermission (150 us).
  ASSERT_TRUE(bus.send(a, frame(0)));
  ASSERT_TRUE(bus.send(b, frame(1, 0)));
  const uint32_t second_bits = frame_bits(frame(1, 0));
  bus.advance_to(146);
  EXPECT_EQ(bus.rx_pending(rx), 0u);
  bus.advance_to(147);
  ASSERT_EQ(bus.rx_pending(rx), 1u);
  bus.advance_to(10000);
  const auto got = drain(bus, rx);
  ASSERT_EQ(got.size(), 2u);
  EXPECT_EQ(got[0].frame.id, 0u);
  EXPECT_EQ(got[0].timestamp_us, 147u);
  EXPECT_EQ(got[0].src_port, a);
  // The second frame waited for the first, starting right after intermission.
  EXPECT_EQ(got[1].timestamp_us, 150u + second_bits - 3u);
  EXPECT_EQ(got[1].enqueue_us, 0u);
  // The sender does not receive its own frame; the other sender does.
  EXPECT_EQ(bus.rx_pending(a), 1u);  // a gets b's frame only
  EXPECT_EQ(bus.rx_pending(b), 1u);  // b gets a's frame only
}

TEST(SimBus, BitrateScalesTime) {
  SimBusConfig cfg;
  cfg.bitrate = 125000;  // 8 us per bit
  SimBus bus(cfg);
  const int a = bus.attach("a");
  const int rx = bus.attach("rx");
  ASSERT_TRUE(bus.send(a, frame(0)));
  bus.advance_to(1000000);
  Delivery d;
  ASSERT_TRUE(bus.receive(rx, &d));
  EXPECT_EQ(d.timestamp_us, 147u * 8u);
  const BusStats s = bus.bus_stats();
  EXPECT_EQ(s.busy_ns, 150u * 8000u);
}

TEST(SimBus, LowestIdWinsArbitration) {
  SimBus bus;
  const int p1 = bus.attach("p1");
  const int p2 = bus.attach("p2");
  const int p3 = bus.attach("p3");
  const int rx = bus.attach("rx");
  ASSERT_TRUE(bus.send(p1, frame(0x300)));
  ASSERT_TRUE(bus.send(p2, frame(0x100)));
  ASSERT_TRUE(bus.send(p3, frame(0x200)));
  bus.advance_to(100000);
  const auto got = drain(bus, rx);
  ASSERT_EQ(got.size(), 3u);
  EXPECT_EQ(got[0].frame.id, 0x100u);
  EXPECT_EQ(got[1].frame.id, 0x200u);
  EXPECT_EQ(got[2].frame.id, 0x300u);
  EXPECT_LT(got[0].timestamp_us, got[1].timestamp_us);
  EXPECT_LT(got[1].timestamp_us, got[2].timestamp_us);
}

TEST(SimBus, LaterHighPriorityFrameWaitsOnlyForTheCurrentFrame) {
  SimBus bus;
  const int a = bus.attach("a");
  const int b = bus.attach("b");
  const int c = bus.attach("c");
  const int rx = bus.attach("rx");
  ASSERT_TRUE(bus.send(a, frame(0x300)));
  ASSERT_TRUE(bus.send(c, frame(0x400)));
  bus.advance_to(10);  // 0x300 is on the bus
  ASSERT_FALSE(bus.bus_idle());
  ASSERT_TRUE(bus.send(b, frame(0x050)));
  bus.advance_to(100000);
  const auto got = drain(bus, rx);
  ASSERT_EQ(got.size(), 3u);
  EXPECT_EQ(got[0].frame.id, 0x300u);
  EXPECT_EQ(got[1].frame.id, 0x050u);  // jumped ahead of 0x400, queued earlier
  EXPECT_EQ(got[2].frame.id, 0x400u);
  const uint64_t first_free = frame_bits(frame(0x300));
  EXPECT_EQ(got[1].timestamp_us, first_free + frame_bits(frame(0x050)) - 3u);
  EXPECT_EQ(got[1].enqueue_us, 10u);
  EXPECT_EQ(bus.port_stats(b).latency.max_ns, (got[1].timestamp_us - 10u) * 1000u);
}

TEST(SimBus, PerPortFifoBlocksBehindItsOwnHead) {
  SimBus bus;
  const int a = bus.attach("a");
  const int b = bus.attach("b");
  const int rx = bus.attach("rx");
  ASSERT_TRUE(bus.send(a, frame(0x500)));
  ASSERT_TRUE(bus.send(a, frame(0x010)));  // higher priority, but behind 0x500 in a's FIFO
  ASSERT_TRUE(bus.send(b, frame(0x100)));
  EXPECT_EQ(bus.tx_pending(a), 2u);
  bus.advance_to(100000);
  const auto got = drain(bus, rx);
  ASSERT_EQ(got.size(), 3u);
  EXPECT_EQ(got[0].frame.id, 0x100u);
  EXPECT_EQ(got[1].frame.id, 0x500u);
  EXPECT_EQ(got[2].frame.id, 0x010u);
}

TEST(SimBus, SendAtIsNotStartedEarly) {
  SimBus bus;
  const int a = bus.attach("a");
  const int rx = bus.attach("rx");
  ASSERT_TRUE(bus.send_at(a, frame(0x10), 500));
  EXPECT_EQ(bus.next_event_us(), 500u);
  bus.advance_to(600);
  EXPECT_EQ(bus.rx_pending(rx), 0u);
  EXPECT_EQ(bus.next_event_us(), 500u + frame_bits(frame(0x10)) - 3u);
  bus.advance_to(bus.next_event_us());
  Delivery d;
  ASSERT_TRUE(bus.receive(rx, &d));
  EXPECT_EQ(d.timestamp_us, 500u + frame_bits(frame(0x10)) - 3u);
  EXPECT_EQ(d.enqueue_us, 500u);
}

TEST(SimBus, MailboxAndRxQueueAreBounded) {
  SimBus bus;
  const int a = bus.attach("a", 3, 0);
  const int rx = bus.attach("rx", 0, 4);
  EXPECT_TRUE(bus.send(a, frame(1)));
  EXPECT_TRUE(bus.send(a, frame(2)));
  EXPECT_TRUE(bus.send(a, frame(3)));
  EXPECT_FALSE(bus.send(a, frame(4)));
  EXPECT_EQ(bus.port_stats(a).tx_overflow, 1u);
  bus.advance_to(10);  // frame 1 in flight still occupies a mailbox
  EXPECT_FALSE(bus.send(a, frame(5)));
  bus.advance_to(200);  // frame 1 done
  EXPECT_TRUE(bus.send(a, frame(6)));
  for (int i = 0; i < 6; ++i) (void)bus.send(a, frame(10 + i));
  bus.advance_to(1000000);
  EXPECT_EQ(bus.rx_pending(rx), 4u);
  EXPECT_EQ(bus.port_stats(rx).rx_overflow, bus.port_stats(a).tx_frames - 4u);
  bus::CanFrame bad = frame(1);
  bad.len = 9;
  EXPECT_FALSE(bus.send(a, bad));
  bad = frame(0x20000000);
  EXPECT_FALSE(bus.send(a, bad));
  EXPECT_EQ(bus.port_stats(a).tx_rejected_invalid, 2u);
  EXPECT_FALSE(bus.send(99, frame(1)));
  EXPECT_EQ(bus.attach("a"), cbla::simbus::kInvalidPort);  // duplicate name
  EXPECT_EQ(bus.attach(""), cbla::simbus::kInvalidPort);
}

TEST(SimBus, CallbacksAndListenersSeeEveryFrame) {
  SimBus bus;
  const int a = bus.attach("a");
  const int b = bus.attach("b");
  std::vector<uint32_t> at_b;
  std::vector<int> at_listener;
  bus.set_rx_callback(b, [&](const Delivery& d) {
    at_b.push_back(d.frame.id);
    // Reply from inside the callback: queued at the delivery instant.
    if (d.frame.id == 0x20) (void)bus.send(b, frame(0x21));
  });
  bus.add_listener([&](const Delivery& d) { at_listener.push_back(d.src_port); });
  ASSERT_TRUE(bus.send(a, frame(0x20), 77));
  bus.advance_to(100000);
  EXPECT_EQ(at_b, std::vector<uint32_t>({0x20}));
  EXPECT_EQ(at_listener, std::vector<int>({a, b}));
  Delivery d;
  ASSERT_TRUE(bus.receive(a, &d));
  EXPECT_EQ(d.frame.id, 0x21u);
  EXPECT_EQ(d.enqueue_us, frame_bits(frame(0x20)) - 3u);  // the callback's instant
  EXPECT_EQ(bus.rx_pending(b), 0u);
}

TEST(SimBus, BusLoadOfAKnownSchedule) {
  SimBus bus;
  const int a = bus.attach("a");
  const int b = bus.attach("b");
  const int range = bus.add_latency_range(0x000, 0x0FF);
  // a: the 150-bit frame every 1000 us; b: a frame every 2000 us, offset
  // by 500 us so they never collide. One second of virtual time.
  const uint32_t bits_b = frame_bits(frame(0x123, 4, 0xA5));
  for (uint64_t t = 0; t < 1000000; t += 1000) {
    ASSERT_TRUE(bus.send_at(a, frame(0), t));
    if (t % 2000 == 0) {
      ASSERT_TRUE(bus.send_at(b, frame(0x123, 4, 0xA5), t + 500));
    }
    bus.advance_to(t + 999);
  }
  bus.advance_to(1000000);
  const BusStats s = bus.bus_stats();
  EXPECT_EQ(s.frames, 1500u);
  EXPECT_EQ(s.elapsed_ns, 1000000000u);
  const double expected = 100.0 * (1000.0 * 150.0 + 500.0 * bits_b) / 1.0e6;
  EXPECT_NEAR(s.load_pct(), expected, 1e-9);
  EXPECT_EQ(bus.port_stats(a).tx_bits, 1000u * 150u);
  EXPECT_EQ(bus.port_stats(b).tx_bits, 500u * bits_b);
  // No contention: each latency is exactly the frame's time to end of EOF.
  EXPECT_EQ(bus.port_stats(a).latency.count, 1000u);
  EXPECT_DOUBLE_EQ(bus.port_stats(a).latency.mean_us(), 147.0);
  EXPECT_DOUBLE_EQ(bus.port_stats(a).latency.max_us(), 147.0);
  EXPECT_EQ(bus.range_latency(range).count, 1000u);  // only id 0 is in range
  // A new window starts empty.
  bus.reset_stats();
  bus.advance_to(2000000);
  EXPECT_EQ(bus.bus_stats().load_pct(), 0.0);
  EXPECT_EQ(bus.bus_stats().elapsed_ns, 1000000000u);
}

TEST(SimBus, LoadCountsPartOfAFrameInFlight) {
  SimBus bus;
  const int a = bus.attach("a");
  (void)bus.attach("rx");
  ASSERT_TRUE(bus.send(a, frame(0)));
  bus.advance_to(100);
  EXPECT_EQ(bus.bus_stats().busy_ns, 100000u);
  EXPECT_NEAR(bus.bus_stats().load_pct(), 100.0, 1e-9);
  bus.advance_to(300);
  EXPECT_EQ(bus.bus_stats().busy_ns, 150000u);
  EXPECT_NEAR(bus.bus_stats().load_pct(), 50.0, 1e-9);
}

namespace {

struct FaultRun {
  std::vector<bus::CanFrame> sent;
  std::vector<Delivery> got;
  BusStats stats;
};

// Frame i: id 0x100 + i % 4, counter i in bytes 0..3 (little-endian), 0x5A in 4..7.
bus::CanFrame fault_frame(int i) {
  bus::CanFrame f = frame(0x100 + static_cast<uint32_t>(i % 4), 8, 0x5A);
  for (int k = 0; k < 4; ++k) f.data[k] = static_cast<uint8_t>(i >> (8 * k));
  return f;
}

// n frames, one every 400 us alternating between two ports: far below
// saturation, so without error frames delivery order is sending order.
FaultRun run_with_faults(const SimBusFaults& faults, int n) {
  SimBus bus;
  bus.set_faults(faults);
  const int a = bus.attach("a", 64);
  const int b = bus.attach("b", 64);
  const int rx = bus.attach("rx", 0, 100000);
  FaultRun r;
  for (int i = 0; i < n; ++i) {
    const bus::CanFrame f = fault_frame(i);
    if (bus.send_at((i % 2 == 0) ? a : b, f, static_cast<uint64_t>(i) * 400U)) r.sent.push_back(f);
    if (i % 16 == 15) bus.advance_to(static_cast<uint64_t>(i) * 400U);
  }
  bus.advance_to(static_cast<uint64_t>(n) * 400U + 100000U);
  r.got = drain(bus, rx);
  r.stats = bus.bus_stats();
  return r;
}

int differing_bits(const bus::CanFrame& x, const bus::CanFrame& y) {
  int n = 0;
  for (int k = 0; k < 8; ++k) n += __builtin_popcount(static_cast<unsigned>(x.data[k] ^ y.data[k]));
  return n;
}

// |x - n p| within 5 standard deviations of a binomial.
void expect_binomial(uint64_t x, uint64_t n, double p) {
  const double mean = static_cast<double>(n) * p;
  const double sd = std::sqrt(static_cast<double>(n) * p * (1.0 - p));
  EXPECT_NEAR(static_cast<double>(x), mean, 5.0 * sd + 1.0) << "n=" << n << " p=" << p;
}

}  // namespace

TEST(SimBusFaults, DropRateMatchesProbability) {
  SimBusFaults f;
  f.seed = 7;
  f.drop_probability = 0.1f;
  const FaultRun r = run_with_faults(f, 20000);
  ASSERT_EQ(r.sent.size(), 20000u);
  EXPECT_EQ(r.stats.frames, 20000u);  // dropped frames still used the bus
  expect_binomial(r.stats.dropped, 20000, 0.1);
  ASSERT_EQ(r.got.size(), 20000u - r.stats.dropped);
  // What does arrive is intact and in order (a subsequence of what was sent).
  size_t j = 0;
  for (const Delivery& d : r.got) {
    while (j < r.sent.size() && differing_bits(r.sent[j], d.frame) != 0) ++j;
    ASSERT_LT(j, r.sent.size());
    EXPECT_EQ(r.sent[j].id, d.frame.id);
    ++j;
  }
}

TEST(SimBusFaults, BitFlipChangesExactlyOneDataBit) {
  SimBusFaults f;
  f.seed = 8;
  f.bitflip_probability = 0.05f;
  const FaultRun r = run_with_faults(f, 20000);
  ASSERT_EQ(r.got.size(), 20000u);
  uint64_t corrupted = 0;
  for (size_t i = 0; i < r.got.size(); ++i) {
    const Delivery& d = r.got[i];
    EXPECT_EQ(d.frame.id, r.sent[i].id);
    EXPECT_EQ(differing_bits(d.frame, r.sent[i]), d.corrupted ? 1 : 0) << "delivery " << i;
    if (d.corrupted) ++corrupted;
  }
  EXPECT_EQ(corrupted, r.stats.corrupted);
  expect_binomial(corrupted, 20000, 0.05);
}

TEST(SimBusFaults, ErrorFramesRetransmitAndCostBusTime) {
  SimBusFaults clean;
  const FaultRun base = run_with_faults(clean, 5000);
  SimBusFaults f;
  f.seed = 9;
  f.error_frame_probability = 0.2f;
  const FaultRun r = run_with_faults(f, 5000);
  // Every frame still arrives, in per-port order, exactly once.
  ASSERT_EQ(r.got.size(), 5000u);
  int next_of_port[2] = {0, 1};  // port a sends even counters, port b odd ones
  for (const Delivery& d : r.got) {
    const int counter = d.frame.data[0] | (d.frame.data[1] << 8);
    int& expected = next_of_port[counter % 2];
    EXPECT_EQ(counter, expected);
    EXPECT_EQ(differing_bits(d.frame, fault_frame(counter)), 0);
    expected += 2;
  }
  // Attempts are geometric: errors ~ N p / (1 - p) = 1250. Each attempt is
  // an independent trial with probability p, over frames + errors attempts.
  expect_binomial(r.stats.error_frames, r.stats.frames + r.stats.error_frames, 0.2);
  EXPECT_GT(r.stats.error_bits, r.stats.error_frames * 17u);  // at least flag + delimiter + intermission
  EXPECT_EQ(r.stats.busy_ns, base.stats.busy_ns + r.stats.error_bits * 1000u);
}

TEST(SimBusFaults, SameSeedSameDeliveriesOtherSeedDiffers) {
  SimBusFaults f;
  f.seed = 42;
  f.drop_probability = 0.05f;
  f.bitflip_probability = 0.05f;
  f.error_frame_probability = 0.05f;
  const FaultRun r1 = run_with_faults(f, 3000);
  const FaultRun r2 = run_with_faults(f, 3000);
  ASSERT_EQ(r1.got.size(), r2.got.size());
  for (size_t i = 0; i < r1.got.size(); ++i) {
    ASSERT_EQ(r1.got[i].frame.id, r2.got[i].frame.id);
    ASSERT_EQ(r1.got[i].timestamp_us, r2.got[i].timestamp_us);
    ASSERT_EQ(0, std::memcmp(r1.got[i].frame.data, r2.got[i].frame.data, 8));
  }
  f.seed = 43;
  const FaultRun r3 = run_with_faults(f, 3000);
  bool differs = r3.got.size() != r1.got.size();
  for (size_t i = 0; !differs && i < r1.got.size(); ++i) {
    differs = r1.got[i].timestamp_us != r3.got[i].timestamp_us ||
              std::memcmp(r1.got[i].frame.data, r3.got[i].frame.data, 8) != 0;
  }
  EXPECT_TRUE(differs);
}

TEST(SimBus, OfflinePortReceivesNothingAndLosesItsQueue) {
  SimBus bus;
  const int a = bus.attach("a");
  const int b = bus.attach("b");
  const int rx = bus.attach("rx");
  ASSERT_TRUE(bus.send(b, frame(0x10)));
  bus.advance_to(1000);
  EXPECT_EQ(bus.rx_pending(a), 1u);
  // a queues three frames, then restarts before they go out.
  ASSERT_TRUE(bus.send(a, frame(0x700)));
  ASSERT_TRUE(bus.send(a, frame(0x701)));
  ASSERT_TRUE(bus.send(b, frame(0x001)));  // wins first, so a's frames are still queued
  bus.advance_to(1010);
  bus.set_online(a, false);
  EXPECT_EQ(bus.port_stats(a).tx_flushed, 2u);
  EXPECT_EQ(bus.tx_pending(a), 0u);
  EXPECT_EQ(bus.rx_pending(a), 0u);  // RX cleared too
  EXPECT_FALSE(bus.send(a, frame(0x702)));
  EXPECT_EQ(bus.port_stats(a).tx_rejected_offline, 1u);
  ASSERT_TRUE(bus.send(b, frame(0x20)));
  bus.advance_to(5000);
  EXPECT_EQ(bus.rx_pending(a), 0u);
  auto got = drain(bus, rx);
  ASSERT_EQ(got.size(), 3u);  // 0x10, 0x001, 0x20: nothing from a
  for (const Delivery& d : got) EXPECT_EQ(d.src_port, b);
  // Back online: receives and sends again.
  bus.set_online(a, true);
  ASSERT_TRUE(bus.send(b, frame(0x30)));
  ASSERT_TRUE(bus.send(a, frame(0x31)));
  bus.advance_to(10000);
  Delivery d;
  ASSERT_TRUE(bus.receive(a, &d));
  EXPECT_EQ(d.frame.id, 0x30u);
  got = drain(bus, rx);
  ASSERT_EQ(got.size(), 2u);
  EXPECT_EQ(got[1].frame.id, 0x31u);
}

TEST(SimBus, GoingOfflineAbortsOwnFrameOnTheWire) {
  SimBus bus;
  const int a = bus.attach("a");
  const int b = bus.attach("b");
  const int rx = bus.attach("rx");
  ASSERT_TRUE(bus.send(a, frame(0x100)));
  ASSERT_TRUE(bus.send(b, frame(0x200)));
  bus.advance_to(50);  // a's frame half sent
  bus.set_online(a, false);
  bus.advance_to(10000);
  const auto got = drain(bus, rx);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].frame.id, 0x200u);
  EXPECT_EQ(bus.bus_stats().error_frames, 1u);
  // b's frame starts after the error frame (>= 17 bits after 50 us).
  EXPECT_GE(got[0].timestamp_us, 50u + 17u + frame_bits(frame(0x200)) - 3u);
}

TEST(SimBus, PortComingOnlineMidFrameMissesThatFrame) {
  SimBus bus;
  const int a = bus.attach("a");
  const int b = bus.attach("b");
  bus.set_online(b, false);
  ASSERT_TRUE(bus.send(a, frame(0x100)));
  bus.advance_to(20);
  bus.set_online(b, true);
  ASSERT_TRUE(bus.send(a, frame(0x101)));
  bus.advance_to(10000);
  Delivery d;
  ASSERT_TRUE(bus.receive(b, &d));
  EXPECT_EQ(d.frame.id, 0x101u);
  EXPECT_FALSE(bus.receive(b, &d));
}
