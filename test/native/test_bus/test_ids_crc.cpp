#include <gtest/gtest.h>

#include "bus/can_id.h"
#include "bus/crc16.h"
#include "bus_test_util.h"

using bus::CanId;
using bus::IdError;
using bus::Kind;

TEST(BusId, RoundTripsEveryKindAndNode) {
  for (uint8_t k = 0; k < bus::kKindCount; ++k) {
    const Kind kind = static_cast<Kind>(k);
    for (unsigned src = 1; src <= 127; src += 9) {
      for (unsigned dst : {0u, 1u, 64u, 127u}) {
        CanId id;
        id.priority = bus::default_priority(kind);
        id.kind = kind;
        id.source = static_cast<uint8_t>(src);
        id.destination = static_cast<uint8_t>(dst);
        uint32_t raw = 0;
        const bool ok = bus::make_id(id, &raw);
        const bool expect_ok = bus::addressing(kind) == bus::Addressing::kRequest ||
                               (bus::addressing(kind) == bus::Addressing::kBroadcast) == (dst == 0);
        ASSERT_EQ(ok, expect_ok) << int(k) << " " << src << " " << dst;
        if (!ok) {
          continue;
        }
        EXPECT_EQ(raw & ~bus::kExtendedIdMask, 0u);
        CanId back;
        ASSERT_EQ(bus::parse_id(raw, &back), IdError::kOk);
        EXPECT_EQ(back.kind, kind);
        EXPECT_EQ(back.source, src);
        EXPECT_EQ(back.destination, dst);
        EXPECT_EQ(back.priority, id.priority);
      }
    }
  }
}

TEST(BusId, LayoutMatchesTheDocumentedBits) {
  CanId id;
  id.priority = 5;
  id.kind = Kind::kStepTelemetry;
  id.source = 12;
  uint32_t raw = 0;
  ASSERT_TRUE(bus::make_id(id, &raw));
  EXPECT_EQ(raw, (5u << 26) | (8u << 20) | (12u << 6));
  id.kind = Kind::kConfigSet;
  id.priority = 2;
  id.source = 127;
  id.destination = 3;
  ASSERT_TRUE(bus::make_id(id, &raw));
  EXPECT_EQ(raw, (2u << 26) | (2u << 20) | (3u << 13) | (127u << 6));
}

TEST(BusId, IrShareOfAnyBoardBeatsEveryOtherMessageOfAnyBoard) {
  const uint32_t worst_ir = bus_test::id_of(Kind::kIrShare, 127);
  for (uint8_t k = 1; k < bus::kKindCount; ++k) {
    const Kind kind = static_cast<Kind>(k);
    const uint8_t dst = bus::addressing(kind) == bus::Addressing::kBroadcast ? 0 : 1;
    EXPECT_LT(worst_ir, bus_test::id_of(kind, 1, dst)) << int(k);
    EXPECT_GT(bus::default_priority(kind), 0u);
  }
  EXPECT_EQ(bus::default_priority(Kind::kIrShare), 0u);
}

TEST(BusId, RejectsBrokenIdentifiers) {
  CanId out;
  const uint32_t good = bus_test::id_of(Kind::kHeartbeat, 3);
  EXPECT_EQ(bus::parse_id(good, &out), IdError::kOk);
  EXPECT_EQ(bus::parse_id(good | 1u, &out), IdError::kReservedBits);
  EXPECT_EQ(bus::parse_id(good | 0x20000000u, &out), IdError::kReservedBits);
  EXPECT_EQ(bus::parse_id(good & ~(0x7Fu << 6), &out), IdError::kBadSource);  // source 0
  EXPECT_EQ(bus::parse_id((uint32_t{bus::kKindCount} << 20) | (3u << 6), &out), IdError::kUnknownKind);
  EXPECT_EQ(bus::parse_id(good | (5u << 13), &out), IdError::kBadDestination);  // broadcast kind, dest 5
  const uint32_t reply_to_nobody = (2u << 26) | (5u << 20) | (3u << 6);         // ConfigReply, dest 0
  EXPECT_EQ(bus::parse_id(reply_to_nobody, &out), IdError::kBadDestination);
  CanId bad;
  bad.kind = Kind::kIrShare;
  bad.source = 1;
  bad.priority = 8;
  uint32_t raw = 0xDEAD;
  EXPECT_FALSE(bus::make_id(bad, &raw));
  EXPECT_EQ(raw, 0xDEADu);
  bad.priority = 0;
  bad.source = 128;
  EXPECT_FALSE(bus::make_id(bad, &raw));
}

TEST(BusId, TransferKeyIgnoresOnlyPriority) {
  const uint32_t a = bus_test::id_of(Kind::kConfigSet, 127, 3);
  EXPECT_EQ(bus::transfer_key(a), bus::transfer_key(a ^ (7u << 26)));
  EXPECT_NE(bus::transfer_key(a), bus::transfer_key(bus_test::id_of(Kind::kConfigSet, 127, 4)));
  EXPECT_NE(bus::transfer_key(a), bus::transfer_key(bus_test::id_of(Kind::kConfigSet, 126, 3)));
  EXPECT_NE(bus::transfer_key(a), bus::transfer_key(bus_test::id_of(Kind::kConfigGet, 127, 3)));
}

TEST(BusCrc, IsCcittFalse) {
  const uint8_t check[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
  EXPECT_EQ(bus::crc16_add(bus::kCrcInitial, check, sizeof(check)), 0x29B1u);
  EXPECT_EQ(bus::crc16_add(bus::kCrcInitial, check, 0), 0xFFFFu);
  // Incremental equals one shot.
  uint16_t c = bus::crc16_add(bus::kCrcInitial, check, 4);
  c = bus::crc16_add(c, check + 4, 5);
  EXPECT_EQ(c, 0x29B1u);
  // Payload followed by its big-endian CRC leaves 0 (the receiver's check).
  const uint8_t with_crc[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9', 0x29, 0xB1};
  EXPECT_EQ(bus::crc16_add(bus::kCrcInitial, with_crc, sizeof(with_crc)), 0u);
  EXPECT_EQ(bus::crc16_add(0x1234u, nullptr, 3), 0x1234u);
}
