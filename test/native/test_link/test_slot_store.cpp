// TwoSlotStore: power lost at every byte of a configuration write leaves the
// old or the new configuration, never nothing; unchanged saves do not write;
// the sequence number counts the writes across restarts.
#include <gtest/gtest.h>

#include <cstring>
#include <vector>

#include "../support/ram_medium.h"
#include "bus/crc16.h"
#include "link/board_link.h"
#include "link/slot_store.h"

namespace {

using boardlink::BlobError;
using boardlink::StoredLinkConfig;
using boardlink::TwoSlotStore;
using cbla_test::RamMedium;

constexpr size_t kCap = boardlink::kBlobSize;
constexpr size_t kBase = 16U;  // slots need not start at 0
constexpr size_t kMediumSize = kBase + boardlink::slot_area_size(kCap) + 8U;

// A valid blob whose Protocell ridge and decimation tell the versions apart.
std::vector<uint8_t> blob(float ridge, uint16_t decimation) {
  StoredLinkConfig c;
  c.present[0] = true;
  c.params[0] = cbla::EngineParams::protocell_defaults();
  c.params[0].ridge = ridge;
  c.decimation[0] = decimation;
  std::vector<uint8_t> out(kCap);
  size_t len = 0;
  EXPECT_TRUE(boardlink::encode_blob(c, out.data(), out.size(), &len));
  out.resize(len);
  return out;
}

// What the next boot finds: a fresh store object on the same bytes.
enum class Found { kMissing, kCorrupt, kOld, kNew, kOther };

Found boot_and_load(RamMedium& m, const std::vector<uint8_t>& old_blob, const std::vector<uint8_t>& new_blob) {
  m.powered_off = false;
  m.budget = -1;
  TwoSlotStore s(&m, kBase, kCap);
  uint8_t buf[kCap];
  size_t len = 0;
  if (!s.load(buf, sizeof(buf), &len)) return Found::kMissing;
  StoredLinkConfig c;
  if (len == 0 || boardlink::decode_blob(buf, len, &c) != BlobError::kOk) return Found::kCorrupt;
  if (len == old_blob.size() && std::memcmp(buf, old_blob.data(), len) == 0) return Found::kOld;
  if (len == new_blob.size() && std::memcmp(buf, new_blob.data(), len) == 0) return Found::kNew;
  return Found::kOther;
}

TEST(TwoSlotStore, BlankIsMissingAndGarbageIsCorrupt) {
  RamMedium m(kMediumSize);
  TwoSlotStore s(&m, kBase, kCap);
  uint8_t buf[kCap];
  size_t len = 99;
  EXPECT_FALSE(s.load(buf, sizeof(buf), &len)) << "erased EEPROM: nothing stored";
  EXPECT_EQ(len, 0U);
  EXPECT_EQ(s.writes(), 0U);
  m.bytes[kBase + 40] = 0x00U;  // one byte that is not erased and no valid slot
  EXPECT_TRUE(s.load(buf, sizeof(buf), &len)) << "something is stored";
  EXPECT_EQ(len, 0U) << "...but unreadable: corrupt, not missing";
}

TEST(TwoSlotStore, SavesAlternateSlotsAndCountWritesAcrossRestarts) {
  RamMedium m(kMediumSize);
  const auto a = blob(0.01f, 3), b = blob(0.02f, 4), c = blob(0.03f, 5);
  {
    TwoSlotStore s(&m, kBase, kCap);
    ASSERT_TRUE(s.save(a.data(), a.size()));
    EXPECT_EQ(s.newest_slot(), 0);
    ASSERT_TRUE(s.save(b.data(), b.size()));
    EXPECT_EQ(s.newest_slot(), 1);
    EXPECT_EQ(s.writes(), 2U);
  }
  EXPECT_EQ(boot_and_load(m, a, b), Found::kNew);
  TwoSlotStore s(&m, kBase, kCap);
  uint8_t buf[kCap];
  size_t len = 0;
  ASSERT_TRUE(s.load(buf, sizeof(buf), &len));
  EXPECT_EQ(s.writes(), 2U) << "the wear count survives a restart";
  ASSERT_TRUE(s.save(c.data(), c.size()));
  EXPECT_EQ(s.newest_slot(), 0);
  EXPECT_EQ(s.writes(), 3U);
  EXPECT_EQ(boot_and_load(m, b, c), Found::kNew);
  // Bytes outside the slot area are never touched.
  for (size_t i = 0; i < kBase; ++i) EXPECT_EQ(m.bytes[i], 0xFFU);
  for (size_t i = kBase + boardlink::slot_area_size(kCap); i < m.bytes.size(); ++i) EXPECT_EQ(m.bytes[i], 0xFFU);
}

TEST(TwoSlotStore, AnUnchangedSaveDoesNotWrite) {
  RamMedium m(kMediumSize);
  const auto a = blob(0.01f, 3);
  TwoSlotStore s(&m, kBase, kCap);
  ASSERT_TRUE(s.save(a.data(), a.size()));
  const size_t written = m.bytes_written;
  ASSERT_TRUE(s.save(a.data(), a.size()));
  EXPECT_EQ(m.bytes_written, written);
  EXPECT_EQ(s.writes(), 1U);
}

// The power cut: for every byte offset of a write (and with the
// interrupted byte left as garbage or not), the next boot loads the old
// configuration or the new one, and the new one only once the write is done.
void cut_at_every_byte(bool from_second_slot, bool torn_garbage) {
  const auto before_old = blob(0.005f, 2), old_blob = blob(0.01f, 3), new_blob = blob(0.02f, 4);
  RamMedium pristine(kMediumSize);
  {
    TwoSlotStore s(&pristine, kBase, kCap);
    if (from_second_slot) {
      ASSERT_TRUE(s.save(before_old.data(), before_old.size()));
    }
    ASSERT_TRUE(s.save(old_blob.data(), old_blob.size()));
  }
  // How many bytes a complete save writes.
  RamMedium probe = pristine;
  probe.bytes_written = 0;
  {
    TwoSlotStore s(&probe, kBase, kCap);
    ASSERT_TRUE(s.save(new_blob.data(), new_blob.size()));
  }
  const size_t total = probe.bytes_written;
  ASSERT_EQ(total, new_blob.size() + boardlink::kSlotOverhead + 2U) << "invalidate (2) + contents + magic (2)";
  size_t old_seen = 0, new_seen = 0;
  for (size_t cut = 0; cut <= total; ++cut) {
    RamMedium m = pristine;
    m.budget = static_cast<long>(cut);
    m.torn_garbage = torn_garbage;
    {
      TwoSlotStore s(&m, kBase, kCap);
      const bool ok = s.save(new_blob.data(), new_blob.size());
      EXPECT_EQ(ok, cut == total) << "cut " << cut;
    }
    const Found f = boot_and_load(m, old_blob, new_blob);
    if (cut < total) {
      EXPECT_EQ(f, Found::kOld) << "power lost after " << cut << " of " << total << " bytes";
      old_seen += f == Found::kOld;
    } else {
      EXPECT_EQ(f, Found::kNew);
      new_seen += f == Found::kNew;
    }
    // And the board goes on: the next save after the restart works.
    TwoSlotStore again(&m, kBase, kCap);
    uint8_t buf[kCap];
    size_t len = 0;
    ASSERT_TRUE(again.load(buf, sizeof(buf), &len));
    EXPECT_FALSE(again.newer_copy_damaged()) << "a torn save is not damage (cut " << cut << ")";
    const auto next = blob(0.04f, 6);
    ASSERT_TRUE(again.save(next.data(), next.size())) << "cut " << cut;
    EXPECT_EQ(boot_and_load(m, old_blob, next), Found::kNew) << "cut " << cut;
  }
  EXPECT_EQ(old_seen, total);
  EXPECT_EQ(new_seen, 1U);
}

TEST(TwoSlotStore, PowerLostAtAnyByteKeepsTheOldConfigFirstSlot) { cut_at_every_byte(false, false); }
TEST(TwoSlotStore, PowerLostAtAnyByteKeepsTheOldConfigSecondSlot) { cut_at_every_byte(true, false); }
TEST(TwoSlotStore, PowerLostAtAnyByteWithATornByteKeepsTheOldConfig) {
  cut_at_every_byte(false, true);
  cut_at_every_byte(true, true);
}

TEST(TwoSlotStore, SequenceNumberWrapsWithoutLosingTheNewest) {
  RamMedium m(kMediumSize);
  const auto a = blob(0.01f, 3), b = blob(0.02f, 4);
  TwoSlotStore s(&m, kBase, kCap);
  ASSERT_TRUE(s.save(a.data(), a.size()));
  // Give slot 0 the sequence number 0xFFFFFFFF (and a matching CRC) by hand.
  uint8_t* slot = &m.bytes[kBase];
  for (int i = 0; i < 4; ++i) slot[2 + i] = 0xFFU;
  uint16_t crc = bus::crc16_add(bus::kCrcInitial, slot + 2, boardlink::kSlotHeader - 2U + a.size());
  slot[boardlink::kSlotHeader + a.size()] = static_cast<uint8_t>(crc >> 8);
  slot[boardlink::kSlotHeader + a.size() + 1] = static_cast<uint8_t>(crc & 0xFFU);
  TwoSlotStore t(&m, kBase, kCap);
  uint8_t buf[kCap];
  size_t len = 0;
  ASSERT_TRUE(t.load(buf, sizeof(buf), &len));
  ASSERT_EQ(t.writes(), 0xFFFFFFFFU);
  ASSERT_TRUE(t.save(b.data(), b.size()));  // sequence 0 now, in slot 1
  EXPECT_EQ(t.newest_slot(), 1);
  EXPECT_EQ(boot_and_load(m, a, b), Found::kNew) << "0 comes after 0xFFFFFFFF";
}

}  // namespace
