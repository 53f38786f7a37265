// The board application (firmware/lib/board) on an emulated Hal: a virtual
// clock ticked every 10 ms, a light sensor that sees the LED, accelerometers
// that see which SMA wires the safety layer let through, and a neighbour
// board's IR share arriving as CAN frames through the bus service
// (firmware/lib/link), which also encodes everything the board sends.
// Shared by the QEMU image and its native twin.
#pragma once
#include <cstdint>

#include "cluster_env.h"

namespace target {

struct BoardResult {
  uint32_t digest = 0;  // FNV-1a over every StepRecord M, in step order
  uint32_t protocell_steps = 0;
  uint32_t tentacle_steps = 0;  // summed over the three tentacles
  uint32_t splits = 0;
  uint32_t ticks = 0;  // Board::tick() calls
  uint32_t safety_clips = 0;
  uint32_t engine_errors = 0;
  uint32_t board_bytes = 0;  // sizeof(board::Board) + sizeof(boardlink::BoardLink)
  uint32_t tx_frames = 0;    // frames the bus service queued for the bus
  uint32_t remote_ir = 0;    // neighbour IR shares decoded and handed to the board
  bool ok = false;
};

constexpr uint32_t kBoardTickUs = 10000U;
// 20 Tentacle periods of 12.5 s (5000 Protocell steps).
constexpr uint32_t kBoardTicks = 20U * 1250U + 1U;

// `probe.on_step` is called for every Board::tick() that stepped an engine:
// kind kTentacle when the tick ran the Tentacle group's boundary (3 engine
// steps, usually with a Protocell step), else kProtocell; `split` when any
// engine split or retracted in that tick.
BoardResult run_board(const StepProbe& probe);

}  // namespace target
