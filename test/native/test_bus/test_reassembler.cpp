#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <vector>

#include "bus/transfer.h"
#include "bus_test_util.h"
#include "cbla/prng.h"

using bus::CanFrame;
using bus::Kind;
using bus::RxCounters;
using bus_test::frames_of;
using bus_test::id_of;
using bus_test::pattern;

namespace {

constexpr uint8_t kLocal = 3;

class Rx : public ::testing::Test {
 protected:
  void SetUp() override { init(4, false); }

  void init(uint8_t slots, bool promiscuous, uint32_t timeout_ms = 100) {
    bus::RxConfig cfg;
    cfg.local_node_id = kLocal;
    cfg.promiscuous = promiscuous;
    cfg.timeout_ms = timeout_ms;
    ASSERT_TRUE(rx.init(slots_, slots, cfg));
  }

  // Pushes a frame; records a completed transfer.
  bool push(const CanFrame& f, uint32_t now) {
    bus::RxTransfer t;
    if (rx.push(f, now, &t)) {
      done.push_back({t.id.source, bus_test::payload_of(t)});
      last = t;
      return true;
    }
    return false;
  }
  void push_all(const std::vector<CanFrame>& fs, uint32_t now) {
    for (const auto& f : fs) {
      push(f, now);
    }
  }  // Frames of a and b alternating (a first), as two senders on one bus.
  void push_interleaved(const std::vector<CanFrame>& a, const std::vector<CanFrame>& b, uint32_t now) {
    for (size_t i = 0; i < std::max(a.size(), b.size()); ++i) {
      if (i < a.size()) push(a[i], now);
      if (i < b.size()) push(b[i], now);
    }
  }

  const RxCounters& c() const { return rx.counters(); }

  // Counters except frames/transfers/discarded must all be zero but `field`.
  void expect_only(uint32_t RxCounters::*field, uint32_t n) {
    const RxCounters& k = c();
    EXPECT_EQ(k.*field, n);
    uint32_t others = k.dropped() - ((field == &RxCounters::ignored) ? 0 : k.*field);
    EXPECT_EQ(others, 0u) << "another drop counter moved";
  }

  bus::RxSlot slots_[8];
  bus::Reassembler rx;
  struct Done {
    uint8_t source;
    std::vector<uint8_t> payload;
  };
  std::vector<Done> done;
  bus::RxTransfer last;
};

}  // namespace

TEST_F(Rx, DeliversSingleAndMultiFrameTransfers) {
  const uint8_t ir[] = {0x08, 0xBC, 0x15};
  ASSERT_TRUE(push(frames_of(id_of(Kind::kIrShare, 5), 3, {ir, ir + 3})[0], 10));
  EXPECT_EQ(last.id.kind, Kind::kIrShare);
  EXPECT_EQ(last.id.source, 5);
  EXPECT_EQ(last.transfer_id, 3);
  EXPECT_EQ(last.timestamp_ms, 10u);
  const auto p = pattern(100, 9);
  const auto fs = frames_of(id_of(Kind::kStepTelemetry, 6), 17, p);
  ASSERT_EQ(fs.size(), 15u);
  for (size_t i = 0; i < fs.size(); ++i) {
    EXPECT_EQ(push(fs[i], 20 + static_cast<uint32_t>(i)), i + 1 == fs.size());
  }
  EXPECT_EQ(done.back().payload, p);
  EXPECT_EQ(last.timestamp_ms, 20u) << "timestamp of the first frame";
  EXPECT_EQ(last.transfer_id, 17);
  EXPECT_EQ(c().transfers, 2u);
  EXPECT_EQ(c().frames, 16u);
  EXPECT_EQ(c().dropped(), 0u);
  // Maximum size and empty payload.
  const auto maxp = pattern(bus::kMaxTransferPayload, 1);
  push_all(frames_of(id_of(Kind::kTreeRegion, 6, kLocal), 0, maxp), 50);
  EXPECT_EQ(done.back().payload, maxp);
  push_all(frames_of(id_of(Kind::kTreeRequest, 127, kLocal), 0, {}), 50);
  EXPECT_TRUE(done.back().payload.empty());
  EXPECT_EQ(c().dropped(), 0u);
}

