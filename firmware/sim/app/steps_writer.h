// steps.csv: one row per engine step (every Nth of each engine), its
// columns and their header defined together in steps_writer.cpp
// (docs/simulator.md lists them).
#pragma once
#include <cstdint>
#include <string>

#include "board/board.h"
#include "run_folder.h"

namespace cbla::sim {

// One row: the board's step event and where it came from.
struct StepRow {
  const board::StepEvent& ev;
  unsigned board_id;
  const char* node_name;
};

class StepsWriter {
 public:
  // Creates the file and writes the header; throws std::runtime_error if it
  // cannot. Keeps the steps whose number is a multiple of `every`.
  StepsWriter(const std::string& path, uint32_t every);
  void write(const StepRow& row);
  // False if the last rows could not be written (disk full...).
  [[nodiscard]] bool close() { return file_.close(); }

 private:
  File file_;
  uint32_t every_;
};

}  // namespace cbla::sim
