// Board identity and configuration in the MK20's EEPROM emulation (2 KB
// FlexRAM, the Teensy core's eeprom_* functions). Two areas (docs/firmware.md):
//
// - offset 0: identity, set at commissioning: a header with magic, layout
//   version and payload size, StoredConfig, a CRC-16/CCITT-FALSE over
//   header + payload;
// - offset kLinkBlobOffset: the bus-configurable part (engine parameters per
//   node, telemetry decimation) as boardlink's versioned, CRC-protected blob,
//   kept in two slots with a sequence number (link/slot_store.h) so power
//   lost in the middle of a write leaves the previous configuration; written
//   when a ConfigSet / TelemetryRate changes something, loaded and checked
//   by BoardLink::attach().
//
// Anything that does not check out (blank chip, older layout, torn write)
// gives the defaults, and FAULT_CONFIG_CORRUPT is reported -- except content
// that is not this firmware's at all (another sketch ran before: no magic of
// ours), which is replaced once, without a fault.
//
// Every write waits for the EEPROM controller a bounded time
// (kEepromReadyTimeoutUs per written word; the core's eeprom_write_* wait
// with no timeout): a controller that never gets ready fails the save, and
// the medium stays failed for the rest of this run, instead of hanging
// loop() into a watchdog reset.
#pragma once
#include <stddef.h>
#include <stdint.h>

#include "board/board.h"
#include "link/board_link.h"
#include "link/slot_store.h"

// Packed: the CRC and the read-back compare cover every byte, so no padding.
struct __attribute__((packed)) StoredConfig {
  uint8_t board_id = 1U;  // CAN node id, 1..127
  uint8_t neighbour_count = 0U;
  uint8_t neighbours[board::kMaxNeighbours] = {};
  uint8_t tentacles = board::kTentacles;  // nodes fitted on this board
  uint8_t protocell = 1U;
  uint32_t seed = 1U;
};

enum class ConfigLoad : uint8_t { kOk, kBlank, kCorrupt, kForeign };

ConfigLoad config_load(StoredConfig* out);  // defaults in *out unless kOk
bool config_save(const StoredConfig& c);    // false if a write failed or the read-back differs
// Erases both link blob slots (reads as "nothing stored"): foreign content.
bool config_erase_link_area();
// Longest wait for the EEPROM controller before one word is written.
constexpr uint32_t kEepromReadyTimeoutUs = 20000U;
// EEPROM writes given up since boot: the controller was not ready in time.
uint32_t eeprom_timeouts();
// Applies the stored identity onto the board application's config.
void config_apply(const StoredConfig& s, board::BoardConfig* cfg);

constexpr uint32_t kLinkBlobOffset = 512U;

// The EEPROM emulation as the two-slot store's raw medium: offsets relative
// to kLinkBlobOffset; eeprom_write_block skips unchanged bytes.
class EepromMedium final : public boardlink::ByteMedium {
 public:
  bool read(size_t offset, uint8_t* buf, size_t len) override;
  bool write(size_t offset, const uint8_t* buf, size_t len) override;
};

// boardlink::ConfigStore for the link blob: two slots on EepromMedium.
class EepromConfigStore final : public boardlink::ConfigStore {
 public:
  bool load(uint8_t* buf, size_t cap, size_t* len) override { return slots_.load(buf, cap, len); }
  bool save(const uint8_t* buf, size_t len) override { return slots_.save(buf, len); }
  uint32_t writes() const override { return slots_.writes(); }
  bool newer_copy_damaged() const override { return slots_.newer_copy_damaged(); }

 private:
  EepromMedium medium_;
  boardlink::TwoSlotStore slots_{&medium_, 0U, boardlink::kBlobSize};
};
