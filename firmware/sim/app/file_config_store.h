// boardlink::ConfigStore on a file (the simulator's stand-in for a board's
// EEPROM): DIR/config/board<N>.bin in the run folder, so a configuration set
// over the bus is there again when the board (the simulator) restarts on the
// same folder. The file is an image of the board's EEPROM area with the same
// two-slot layout (link/slot_store.h), written in place byte range by byte
// range as the EEPROM is: a write cut short (a killed simulator, or a power
// cut injected with cut_next_write_after) leaves the previous configuration.
#pragma once
#include <sys/stat.h>

#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <vector>

#include "link/board_link.h"
#include "link/slot_store.h"
#include "run_folder.h"

namespace cbla::sim {

// The image file as a ByteMedium. A missing file reads as erased EEPROM
// (0xFF); the first write creates it erased at full size. A file shorter
// than the image (truncated, emptied) reads 0x00 past its end, so it is
// "something stored, unreadable", never "nothing stored".
class FileMedium final : public boardlink::ByteMedium {
 public:
  FileMedium(std::string path, size_t size) : path_(std::move(path)), size_(size) {}

  bool read(size_t offset, uint8_t* buf, size_t len) override {
    if (buf == nullptr || offset + len > size_) return false;
    int error = 0;
    File f = File::open_existing(path_, false, &error);
    if (!f) {
      if (error != ENOENT) return false;  // a symbolic link (ELOOP), unreadable: not "nothing stored"
      for (size_t i = 0; i < len; ++i) buf[i] = 0xFFU;
      return true;
    }
    size_t got = 0;
    if (std::fseek(f.get(), static_cast<long>(offset), SEEK_SET) == 0) got = std::fread(buf, 1, len, f.get());
    for (size_t i = got; i < len; ++i) buf[i] = 0x00U;
    return true;
  }

  bool write(size_t offset, const uint8_t* buf, size_t len) override {
    if (buf == nullptr || offset + len > size_ || power_lost_) return false;
    if (!exists() && !create_erased()) return false;
    size_t n = len;
    if (cut_armed_) {  // injected power cut: only the first bytes make it
      n = cut_after_ < len ? cut_after_ : len;
      cut_after_ -= n;
    }
    File f = File::open_existing(path_, true);
    if (!f) return false;
    bool ok = std::fseek(f.get(), static_cast<long>(offset), SEEK_SET) == 0 && std::fwrite(buf, 1, n, f.get()) == n;
    ok = f.close() && ok;
    if (n < len) {
      power_lost_ = true;
      cut_armed_ = false;
      return false;
    }
    return ok;
  }

  // The next writes stop after `bytes` more bytes, as if power failed there;
  // power_lost() then stays true and every write fails until restore_power().
  void cut_next_write_after(size_t bytes) {
    cut_armed_ = true;
    cut_after_ = bytes;
  }
  bool power_lost() const { return power_lost_; }
  void restore_power() {
    power_lost_ = false;
    cut_armed_ = false;
  }
  const std::string& path() const { return path_; }

 private:
  bool exists() const {
    struct stat st;
    return ::lstat(path_.c_str(), &st) == 0;  // a link counts: never created over
  }
  // Written to a temporary file renamed into place, so the file is never
  // half-created (File::create: never through a planted link).
  bool create_erased() {
    const std::string tmp = path_ + ".tmp";
    File f;
    try {
      f = File::create(tmp);
    } catch (const std::runtime_error&) {
      return false;
    }
    const std::vector<uint8_t> erased(size_, 0xFFU);
    const bool ok = std::fwrite(erased.data(), 1, erased.size(), f.get()) == erased.size();
    if (!f.close() || !ok) {
      std::remove(tmp.c_str());
      return false;
    }
    return std::rename(tmp.c_str(), path_.c_str()) == 0;
  }

  std::string path_;
  size_t size_;
  bool cut_armed_ = false;
  size_t cut_after_ = 0;
  bool power_lost_ = false;
};

class FileConfigStore final : public boardlink::ConfigStore {
 public:
  static constexpr size_t kImageSize = boardlink::slot_area_size(boardlink::kBlobSize);

  explicit FileConfigStore(std::string path) : medium_(std::move(path), kImageSize) {}

  bool load(uint8_t* buf, size_t cap, size_t* len) override { return slots_.load(buf, cap, len); }
  bool save(const uint8_t* buf, size_t len) override { return slots_.save(buf, len); }
  uint32_t writes() const override { return slots_.writes(); }
  bool newer_copy_damaged() const override { return slots_.newer_copy_damaged(); }

  FileMedium& medium() { return medium_; }
  const std::string& path() const { return medium_.path(); }

 private:
  FileMedium medium_;
  boardlink::TwoSlotStore slots_{&medium_, 0U, boardlink::kBlobSize};
};

}  // namespace cbla::sim
