#include <gtest/gtest.h>

#include <vector>

#include "bus/transfer.h"
#include "bus_test_util.h"

using bus::CanFrame;
using bus::Kind;
using bus::TxQueue;
using bus_test::id_of;
using bus_test::pattern;

namespace {

std::vector<CanFrame> drain(TxQueue& q) {
  std::vector<CanFrame> out;
  while (const CanFrame* f = q.peek()) {
    out.push_back(*f);
    EXPECT_TRUE(q.pop());
  }
  EXPECT_FALSE(q.pop());
  return out;
}

}  // namespace

TEST(BusTx, SplitsPayloadsAtTheFrameBoundaries) {
  CanFrame storage[bus::kMaxTransferFrames];
  TxQueue q;
  ASSERT_TRUE(q.init(storage, bus::kMaxTransferFrames));
  const uint32_t id = id_of(Kind::kHeartbeat, 4);
  struct Case {
    uint16_t size;
    uint16_t frames;
  };
  // 7 bytes: single frame; 8 bytes + 2 CRC = 10 -> 2 frames; 12 + 2 = 14 -> 2;
  // 13 + 2 = 15 -> 3; maximum 384 + 2 -> 56.
  for (Case c : {Case{0, 1}, Case{1, 1}, Case{7, 1}, Case{8, 2}, Case{12, 2}, Case{13, 3},
                 Case{bus::kMaxTransferPayload, bus::kMaxTransferFrames}}) {
    SCOPED_TRACE(c.size);
    const auto payload = pattern(c.size, 3);
    ASSERT_TRUE(q.push_transfer(id, 9, payload.data(), c.size));
    EXPECT_EQ(bus::frames_for_payload(c.size), c.frames);
    const auto frames = drain(q);
    ASSERT_EQ(frames.size(), c.frames);
    std::vector<uint8_t> joined;
    for (size_t k = 0; k < frames.size(); ++k) {
      const CanFrame& f = frames[k];
      EXPECT_EQ(f.id, id);
      ASSERT_GE(f.len, 1);
      const uint8_t tail = f.data[f.len - 1];
      EXPECT_EQ((tail & bus::kTailStart) != 0, k == 0);
      EXPECT_EQ((tail & bus::kTailEnd) != 0, k + 1 == frames.size());
      EXPECT_EQ((tail & bus::kTailToggle) != 0, k % 2 == 0) << "toggle starts at 1 and alternates";
      EXPECT_EQ(tail & bus::kTransferIdMask, 9);
      if (k + 1 < frames.size()) {
        EXPECT_EQ(f.len, 8) << "all frames but the last are full";
      }
      joined.insert(joined.end(), f.data, f.data + f.len - 1);
    }
    if (c.frames == 1) {
      EXPECT_EQ(joined, payload);
    } else {
      ASSERT_EQ(joined.size(), payload.size() + 2);
      const uint16_t crc = bus::crc16_add(bus::kCrcInitial, payload.data(), payload.size());
      EXPECT_EQ(joined[payload.size()], crc >> 8);
      EXPECT_EQ(joined[payload.size() + 1], crc & 0xFF);
      joined.resize(payload.size());
      EXPECT_EQ(joined, payload);
    }
  }
  EXPECT_FALSE(q.push_transfer(id, 0, storage[0].data, bus::kMaxTransferPayload + 1));
  EXPECT_FALSE(q.push_transfer(id, 0, nullptr, 3));
  EXPECT_FALSE(q.push_transfer(0x20000000u, 0, nullptr, 0));
  EXPECT_EQ(q.counters().invalid, 3u);
  EXPECT_EQ(q.counters().overflow, 0u);
}