TEST_F(Rx, ReassemblesInterleavedTransfersFromSeveralSources) {
  cbla::Prng prng(42);
  for (int round = 0; round < 50; ++round) {
    // Four senders, one of them with two kinds in flight at once.
    struct Stream {
      std::vector<CanFrame> frames;
      size_t next = 0;
      std::vector<uint8_t> payload;
    };
    std::vector<Stream> streams;
    const std::pair<Kind, uint8_t> who[] = {
        {Kind::kStepTelemetry, 1}, {Kind::kStepTelemetry, 2}, {Kind::kHeartbeat, 2}, {Kind::kTreeRegion, 4}};
    for (const auto& w : who) {
      Stream s;
      s.payload = pattern(8 + prng.below(200), static_cast<uint8_t>(prng.next_u32()));
      const uint8_t dst = w.first == Kind::kTreeRegion ? kLocal : 0;
      s.frames = frames_of(id_of(w.first, w.second, dst), static_cast<uint8_t>(round), s.payload);
      streams.push_back(s);
    }
    done.clear();
    size_t left = 0;
    for (const auto& s : streams) {
      left += s.frames.size();
    }
    uint32_t now = static_cast<uint32_t>(round) * 1000u;
    while (left > 0) {
      size_t k = prng.below(static_cast<uint32_t>(streams.size()));
      while (streams[k].next == streams[k].frames.size()) {
        k = (k + 1) % streams.size();
      }
      push(streams[k].frames[streams[k].next++], now++);
      --left;
    }
    ASSERT_EQ(done.size(), streams.size());
    for (const auto& s : streams) {
      bool found = false;
      for (const auto& d : done) {
        found = found || d.payload == s.payload;
      }
      EXPECT_TRUE(found);
    }
  }
  EXPECT_EQ(c().dropped(), 0u);
  EXPECT_EQ(c().transfers, 200u);
}

TEST_F(Rx, LostMiddleFrameDropsOnlyThatTransfer) {
  const auto a = pattern(60, 1);  // 9 frames
  const auto b = pattern(60, 2);
  auto fa = frames_of(id_of(Kind::kStepTelemetry, 1), 5, a);
  const auto fb = frames_of(id_of(Kind::kStepTelemetry, 2), 5, b);
  fa.erase(fa.begin() + 3);  // odd loss: the toggle catches it
  for (size_t i = 0; i < fb.size(); ++i) {
    if (i < fa.size()) {
      push(fa[i], 1);
    }
    push(fb[i], 1);
  }
  ASSERT_EQ(done.size(), 1u);
  EXPECT_EQ(done[0].source, 2);
  EXPECT_EQ(done[0].payload, b);
  expect_only(&RxCounters::toggle_errors, 1);
  EXPECT_EQ(c().discarded, fa.size() - 4) << "the rest of the broken transfer is not counted again";
  // The next transfer of the same sender is fine.
  push_all(frames_of(id_of(Kind::kStepTelemetry, 1), 6, a), 2);
  EXPECT_EQ(done.back().payload, a);
}

TEST_F(Rx, TwoLostFramesAreCaughtByTheCrc) {
  const auto a = pattern(60, 1);
  auto fa = frames_of(id_of(Kind::kStepTelemetry, 1), 5, a);
  fa.erase(fa.begin() + 2, fa.begin() + 4);  // even loss keeps the toggle pattern
  push_all(fa, 1);
  EXPECT_TRUE(done.empty());
  expect_only(&RxCounters::crc_errors, 1);
}

