// boardlink::ConfigStore on a file (the simulator's stand-in for a board's
// EEPROM): DIR/config/board<N>.bin in the run folder, so a configuration set
// over the bus is there again when the board (the simulator) restarts on the
// same folder. Writes go to a temporary file renamed over the old one, so a
// killed simulator leaves the old blob or the new one, never half of each.
#pragma once
#include <cstdint>
#include <cstdio>
#include <string>

#include "link/board_link.h"

namespace cbla::sim {

class FileConfigStore final : public boardlink::ConfigStore {
 public:
  explicit FileConfigStore(std::string path) : path_(std::move(path)) {}

  bool load(uint8_t* buf, size_t cap, size_t* len) override {
    if (buf == nullptr || len == nullptr) return false;
    *len = 0U;
    std::FILE* f = std::fopen(path_.c_str(), "rb");
    if (f == nullptr) return false;  // no file: nothing stored
    if (std::fseek(f, 0, SEEK_END) != 0) {
      std::fclose(f);
      return false;
    }
    const long size = std::ftell(f);
    if (size <= 0) {
      std::fclose(f);
      return false;
    }
    *len = static_cast<size_t>(size);
    if (*len <= cap) {
      std::rewind(f);
      if (std::fread(buf, 1, *len, f) != *len) *len = 0U;  // unreadable: treated as missing
    }  // else: too long, reported by size (BoardLink reads it as corrupt)
    std::fclose(f);
    return *len != 0U;
  }

  bool save(const uint8_t* buf, size_t len) override {
    if (buf == nullptr) return false;
    const std::string tmp = path_ + ".tmp";
    std::FILE* f = std::fopen(tmp.c_str(), "wb");
    if (f == nullptr) return false;
    const bool ok = std::fwrite(buf, 1, len, f) == len && std::fflush(f) == 0;
    if (std::fclose(f) != 0 || !ok) {
      std::remove(tmp.c_str());
      return false;
    }
    return std::rename(tmp.c_str(), path_.c_str()) == 0;
  }

  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

}  // namespace cbla::sim
