// Fixed-capacity exemplar memory of one engine.
//
// An exemplar is [S(t), M(t), S(t+1)], stored as int16 fixed point with a
// power-of-two scale per variable (exact for 12-bit sensors, 1/8 count
// resolution). Exemplars of a region form a FIFO linked through `links`, so a
// region can drop its oldest exemplar in O(1) and the pool never grows.
#pragma once
#include <cstdint>

#include "cbla/limits.h"
#include "cbla/node.h"

namespace cbla {

constexpr uint16_t kNoExemplar = 0xFFFFU;

struct ExemplarList {
  uint16_t head = kNoExemplar;  // oldest
  uint16_t tail = kNoExemplar;  // newest
  uint16_t count = 0;
};

class ExemplarPool {
 public:
  // `values` holds capacity × stride int16, `links` capacity uint16 (caller-owned).
  [[nodiscard]] bool init(const NodeSpec& spec, int16_t* values, uint16_t* links, uint16_t capacity);

  uint8_t stride() const { return stride_; }  // 2·n_s + n_m
  uint16_t capacity() const { return capacity_; }
  uint16_t used() const { return used_; }
  bool full() const { return free_head_ == kNoExemplar; }

  // Takes a free slot and writes the exemplar (values are clamped into the
  // spec's ranges). Returns kNoExemplar when full.
  uint16_t store(const float* s, const float* m, const float* s_next);
  void release(uint16_t index);

  // List operations on a region's FIFO.
  void push_back(ExemplarList& list, uint16_t index);
  uint16_t pop_front(ExemplarList& list);
  // Unlinks the exemplar after `prev` (the oldest when prev is kNoExemplar)
  // and returns it; kNoExemplar when there is none.
  uint16_t remove_after(ExemplarList& list, uint16_t prev);
  uint16_t next(uint16_t index) const { return index < capacity_ ? links_[index] : kNoExemplar; }

  // Dequantised access: variable `v` of the exemplar (0..stride-1, layout S|M|S').
  float value(uint16_t index, uint8_t v) const;
  int16_t raw(uint16_t index, uint8_t v) const;
  // Hot-loop access for an index taken from a region list (always < capacity)
  // and v < stride(); callers guarantee both, so no check here.
  int16_t raw_unchecked(uint16_t index, uint8_t v) const { return values_[static_cast<uint32_t>(index) * stride_ + v]; }
  // The exemplar's stride() values, same contract.
  const int16_t* row_unchecked(uint16_t index) const { return values_ + static_cast<uint32_t>(index) * stride_; }
  // The SM part as model inputs normalised to [0, 1] by the spec's ranges.
  void features(uint16_t index, float* x) const;  // writes 1 + n_s + n_m values, x[0] = 1
  void targets(uint16_t index, float* y) const;   // S(t+1), raw units
  int16_t quantized(uint8_t v, float x) const;    // x in variable v's fixed point, as store() would keep it
  // (x − lo) / (hi − lo) of variable v (a multiplication: no division on the board).
  float normalised(uint8_t v, float x) const { return (x - lo_[v]) * inv_range_[v]; }
  // Size of one fixed-point step of variable v, in real units.
  float resolution(uint8_t v) const { return v < stride_ ? inv_scale_[v] : 0.0f; }
  // Fixed-point steps per real unit of variable v (1 / resolution).
  float scale(uint8_t v) const { return v < stride_ ? scale_[v] : 0.0f; }

  uint8_t n_s() const { return n_s_; }
  uint8_t n_m() const { return n_m_; }
  float lo(uint8_t v) const { return lo_[v]; }
  float hi(uint8_t v) const { return hi_[v]; }

 private:
  int16_t quantize(uint8_t v, float x) const;

  int16_t* values_ = nullptr;
  uint16_t* links_ = nullptr;
  uint16_t capacity_ = 0;
  uint16_t used_ = 0;
  uint16_t free_head_ = kNoExemplar;
  uint8_t n_s_ = 0;
  uint8_t n_m_ = 0;
  uint8_t stride_ = 0;
  // Per stored variable (S, M, S'): range and fixed-point scale.
  float lo_[2 * kMaxSensors + kMaxMotors] = {};
  float hi_[2 * kMaxSensors + kMaxMotors] = {};
  float scale_[2 * kMaxSensors + kMaxMotors] = {};
  float inv_scale_[2 * kMaxSensors + kMaxMotors] = {};
  float inv_range_[2 * kMaxSensors + kMaxMotors] = {};
};

}  // namespace cbla
