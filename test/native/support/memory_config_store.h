// A boardlink::ConfigStore in a fixed RAM array, for the link's tests and the
// emulated board (firmware/target/board_env.cpp): a store whose backing
// memory outlives the board object, as a simulated restart needs, with
// switches for fault injection. No heap.
#pragma once
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "link/board_link.h"

namespace cbla_test {

// A ConfigStore in a fixed RAM array (tests, and a store whose backing
// memory outlives the board object, as a simulated restart needs).
class MemoryConfigStore final : public boardlink::ConfigStore {
 public:
  bool load(uint8_t* buf, size_t cap, size_t* len) override {
    if (buf == nullptr || len == nullptr) return false;
    *len = 0U;
    if (len_ == 0U) return false;
    if (len_ <= cap) std::memcpy(buf, data_, len_);
    *len = len_;
    return true;
  }
  bool save(const uint8_t* buf, size_t len) override {
    if (fail_writes || buf == nullptr || len > sizeof(data_)) return false;
    std::memcpy(data_, buf, len);
    len_ = len;
    ++saves;
    return true;
  }
  uint32_t writes() const override { return saves; }
  void erase() { len_ = 0U; }
  // For fault-injection tests: the raw backing bytes.
  uint8_t* bytes() { return data_; }
  size_t size() const { return len_; }
  bool fail_writes = false;
  uint32_t saves = 0U;

 private:
  uint8_t data_[boardlink::kBlobSize] = {};
  size_t len_ = 0U;
};

}  // namespace cbla_test
