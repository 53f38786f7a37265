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
// With `virtual_inputs` every node has its virtual inputs on and the
// neighbour also shares its activity once a second.
BoardResult run_board(const StepProbe& probe, bool virtual_inputs = false);

// The worst ticks a board can meet: every engine of a full cluster splitting
// a full pool in one region at its next step (a Tentacle period starting
// with a Protocell step; the three Tentacles step in the three ticks after
// it, one per tick, so the four split jobs overlap there), with a
// configuration write (ConfigSet, stored) arriving in the first; then the
// ticks that follow, while the split jobs run and the children split again.
// Times are probe ticks (the caller converts). With `virtual_inputs` every
// node has its virtual inputs on (longer exemplars, smaller pools).
struct WorstTickResult {
  uint32_t tick_instr = 0;        // the longest tick of the round in which all engines split
  uint32_t max_instr = 0;         // the longest tick from there on
  uint8_t full_pools = 0;         // engines whose pool was full in one region just before
  uint8_t splitting_engines = 0;  // engines that started (or finished) a split in the round
  uint32_t config_writes = 0;     // store writes in the round
  uint32_t splits = 0;            // over the run, every engine
  uint32_t digest = 0;
  bool ok = false;
};
// Tentacle period (1 s) boundaries are every 100 ticks; by this one the
// Tentacles' pools of 96 are full.
constexpr uint32_t kWorstTickAt = 11000U;
constexpr uint32_t kWorstRoundTicks = 4U;  // the boundary and the Tentacles' three ticks
WorstTickResult run_worst_tick(const StepProbe& probe, bool virtual_inputs = false);

}  // namespace target
