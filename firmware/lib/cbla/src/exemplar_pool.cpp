#include "cbla/exemplar_pool.h"

#include <cmath>

namespace cbla {

namespace {
constexpr float kInt16Max = 32767.0f;
}

bool ExemplarPool::init(const NodeSpec& spec, int16_t* values, uint16_t* links, uint16_t capacity) {
  if (validate(spec) != nullptr || values == nullptr || links == nullptr) return false;
  if (capacity < 2U || capacity > kMaxExemplarsPerEngine) return false;
  values_ = values;
  links_ = links;
  capacity_ = capacity;
  n_s_ = spec.n_s;
  n_m_ = spec.n_m;
  stride_ = static_cast<uint8_t>(2U * n_s_ + n_m_);
  for (uint8_t v = 0; v < stride_; ++v) {
    const VarSpec& var = v < n_s_ ? spec.s[v] : (v < n_s_ + n_m_ ? spec.m[v - n_s_] : spec.s[v - n_s_ - n_m_]);
    lo_[v] = var.lo;
    hi_[v] = var.hi;
    // Largest power-of-two scale that keeps the whole range inside int16:
    // a power of two makes quantisation of integer readings exact.
    const float bound = std::fmax(std::fabs(var.lo), std::fabs(var.hi));
    float scale = 1.0f;
    while (bound * scale * 2.0f <= kInt16Max && scale < 16384.0f) scale *= 2.0f;
    while (bound * scale > kInt16Max) scale *= 0.5f;
    scale_[v] = scale;
    inv_scale_[v] = 1.0f / scale;
    inv_range_[v] = 1.0f / (var.hi - var.lo);  // validate(): hi > lo
  }
  // Free list through all slots.
  for (uint16_t i = 0; i < capacity_; ++i)
    links_[i] = (i + 1U < capacity_) ? static_cast<uint16_t>(i + 1U) : kNoExemplar;
  free_head_ = 0;
  used_ = 0;
  return true;
}

int16_t ExemplarPool::quantize(uint8_t v, float x) const {
  if (!std::isfinite(x)) x = lo_[v];
  if (x < lo_[v]) x = lo_[v];
  if (x > hi_[v]) x = hi_[v];
  float q = std::nearbyint(x * scale_[v]);
  if (q > kInt16Max) q = kInt16Max;
  if (q < -kInt16Max) q = -kInt16Max;
  return static_cast<int16_t>(q);
}

int16_t ExemplarPool::quantized(uint8_t v, float x) const { return v < stride_ ? quantize(v, x) : int16_t{0}; }

uint16_t ExemplarPool::store(const float* s, const float* m, const float* s_next) {
  if (free_head_ == kNoExemplar) return kNoExemplar;
  const uint16_t index = free_head_;
  free_head_ = links_[index];
  links_[index] = kNoExemplar;
  ++used_;
  int16_t* row = values_ + static_cast<uint32_t>(index) * stride_;
  for (uint8_t i = 0; i < n_s_; ++i) row[i] = quantize(i, s[i]);
  for (uint8_t i = 0; i < n_m_; ++i) row[n_s_ + i] = quantize(static_cast<uint8_t>(n_s_ + i), m[i]);
  for (uint8_t i = 0; i < n_s_; ++i) {
    const uint8_t v = static_cast<uint8_t>(n_s_ + n_m_ + i);
    row[v] = quantize(v, s_next[i]);
  }
  return index;
}

void ExemplarPool::release(uint16_t index) {
  if (index >= capacity_) return;
  links_[index] = free_head_;
  free_head_ = index;
  if (used_ > 0U) --used_;
}

void ExemplarPool::push_back(ExemplarList& list, uint16_t index) {
  if (index >= capacity_) return;
  links_[index] = kNoExemplar;
  if (list.tail == kNoExemplar) {
    list.head = index;
  } else {
    links_[list.tail] = index;
  }
  list.tail = index;
  ++list.count;
}

uint16_t ExemplarPool::pop_front(ExemplarList& list) {
  const uint16_t index = list.head;
  if (index == kNoExemplar || index >= capacity_) return kNoExemplar;
  list.head = links_[index];
  if (list.head == kNoExemplar) list.tail = kNoExemplar;
  links_[index] = kNoExemplar;
  if (list.count > 0U) --list.count;
  return index;
}

uint16_t ExemplarPool::remove_after(ExemplarList& list, uint16_t prev) {
  if (prev == kNoExemplar) return pop_front(list);
  if (prev >= capacity_) return kNoExemplar;
  const uint16_t index = links_[prev];
  if (index == kNoExemplar || index >= capacity_) return kNoExemplar;
  links_[prev] = links_[index];
  if (list.tail == index) list.tail = prev;
  links_[index] = kNoExemplar;
  if (list.count > 0U) --list.count;
  return index;
}

int16_t ExemplarPool::raw(uint16_t index, uint8_t v) const {
  if (index >= capacity_ || v >= stride_) return 0;
  return values_[static_cast<uint32_t>(index) * stride_ + v];
}

float ExemplarPool::value(uint16_t index, uint8_t v) const {
  if (index >= capacity_ || v >= stride_) return 0.0f;
  return static_cast<float>(values_[static_cast<uint32_t>(index) * stride_ + v]) * inv_scale_[v];
}

void ExemplarPool::features(uint16_t index, float* x) const {
  x[0] = 1.0f;
  const uint8_t n_in = static_cast<uint8_t>(n_s_ + n_m_);
  for (uint8_t v = 0; v < n_in; ++v) x[v + 1U] = normalised(v, value(index, v));
}

void ExemplarPool::targets(uint16_t index, float* y) const {
  const uint8_t base = static_cast<uint8_t>(n_s_ + n_m_);
  for (uint8_t i = 0; i < n_s_; ++i) y[i] = value(index, static_cast<uint8_t>(base + i));
}

}  // namespace cbla