TEST_F(Rx, DuplicateFramesAreDroppedAndTheTransferSurvives) {
  const auto a = pattern(30, 4);  // 5 frames
  const auto fa = frames_of(id_of(Kind::kHeartbeat, 8), 1, a);
  std::vector<CanFrame> seq;
  seq.push_back(fa[0]);
  seq.push_back(fa[0]);  // start twice
  seq.push_back(fa[1]);
  seq.push_back(fa[2]);
  seq.push_back(fa[2]);  // middle twice
  seq.push_back(fa[3]);
  seq.push_back(fa[4]);
  seq.push_back(fa[4]);  // end twice, after completion
  push_all(seq, 5);
  ASSERT_EQ(done.size(), 1u);
  EXPECT_EQ(done[0].payload, a);
  expect_only(&RxCounters::duplicates, 3);
  // A repeated single-frame transfer is delivered again (stateless, idempotent kinds).
  const uint8_t ir[] = {1, 2};
  const auto f = frames_of(id_of(Kind::kIrShare, 8), 0, {ir, ir + 2})[0];
  push(f, 6);
  push(f, 6);
  EXPECT_EQ(done.size(), 3u);
}

TEST_F(Rx, WrongToggleIsDroppedAndCounted) {
  const auto a = pattern(30, 4);
  const auto good = frames_of(id_of(Kind::kHeartbeat, 9), 2, pattern(20, 7));
  auto fa = frames_of(id_of(Kind::kHeartbeat, 8), 1, a);
  fa[2].data[7] ^= bus::kTailToggle;  // frame 3 claims the toggle of frame 2
  push_interleaved(fa, good, 1);
  ASSERT_EQ(done.size(), 1u);
  EXPECT_EQ(done[0].source, 9);
  expect_only(&RxCounters::toggle_errors, 1);
  // A start frame with toggle 0 and a single frame with toggle 0.
  auto fb = frames_of(id_of(Kind::kHeartbeat, 10), 3, a);
  fb[0].data[7] ^= bus::kTailToggle;
  push_all(fb, 2);
  const uint8_t one[] = {5};
  auto single = frames_of(id_of(Kind::kIrShare, 10), 0, {one, one + 1})[0];
  single.data[1] ^= bus::kTailToggle;
  push(single, 2);
  EXPECT_EQ(done.size(), 1u);
  expect_only(&RxCounters::toggle_errors, 3);
}

TEST_F(Rx, WrongCrcIsDroppedAndCounted) {
  const auto a = pattern(50, 4);
  auto fa = frames_of(id_of(Kind::kStepTelemetry, 8), 1, a);
  fa[3].data[2] ^= 0x10;  // payload bit flip
  auto fb = frames_of(id_of(Kind::kStepTelemetry, 8), 2, a);
  fb.back().data[fb.back().len - 2] ^= 0x01;  // CRC byte flip
  const auto good = frames_of(id_of(Kind::kStepTelemetry, 9), 1, a);
  push_all(fa, 1);
  push_all(fb, 2);
  push_all(good, 3);
  ASSERT_EQ(done.size(), 1u);
  EXPECT_EQ(done[0].source, 9);
  expect_only(&RxCounters::crc_errors, 2);
}

TEST_F(Rx, OversizeTransferIsDroppedWithoutOverrun) {
  // A sender that ignores the limit: 60 full frames = 420 bytes > 384 + 2.
  const uint32_t id = id_of(Kind::kTreeRegion, 11, kLocal);
  std::vector<CanFrame> fs;
  for (int k = 0; k < 60; ++k) {
    CanFrame f;
    f.id = id;
    f.len = 8;
    for (int i = 0; i < 7; ++i) {
      f.data[i] = 0xEE;
    }
    f.data[7] = bus::make_tail(k == 0, k == 59, k % 2 == 0, 4);
    fs.push_back(f);
  }
  const auto good = frames_of(id_of(Kind::kTreeRegion, 12, kLocal), 4, pattern(300, 3));
  push_interleaved(fs, good, 1);
  ASSERT_EQ(done.size(), 1u);
  EXPECT_EQ(done[0].source, 12);
  EXPECT_EQ(done[0].payload, pattern(300, 3));
  expect_only(&RxCounters::oversize, 1);
  EXPECT_EQ(c().discarded, 60u - 56u);
  // The slot is usable again for the next transfer of that sender.
  push_all(frames_of(id, 5, pattern(20, 1)), 2);
  EXPECT_EQ(done.back().source, 11);
}

