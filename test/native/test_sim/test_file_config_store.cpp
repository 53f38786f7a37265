// The simulator's file config store: the EEPROM's two-slot layout in a file.
// A write cut at any byte leaves the previous configuration for the next
// start; an emptied or truncated file is a corrupt store, not an empty one.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "../support/env_hal.h"
#include "board/board.h"
#include "file_config_store.h"
#include "link/board_link.h"

namespace {

using cbla::sim::FileConfigStore;

std::string temp_path(const char* tag) {
  return std::string(::testing::TempDir()) + "cbla_store_" + tag + "_" + std::to_string(::getpid()) + ".bin";
}

std::vector<uint8_t> read_file(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  return std::vector<uint8_t>(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

void write_file(const std::string& p, const std::vector<uint8_t>& bytes) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
}

std::vector<uint8_t> blob(float ridge) {
  boardlink::StoredLinkConfig c;
  c.present[0] = true;
  c.params[0] = cbla::EngineParams::protocell_defaults();
  c.params[0].ridge = ridge;
  c.decimation[0] = 10U;
  std::vector<uint8_t> out(boardlink::kBlobSize);
  size_t len = 0;
  EXPECT_TRUE(boardlink::encode_blob(c, out.data(), out.size(), &len));
  return out;
}

// What a restarted simulator reads from the file: the ridge, 0 when nothing
// is stored, -1 when the store is corrupt.
float next_boot_ridge(const std::string& path) {
  FileConfigStore s(path);
  uint8_t buf[boardlink::kBlobSize];
  size_t len = 0;
  if (!s.load(buf, sizeof(buf), &len)) return 0.0f;
  boardlink::StoredLinkConfig c;
  if (len == 0 || boardlink::decode_blob(buf, len, &c) != boardlink::BlobError::kOk) return -1.0f;
  return c.params[0].ridge;
}

TEST(FileConfigStore, AWriteCutAtAnyByteLeavesThePreviousConfig) {
  const std::string path = temp_path("cut");
  std::remove(path.c_str());
  const auto a = blob(0.02f), b = blob(0.05f);
  {
    FileConfigStore s(path);
    ASSERT_TRUE(s.save(a.data(), a.size()));
  }
  const std::vector<uint8_t> before = read_file(path);
  ASSERT_EQ(before.size(), FileConfigStore::kImageSize);
  const size_t total = a.size() + boardlink::kSlotOverhead + 2U;
  for (size_t cut = 0; cut <= total; ++cut) {
    write_file(path, before);
    {
      FileConfigStore s(path);
      s.medium().cut_next_write_after(cut);
      EXPECT_EQ(s.save(b.data(), b.size()), cut >= total) << "cut " << cut;
      EXPECT_EQ(s.medium().power_lost(), cut < total);
    }
    EXPECT_EQ(next_boot_ridge(path), cut < total ? 0.02f : 0.05f) << "power lost after " << cut << " bytes";
  }
  std::remove(path.c_str());
}

// Issue 12, defect 6: a 0-byte store file was read as "nothing stored".
TEST(FileConfigStore, AnEmptyOrTruncatedFileIsCorruptAndRaisesTheFault) {
  const std::string path = temp_path("empty");
  for (int variant = 0; variant < 2; ++variant) {
    std::remove(path.c_str());
    if (variant == 0) {
      write_file(path, {});
    } else {
      FileConfigStore s(path);
      const auto a = blob(0.02f);
      ASSERT_TRUE(s.save(a.data(), a.size()));
      std::vector<uint8_t> bytes = read_file(path);
      bytes.resize(bytes.size() / 3);  // cut at a third
      write_file(path, bytes);
    }
    FileConfigStore store(path);
    cbla_test::EnvHal hal(1U);
    board::Board b;
    boardlink::BoardLink link;
    boardlink::LinkConfig lc;
    lc.node_id = 3U;
    lc.write_defaults_on_missing = false;
    ASSERT_TRUE(link.init(lc, &store));
    board::BoardConfig cfg;
    cfg.board_id = 3U;
    const char* why = nullptr;
    ASSERT_TRUE(b.init(&hal, link.sink(), cfg, &why));
    EXPECT_EQ(link.attach(&b, 0U), boardlink::LoadResult::kCorrupt) << "variant " << variant;
    EXPECT_EQ(link.counters().store_faults, 1U);
    EXPECT_NE(link.fault_flags() & (1U << cbla_FaultCode_FAULT_CONFIG_CORRUPT), 0U);
  }
  // No file at all is a first start: nothing stored, no fault.
  std::remove(path.c_str());
  EXPECT_EQ(next_boot_ridge(path), 0.0f);
}

// Issue 22 R6: the newest slot with a whole commit mark but a bad CRC (a
// flipped byte, or the file cut inside it) is damage, not a torn save: the
// configuration before it is loaded, and the board says so.
TEST(FileConfigStore, ADamagedNewestCopyIsFlaggedNotSilentlyRolledBack) {
  const std::string path = temp_path("damaged");
  const auto a = blob(0.02f), b = blob(0.05f);
  for (int variant = 0; variant < 3; ++variant) {
    std::remove(path.c_str());
    size_t newest_at = 0;
    {
      FileConfigStore s(path);
      ASSERT_TRUE(s.save(a.data(), a.size()));  // slot 0
      ASSERT_TRUE(s.save(b.data(), b.size()));  // slot 1, the newest
      newest_at = boardlink::kBlobSize + boardlink::kSlotOverhead;
    }
    std::vector<uint8_t> bytes = read_file(path);
    if (variant == 0) bytes[newest_at + boardlink::kSlotHeader + 5U] ^= 0x10U;           // one flipped payload bit
    if (variant == 1) bytes.resize(newest_at + boardlink::kSlotHeader + b.size() / 2U);  // cut inside it
    write_file(path, bytes);
    FileConfigStore store(path);
    cbla_test::EnvHal hal(1U);
    board::Board brd;
    boardlink::BoardLink link;
    boardlink::LinkConfig lc;
    lc.node_id = 3U;
    lc.write_defaults_on_missing = false;
    ASSERT_TRUE(link.init(lc, &store));
    board::BoardConfig cfg;
    cfg.board_id = 3U;
    const char* why = nullptr;
    ASSERT_TRUE(brd.init(&hal, link.sink(), cfg, &why));
    const boardlink::LoadResult lr = link.attach(&brd, 0U);
    const bool flagged = (link.fault_flags() & (1U << cbla_FaultCode_FAULT_CONFIG_CORRUPT)) != 0U;
    if (variant == 2) {  // intact: the newest, no fault
      EXPECT_EQ(lr, boardlink::LoadResult::kOk);
      EXPECT_FALSE(flagged);
      EXPECT_EQ(brd.engine(0)->params().ridge, 0.05f);
      continue;
    }
    EXPECT_EQ(lr, boardlink::LoadResult::kOlder) << "variant " << variant;
    EXPECT_TRUE(flagged) << "variant " << variant << ": the heartbeat's fault flags show it";
    EXPECT_EQ(link.counters().store_faults, 1U);
    EXPECT_EQ(brd.engine(0)->params().ridge, 0.02f) << "the configuration before the damaged one";
  }
  std::remove(path.c_str());
}

}  // namespace
