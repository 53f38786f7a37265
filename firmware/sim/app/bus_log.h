// bus.log: every frame the simulated bus delivered, in python-can's
// "candump -L" log format ((timestamp) channel ID#DATA), virtual seconds.
#pragma once
#include <string>

#include "run_folder.h"
#include "simbus/sim_bus.h"

namespace cbla::sim {

class BusLog {
 public:
  // Creates the file; throws std::runtime_error if it cannot.
  explicit BusLog(const std::string& path) : file_(File::create(path)) {}
  void write(const simbus::Delivery& d);
  // False if the last frames could not be written (disk full...).
  [[nodiscard]] bool close() { return file_.close(); }

 private:
  File file_;
};

}  // namespace cbla::sim
