// One simulated board: its physics (SimHal), the board application, its bus
// service and stored configuration, and its power state.
#pragma once
#include <cstddef>
#include <cstdint>
#include <memory>

#include "board/board.h"
#include "file_config_store.h"
#include "link/board_link.h"
#include "scenario.h"
#include "sim_hal.h"
#include "simbus/sim_bus.h"

namespace cbla::sim {

// Where the boards' step and IR events go (the run loop).
class BoardEvents {
 public:
  virtual void on_step(size_t board_index, const board::StepEvent& ev) = 0;
  virtual void on_ir(size_t board_index, uint16_t ir, uint64_t t_us) = 0;

 protected:
  ~BoardEvents() = default;
};

// The BoardSink of board `index`: tags its events with the index.
class Sink final : public board::BoardSink {
 public:
  Sink(BoardEvents* events, size_t index) : events_(events), index_(index) {}
  void on_step(const board::StepEvent& ev) override { events_->on_step(index_, ev); }
  void on_ir_sample(uint16_t ir, uint64_t t_us) override { events_->on_ir(index_, ir, t_us); }

 private:
  BoardEvents* events_;
  size_t index_;
};

struct SimBoard {
  BoardSpec spec;
  // On the simulated bus: the portable bus service (the same BoardLink as on
  // the Teensy) on its port, with its config stored in the run folder.
  std::unique_ptr<boardlink::BoardLink> link;
  std::unique_ptr<FileConfigStore> store;
  int port = simbus::kInvalidPort;
  std::unique_ptr<SimHal> hal;
  std::unique_ptr<board::Board> board;
  std::unique_ptr<Sink> sink;
  // Power-cycle fault injection (scenario "power_cycles").
  bool powered = true;
  uint64_t back_on_us = 0;
  uint32_t boots = 0;
  uint32_t power_cuts = 0, power_cuts_mid_write = 0;
};

}  // namespace cbla::sim
