#include "bus_log.h"

#include <cstdio>

namespace cbla::sim {

void BusLog::write(const simbus::Delivery& d) {
  if (!file_) return;
  std::FILE* f = file_.get();
  std::fprintf(f, "(%.6f) can0 %08X#", static_cast<double>(d.timestamp_us) * 1e-6, d.frame.id);
  for (uint8_t i = 0; i < d.frame.len && i < bus::kMaxFrameData; ++i) std::fprintf(f, "%02X", d.frame.data[i]);
  std::fputc('\n', f);
}

}  // namespace cbla::sim
