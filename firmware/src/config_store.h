// Board identity and configuration in the MK20's EEPROM emulation (2 KB
// FlexRAM, the Teensy core's eeprom_* functions). Layout in docs/firmware.md:
// a header with magic, layout version and payload size, the payload, and a
// CRC-16/CCITT-FALSE over header + payload. Anything that does not check
// out (blank chip, older layout, torn write) gives the defaults, and the
// caller reports FAULT_CONFIG_CORRUPT.
#pragma once
#include <stdint.h>

#include "board/board.h"

// Packed: the CRC and the read-back compare cover every byte, so no padding.
struct __attribute__((packed)) StoredConfig {
  uint8_t board_id = 1U;                  // CAN node id, 1..127
  uint8_t neighbour_count = 0U;
  uint8_t neighbours[board::kMaxNeighbours] = {};
  uint8_t tentacles = board::kTentacles;  // nodes fitted on this board
  uint8_t protocell = 1U;
  uint32_t seed = 1U;
  uint16_t telemetry_decimation = 20U;    // every 20th step per node (bus budget)
  // Engine parameters as last accepted over the bus (ConfigSet).
  cbla::EngineParams protocell_params = cbla::EngineParams::protocell_defaults();
  cbla::EngineParams tentacle_params = cbla::EngineParams::tentacle_defaults();
};

enum class ConfigLoad : uint8_t { kOk, kBlank, kCorrupt };

ConfigLoad config_load(StoredConfig* out);  // defaults in *out unless kOk
bool config_save(const StoredConfig& c);   // false if the read-back differs
// Applies a stored config onto the board application's config.
void config_apply(const StoredConfig& s, board::BoardConfig* cfg);
// Copies the board's current engine parameters back for saving.
void config_capture(const board::Board& b, StoredConfig* s);