TEST_F(Rx, TimeoutBetweenFramesDropsTheTransfer) {
  const auto a = pattern(40, 4);  // 6 frames
  const auto fa = frames_of(id_of(Kind::kStepTelemetry, 8), 1, a);
  const auto fb = frames_of(id_of(Kind::kStepTelemetry, 9), 1, a);
  push(fa[0], 1000);
  push(fa[1], 1100);  // exactly the timeout: still fine
  push(fb[0], 1150);
  push(fa[2], 1201);  // 101 ms after fa[1]: too late
  for (size_t i = 1; i < fb.size(); ++i) {
    push(fb[i], 1160);
  }
  for (size_t i = 3; i < fa.size(); ++i) {
    push(fa[i], 1202);
  }
  ASSERT_EQ(done.size(), 1u);
  EXPECT_EQ(done[0].source, 9);
  expect_only(&RxCounters::timeouts, 1);
  EXPECT_EQ(c().discarded, 3u);
}

TEST_F(Rx, ExpireFreesStalledSlotsAndCountsThem) {
  init(2, false);
  const auto a = pattern(40, 4);
  const auto fa = frames_of(id_of(Kind::kStepTelemetry, 8), 1, a);
  const auto fb = frames_of(id_of(Kind::kStepTelemetry, 9), 1, a);
  push(fa[0], 0);
  push(fb[0], 0);
  rx.expire(100);
  EXPECT_EQ(c().timeouts, 0u);
  rx.expire(101);
  EXPECT_EQ(c().timeouts, 2u);
  rx.expire(500);
  EXPECT_EQ(c().timeouts, 2u) << "counted once";
  // Both slots are free: two new senders fit.
  push_all(frames_of(id_of(Kind::kHeartbeat, 20), 0, a), 600);
  push_all(frames_of(id_of(Kind::kHeartbeat, 21), 0, a), 600);
  EXPECT_EQ(done.size(), 2u);
  expect_only(&RxCounters::timeouts, 2);
}

TEST_F(Rx, ClockWrapIsNotATimeout) {
  const auto a = pattern(40, 4);
  const auto fa = frames_of(id_of(Kind::kStepTelemetry, 8), 1, a);
  uint32_t now = 0xFFFFFFF0u;
  for (const auto& f : fa) {
    push(f, now);
    now += 10;  // crosses 0
  }
  ASSERT_EQ(done.size(), 1u);
  EXPECT_EQ(c().dropped(), 0u);
}

TEST_F(Rx, ContinuationWithoutStartIsCounted) {
  const auto fa = frames_of(id_of(Kind::kStepTelemetry, 8), 1, pattern(40, 4));
  for (size_t i = 1; i < fa.size(); ++i) {
    push(fa[i], 1);
  }
  EXPECT_TRUE(done.empty());
  expect_only(&RxCounters::missing_start, static_cast<uint32_t>(fa.size() - 1));
}

TEST_F(Rx, NewStartInterruptsAnUnfinishedTransfer) {
  const auto a = pattern(40, 4);
  const auto b = pattern(45, 5);
  const auto fa = frames_of(id_of(Kind::kStepTelemetry, 8), 1, a);
  const auto fb = frames_of(id_of(Kind::kStepTelemetry, 8), 2, b);
  push(fa[0], 1);
  push(fa[1], 1);
  push_all(fb, 2);
  ASSERT_EQ(done.size(), 1u);
  EXPECT_EQ(done[0].payload, b);
  expect_only(&RxCounters::interrupted, 1);
  // Late frames of the abandoned transfer: wrong transfer id, not a start.
  push(fa[2], 3);
  EXPECT_EQ(c().missing_start, 1u);
}

