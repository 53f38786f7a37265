// SimBus benchmarks, one `name=value unit` per line.
//
// 1. Raw speed: 32 ports keep their mailboxes full of random 8-byte frames
//    (the bus is saturated), every port drains its RX queue each simulated
//    millisecond. Reports simulated frames per wall-clock second.
// 2. A synthetic schedule (not the real protocol, which comes later):
//    16 boards, each sharing its IR reading at 20 Hz (4 bytes, high-priority
//    ids) and two 8-byte telemetry frames at 20 Hz (low priority), phases
//    spread over the period. Reports bus load and IR latency.
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "cbla/prng.h"
#include "simbus/sim_bus.h"

using cbla::simbus::Delivery;
using cbla::simbus::SimBus;

namespace {

double wall_seconds(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

void bench_saturated() {
  SimBus bus;
  cbla::Prng rng(12345);
  constexpr int kPorts = 32;
  std::vector<int> ports;
  for (int i = 0; i < kPorts; ++i) ports.push_back(bus.attach("p" + std::to_string(i), 8, 4096));
  const uint64_t virtual_us = 30U * 1000000U;
  Delivery d;
  uint64_t received = 0;
  const auto t0 = std::chrono::steady_clock::now();
  for (uint64_t t = 1000; t <= virtual_us; t += 1000) {
    for (int p : ports) {
      while (bus.tx_pending(p) < 8) {
        bus::CanFrame f;
        f.id = rng.next_u32() & bus::kExtendedIdMask;
        f.len = 8;
        for (uint8_t& b : f.data) b = static_cast<uint8_t>(rng.next_u32());
        if (!bus.send(p, f)) break;
      }
    }
    bus.advance_to(t);
    for (int p : ports) {
      while (bus.receive(p, &d)) ++received;
    }
  }
  const double wall = wall_seconds(t0);
  const auto s = bus.bus_stats();
  std::printf("simbus_frames_per_wall_s=%.0f frames/s\n", static_cast<double>(s.frames) / wall);
  std::printf("simbus_deliveries_per_wall_s=%.0f deliveries/s\n", static_cast<double>(received) / wall);
  std::printf("simbus_saturated_frames_per_virtual_s=%.0f frames/s\n",
              static_cast<double>(s.frames) / (static_cast<double>(virtual_us) / 1e6));
  std::printf("simbus_saturated_load_pct=%.2f %%\n", s.load_pct());
}

void bench_schedule() {
  SimBus bus;
  constexpr int kBoards = 16;
  constexpr uint64_t kPeriodUs = 50000;  // 20 Hz
  std::vector<int> ports;
  for (int i = 0; i < kBoards; ++i) ports.push_back(bus.attach("board" + std::to_string(i)));
  const int ir_range = bus.add_latency_range(0x00000000, 0x00FFFFFF);
  const int tel_range = bus.add_latency_range(0x10000000, 0x1FFFFFFF);
  cbla::Prng rng(99);
  const uint64_t virtual_us = 120U * 1000000U;
  Delivery d;
  const auto t0 = std::chrono::steady_clock::now();
  for (uint64_t period = 0; period * kPeriodUs < virtual_us; ++period) {
    const uint64_t base = period * kPeriodUs;
    for (int b = 0; b < kBoards; ++b) {
      // Boards are not synchronised: phase b * period / boards plus jitter.
      const uint64_t at = base + static_cast<uint64_t>(b) * (kPeriodUs / kBoards) + rng.below(500);
      bus::CanFrame ir;
      ir.id = 0x00010000U | static_cast<uint32_t>(b);
      ir.len = 4;
      for (int k = 0; k < 4; ++k) ir.data[k] = static_cast<uint8_t>(rng.next_u32());
      (void)bus.send_at(ports[b], ir, at);
      for (uint32_t part = 0; part < 2; ++part) {
        bus::CanFrame tel;
        tel.id = 0x10200000U | (part << 8) | static_cast<uint32_t>(b);
        tel.len = 8;
        for (uint8_t& x : tel.data) x = static_cast<uint8_t>(rng.next_u32());
        (void)bus.send_at(ports[b], tel, at + 10);
      }
    }
    for (uint64_t t = base + 1000; t <= base + kPeriodUs; t += 1000) {
      bus.advance_to(t);
      for (int p : ports) {
        while (bus.receive(p, &d)) {}
      }
    }
  }
  const double wall = wall_seconds(t0);
  const auto s = bus.bus_stats();
  const auto ir = bus.range_latency(ir_range);
  const auto tel = bus.range_latency(tel_range);
  std::printf("simbus_synthetic_boards=%d boards\n", kBoards);
  std::printf("simbus_synthetic_load_pct=%.3f %%\n", s.load_pct());
  std::printf("simbus_synthetic_bits_per_frame=%.1f bits\n",
              static_cast<double>(s.data_bits) / static_cast<double>(s.frames));
  std::printf("simbus_synthetic_ir_latency_mean_us=%.1f us\n", ir.mean_us());
  std::printf("simbus_synthetic_ir_latency_max_us=%.1f us\n", ir.max_us());
  std::printf("simbus_synthetic_telemetry_latency_max_us=%.1f us\n", tel.max_us());
  std::printf("simbus_synthetic_speedup=%.0f x\n", (static_cast<double>(virtual_us) / 1e6) / wall);
}

}  // namespace

int main() {
  bench_saturated();
  bench_schedule();
  return 0;
}