TEST(BusTx, LowestIdFirstAndFifoAmongEqualIds) {
  CanFrame storage[64];
  TxQueue q;
  ASSERT_TRUE(q.init(storage, 64));
  const uint32_t tele = id_of(Kind::kStepTelemetry, 2);
  const uint32_t hb = id_of(Kind::kHeartbeat, 2);
  const uint32_t ir5 = id_of(Kind::kIrShare, 5);
  const uint32_t ir2 = id_of(Kind::kIrShare, 2);
  const auto big = pattern(40, 1);  // 6 frames
  ASSERT_TRUE(q.push_transfer(tele, 1, big.data(), 40));
  const uint8_t a[] = {0xA1};
  const uint8_t b[] = {0xB2};
  const uint8_t c[] = {0xC3};
  ASSERT_TRUE(q.push_transfer(ir5, 0, a, 1));
  ASSERT_TRUE(q.push_transfer(hb, 0, big.data(), 10));  // 2 frames
  ASSERT_TRUE(q.push_transfer(ir5, 1, b, 1));
  ASSERT_TRUE(q.push_transfer(ir2, 0, c, 1));
  ASSERT_TRUE(q.push_transfer(tele, 2, big.data(), 8));  // 2 frames, after the first telemetry
  const auto out = drain(q);
  ASSERT_EQ(out.size(), 6u + 1 + 2 + 1 + 1 + 2);
  EXPECT_EQ(out[0].id, ir2);
  EXPECT_EQ(out[1].id, ir5);
  EXPECT_EQ(out[1].data[0], 0xA1) << "FIFO among equal ids";
  EXPECT_EQ(out[2].id, ir5);
  EXPECT_EQ(out[2].data[0], 0xB2);
  EXPECT_EQ(out[3].id, hb);
  EXPECT_EQ(out[4].id, hb);
  for (size_t i = 1; i < out.size(); ++i) {
    EXPECT_LE(out[i - 1].id, out[i].id);
  }
  // The two telemetry transfers leave one after the other, in frame order.
  for (size_t i = 5; i < 11; ++i) {
    EXPECT_EQ(out[i].data[out[i].len - 1] & bus::kTransferIdMask, 1) << i;
  }
  EXPECT_NE(out[5].data[7] & bus::kTailStart, 0);
  EXPECT_NE(out[10].data[out[10].len - 1] & bus::kTailEnd, 0);
  EXPECT_EQ(out[11].data[7] & bus::kTransferIdMask, 2);
}

TEST(BusTx, OverflowRefusesWholeTransfersAndCountsThem) {
  CanFrame storage[5];
  TxQueue q;
  ASSERT_TRUE(q.init(storage, 5));
  const uint32_t id = id_of(Kind::kStepTelemetry, 7);
  const auto p = pattern(20, 0);  // 20 + 2 -> 4 frames
  ASSERT_TRUE(q.push_transfer(id, 0, p.data(), 20));
  EXPECT_EQ(q.size(), 4u);
  EXPECT_FALSE(q.push_transfer(id, 1, p.data(), 20));  // needs 4, 1 free
  EXPECT_EQ(q.size(), 4u) << "nothing of a refused transfer is queued";
  EXPECT_EQ(q.counters().overflow, 1u);
  const uint8_t one[] = {1};
  EXPECT_TRUE(q.push_transfer(id_of(Kind::kIrShare, 7), 0, one, 1));  // fits the last frame
  EXPECT_FALSE(q.push_transfer(id_of(Kind::kIrShare, 7), 1, one, 1));
  EXPECT_EQ(q.counters().overflow, 2u);
  EXPECT_EQ(q.counters().transfers, 2u);
  EXPECT_EQ(q.counters().frames, 5u);
  EXPECT_EQ(q.peek()->id, id_of(Kind::kIrShare, 7));
  q.pop();
  q.pop();
  EXPECT_TRUE(q.push_transfer(id_of(Kind::kIrShare, 7), 1, one, 1));
  EXPECT_EQ(q.size(), 4u);
}

TEST(BusTx, InitRejectsBadStorage) {
  TxQueue q;
  CanFrame storage[1];
  EXPECT_FALSE(q.init(nullptr, 4));
  EXPECT_FALSE(q.init(storage, 0));
  EXPECT_EQ(q.peek(), nullptr);
  EXPECT_FALSE(q.push_transfer(0, 0, nullptr, 0)) << "uninitialised queue refuses";
}

TEST(BusSender, RollsTransferIdsPerKindAndChecksAddressing) {
  CanFrame storage[8];
  TxQueue q;
  ASSERT_TRUE(q.init(storage, 8));
  bus::Sender s;
  EXPECT_FALSE(s.init(&q, 0));
  EXPECT_FALSE(s.init(&q, 128));
  ASSERT_TRUE(s.init(&q, 9));
  const uint8_t p[] = {1, 2};
  for (int i = 0; i < 33; ++i) {
    ASSERT_TRUE(s.send(Kind::kIrShare, 0, p, 2));
    const CanFrame* f = q.peek();
    EXPECT_EQ(f->data[2] & bus::kTransferIdMask, i % 32);
    EXPECT_EQ(f->id, id_of(Kind::kIrShare, 9));
    q.pop();
  }
  EXPECT_EQ(s.next_transfer_id(Kind::kIrShare), 1);
  EXPECT_EQ(s.next_transfer_id(Kind::kHeartbeat), 0) << "independent per kind";
  EXPECT_FALSE(s.send(Kind::kHeartbeat, 5, p, 2)) << "broadcast kind with a destination";
  EXPECT_FALSE(s.send(Kind::kConfigReply, 0, p, 2)) << "reply without a destination";
  EXPECT_EQ(q.counters().invalid, 2u);
  EXPECT_EQ(s.next_transfer_id(Kind::kConfigReply), 0) << "refused transfers use no id";
  ASSERT_TRUE(s.send(Kind::kConfigReply, 127, p, 2));
  EXPECT_EQ(q.peek()->id, id_of(Kind::kConfigReply, 9, 127));
}
