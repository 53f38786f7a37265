#include "config_store.h"

#include <Arduino.h>
#include <avr/eeprom.h>
#include <string.h>

#include "bus/crc16.h"

namespace {

constexpr uint16_t kMagic = 0xCB1A;
constexpr uint8_t kLayoutVersion = 2U;  // 2: params and decimation moved to the link blob
constexpr uint32_t kBase = 0U;          // EEPROM offset

struct __attribute__((packed)) Header {
  uint16_t magic;
  uint8_t version;
  uint16_t size;  // sizeof(StoredConfig) when written
};

constexpr uint32_t kCrcOffset = kBase + sizeof(Header) + sizeof(StoredConfig);
static_assert(kCrcOffset + 2U <= kLinkBlobOffset, "identity area ends before the link blob");
constexpr size_t kEepromSize = 2048U;
static_assert(kLinkBlobOffset + boardlink::slot_area_size(boardlink::kBlobSize) <= kEepromSize,
              "both slots fit the 2 KB EEPROM emulation");
static_assert(sizeof(StoredConfig) < 0xFFFFU, "size field");

uint16_t crc_of(const Header& h, const StoredConfig& c) {
  uint16_t crc = bus::crc16_add(bus::kCrcInitial, reinterpret_cast<const uint8_t*>(&h), sizeof(h));
  return bus::crc16_add(crc, reinterpret_cast<const uint8_t*>(&c), sizeof(c));
}

bool plausible(const StoredConfig& c) {
  if (c.board_id < 1U || c.board_id > 127U) return false;
  if (c.neighbour_count > board::kMaxNeighbours || c.tentacles > board::kTentacles || c.protocell > 1U) return false;
  for (uint8_t i = 0; i < c.neighbour_count; ++i) {
    if (c.neighbours[i] < 1U || c.neighbours[i] > 127U || c.neighbours[i] == c.board_id) return false;
  }
  return true;
}

uint32_t timeouts = 0U;
bool medium_failed = false;

// eeprom_write_block with a bounded wait: each changed byte pair (aligned
// 16 bits, as the core writes them) waits at most kEepromReadyTimeoutUs for
// the controller to be ready before the core writes it. The core then waits
// for that one word (its write time, ~0.1-1.5 ms on the MK20).
bool write_bounded(uint32_t offset, const uint8_t* src, size_t len) {
  if (medium_failed) return false;
  size_t i = 0U;
  while (i < len) {
    const uint32_t at = offset + static_cast<uint32_t>(i);
    const bool pair = (at & 1U) == 0U && i + 1U < len;
    uint8_t cur[2] = {};
    eeprom_read_block(cur, reinterpret_cast<const void*>(at), pair ? 2U : 1U);
    const bool same = cur[0] == src[i] && (!pair || cur[1] == src[i + 1U]);
    if (!same) {
      const uint32_t t0 = micros();
      while (eeprom_is_ready() == 0) {
        if (micros() - t0 > kEepromReadyTimeoutUs) {
          ++timeouts;
          medium_failed = true;
          return false;
        }
      }
      if (pair) {
        const uint16_t w = static_cast<uint16_t>(src[i] | (src[i + 1U] << 8));
        eeprom_write_word(reinterpret_cast<uint16_t*>(at), w);
      } else {
        eeprom_write_byte(reinterpret_cast<uint8_t*>(at), src[i]);
      }
    }
    i += pair ? 2U : 1U;
  }
  return true;
}

}  // namespace

uint32_t eeprom_timeouts() { return timeouts; }

bool config_erase_link_area() {
  uint8_t ff[32];
  memset(ff, 0xFF, sizeof(ff));
  for (uint32_t at = kLinkBlobOffset; at < kEepromSize; at += sizeof(ff)) {
    const size_t n = kEepromSize - at < sizeof(ff) ? kEepromSize - at : sizeof(ff);
    if (!write_bounded(at, ff, n)) return false;
  }
  return true;
}

ConfigLoad config_load(StoredConfig* out) {
  *out = StoredConfig{};
  Header h{};
  eeprom_read_block(&h, reinterpret_cast<const void*>(kBase), sizeof(h));
  if (h.magic == 0xFFFFU) return ConfigLoad::kBlank;   // erased flash reads as ones
  if (h.magic != kMagic) return ConfigLoad::kForeign;  // not written by this firmware
  if (h.version != kLayoutVersion || h.size != sizeof(StoredConfig)) return ConfigLoad::kCorrupt;
  StoredConfig c;
  eeprom_read_block(&c, reinterpret_cast<const void*>(kBase + sizeof(Header)), sizeof(c));
  uint16_t stored_crc = 0;
  eeprom_read_block(&stored_crc, reinterpret_cast<const void*>(kCrcOffset), sizeof(stored_crc));
  if (stored_crc != crc_of(h, c) || !plausible(c)) return ConfigLoad::kCorrupt;
  *out = c;
  return ConfigLoad::kOk;
}

bool config_save(const StoredConfig& c) {
  if (!plausible(c)) return false;
  const Header h{kMagic, kLayoutVersion, static_cast<uint16_t>(sizeof(StoredConfig))};
  const uint16_t crc = crc_of(h, c);
  // Unchanged bytes are skipped, sparing the FlexRAM's wear.
  if (!write_bounded(kBase, reinterpret_cast<const uint8_t*>(&h), sizeof(h)) ||
      !write_bounded(kBase + sizeof(Header), reinterpret_cast<const uint8_t*>(&c), sizeof(c)) ||
      !write_bounded(kCrcOffset, reinterpret_cast<const uint8_t*>(&crc), sizeof(crc)))
    return false;
  StoredConfig back;
  return config_load(&back) == ConfigLoad::kOk && memcmp(&back, &c, sizeof(c)) == 0;
}

void config_apply(const StoredConfig& s, board::BoardConfig* cfg) {
  cfg->board_id = s.board_id;
  cfg->protocell = s.protocell != 0U;
  cfg->tentacles = s.tentacles;
  cfg->seed = s.seed;
  cfg->neighbour_count = s.neighbour_count;
  for (uint8_t i = 0; i < board::kMaxNeighbours; ++i) cfg->neighbours[i] = s.neighbours[i];
}

bool EepromMedium::read(size_t offset, uint8_t* buf, size_t len) {
  if (buf == nullptr || offset + len > kEepromSize - kLinkBlobOffset) return false;
  eeprom_read_block(buf, reinterpret_cast<const void*>(kLinkBlobOffset + offset), len);
  return true;
}

bool EepromMedium::write(size_t offset, const uint8_t* buf, size_t len) {
  if (buf == nullptr || offset + len > kEepromSize - kLinkBlobOffset) return false;
  // TwoSlotStore reads the slot back after the commit.
  return write_bounded(static_cast<uint32_t>(kLinkBlobOffset + offset), buf, len);
}