TEST_F(Rx, RunningOutOfSlotsDropsTheNewcomerOnly) {
  init(2, false);
  const auto a = pattern(40, 4);
  const auto f1 = frames_of(id_of(Kind::kStepTelemetry, 1), 0, a);
  const auto f2 = frames_of(id_of(Kind::kStepTelemetry, 2), 0, a);
  const auto f3 = frames_of(id_of(Kind::kStepTelemetry, 3), 0, a);
  for (size_t i = 0; i < f1.size(); ++i) {
    push(f1[i], 1);
    push(f2[i], 1);
    push(f3[i], 1);
  }
  ASSERT_EQ(done.size(), 2u);
  EXPECT_EQ(c().no_free_slot, 1u);
  EXPECT_EQ(c().missing_start, f3.size() - 1);
  // Completed transfers give their slots away: sender 3 now fits.
  push_all(f3, 2);
  EXPECT_EQ(done.size(), 3u);
  EXPECT_EQ(done.back().source, 3);
}

TEST_F(Rx, FiltersByDestinationUnlessPromiscuous) {
  const auto a = pattern(20, 1);
  push_all(frames_of(id_of(Kind::kConfigSet, 127, 4), 0, a), 1);  // another board
  EXPECT_TRUE(done.empty());
  EXPECT_EQ(c().ignored, 4u);  // 20 bytes + CRC = 4 frames
  push_all(frames_of(id_of(Kind::kConfigSet, 127, kLocal), 0, a), 1);
  push_all(frames_of(id_of(Kind::kConfigSet, 127, 0), 1, a), 1);  // every board
  EXPECT_EQ(done.size(), 2u);
  EXPECT_EQ(c().dropped(), 0u);
  init(4, true);
  done.clear();
  push_all(frames_of(id_of(Kind::kConfigSet, 127, 4), 0, a), 1);
  EXPECT_EQ(done.size(), 1u);
  EXPECT_EQ(c().ignored, 0u);
}

TEST_F(Rx, MalformedFramesAreCounted) {
  CanFrame f;
  f.id = id_of(Kind::kHeartbeat, 3);
  f.len = 0;
  push(f, 1);  // no tail byte
  f.len = 9;
  push(f, 1);  // > 8
  f.len = 2;
  f.data[1] = bus::make_tail(true, true, true, 0);
  f.id |= 1u;  // reserved bit
  push(f, 1);
  f.id = (12u << 20) | (3u << 6);  // unknown kind
  push(f, 1);
  // Short start frame and short middle frame.
  auto fa = frames_of(id_of(Kind::kHeartbeat, 3), 1, pattern(30, 1));
  auto short_start = fa[0];
  short_start.len = 5;
  short_start.data[4] = fa[0].data[7];
  push(short_start, 1);
  auto fb = frames_of(id_of(Kind::kHeartbeat, 4), 1, pattern(30, 1));
  fb[1].len = 6;
  fb[1].data[5] = bus::make_tail(false, false, false, 1);
  push_all(fb, 1);
  EXPECT_TRUE(done.empty());
  expect_only(&RxCounters::malformed, 6);
  bus::RxTransfer t;
  EXPECT_FALSE(rx.push(fa[0], 1, nullptr));
  EXPECT_FALSE(rx.push(fa[0], 1, &t));
}

TEST_F(Rx, InitRejectsBadConfiguration) {
  bus::Reassembler r;
  bus::RxConfig cfg;
  EXPECT_FALSE(r.init(nullptr, 1, cfg));
  EXPECT_FALSE(r.init(slots_, 0, cfg));
  cfg.timeout_ms = 0;
  EXPECT_FALSE(r.init(slots_, 1, cfg));
  cfg.timeout_ms = 100;
  cfg.local_node_id = 128;
  EXPECT_FALSE(r.init(slots_, 1, cfg));
}
