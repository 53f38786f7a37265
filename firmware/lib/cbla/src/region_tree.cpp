#include "cbla/region_tree.h"

#include <algorithm>

#include "cbla/linear_model.h"

namespace cbla {

namespace {
// Rebuild a region's statistics from its exemplars after this many evictions,
// so float round-off of add/remove pairs cannot accumulate over months.
constexpr uint16_t kRefitAfterDowndates = 256;
// Exemplars a learned leaf keeps per model feature when others need room.
constexpr uint16_t kLearnedFloorPerFeature = 8;
}  // namespace

bool RegionTree::init(const NodeSpec& spec, const TreeMemory& mem, const EngineParams& params, uint32_t step) {
  if (mem.regions == nullptr || mem.model_stats == nullptr || mem.kga_rings == nullptr || mem.scratch == nullptr ||
      mem.exemplar_errors == nullptr)
    return false;
  if (mem.region_capacity < 1U || mem.region_capacity > kMaxRegions) return false;
  if (mem.kga_window_capacity < 1U || mem.kga_delay_capacity < 1U) return false;
  if (mem.scratch_capacity < mem.exemplar_capacity) return false;
  if (!pool_.init(spec, mem.exemplar_values, mem.exemplar_links, mem.exemplar_capacity)) return false;
  features_ = static_cast<uint8_t>(1U + spec.n_s + spec.n_m);
  if (mem.model_stride < linear_model::stats_size(features_, spec.n_s)) return false;
  if (mem.stats_capacity < (mem.region_capacity + 1U) / 2U || mem.stats_capacity > 32U) return false;
  mem_ = mem;
  kga_ = Kga(mem.kga_window_capacity, mem.kga_delay_capacity);
  ring_size_ = Kga::ring_size(mem.kga_window_capacity, mem.kga_delay_capacity);
  counters_ = TreeCounters{};
  for (uint8_t i = 0; i < mem_.region_capacity; ++i) mem_.regions[i] = Region{};
  count_ = 0;
  stats_in_use_ = 0;
  const uint8_t root = allocate(step);
  if (root == kNoRegion) return false;
  mem_.regions[root].stats_slot = take_stats_slot();
  linear_model::clear(stats(root), features_, pool_.n_s());
  mem_.regions[root].tau1 = params.split_threshold;
  return root == 0U;
}

uint8_t RegionTree::allocate(uint32_t step) {
  for (uint8_t i = 0; i < mem_.region_capacity; ++i) {
    if (!mem_.regions[i].in_use) {
      mem_.regions[i] = Region{};
      mem_.regions[i].in_use = true;
      mem_.regions[i].created_step = step;
      uint16_t* r = ring(i);
      for (uint16_t k = 0; k < ring_size_; ++k) r[k] = 0U;
      ++count_;
      return i;
    }
  }
  return kNoRegion;
}

uint8_t RegionTree::take_stats_slot() {
  for (uint8_t k = 0; k < mem_.stats_capacity; ++k) {
    if ((stats_in_use_ & (uint32_t{1} << k)) == 0U) {
      stats_in_use_ |= (uint32_t{1} << k);
      return k;
    }
  }
  return kNoRegion;
}

float* RegionTree::stats(uint8_t id) const {
  // Every leaf holds a statistics slot (split() takes one for each child).
  CBLA_INVARIANT(id < mem_.region_capacity);
  const uint8_t slot = mem_.regions[id].stats_slot;
  CBLA_INVARIANT(slot < mem_.stats_capacity);
  return mem_.model_stats + static_cast<uint32_t>(slot) * mem_.model_stride;
}

uint8_t RegionTree::leaf_count() const {
  uint8_t n = 0;
  for (uint8_t i = 0; i < mem_.region_capacity; ++i) {
    if (mem_.regions[i].in_use && mem_.regions[i].is_leaf()) ++n;
  }
  return n;
}

uint8_t RegionTree::find_leaf(const float* sm) const {
  uint8_t id = 0;
  // Depth is bounded by the region count; the guard also stops a corrupt cycle.
  for (uint8_t hops = 0; hops < mem_.region_capacity; ++hops) {
    const Region& r = mem_.regions[id];
    if (r.is_leaf()) return id;
    const uint8_t next = sm[r.split_dim] < r.split_value ? r.left : r.right;
    if (next >= mem_.region_capacity) return id;
    id = next;
  }
  return id;
}

void RegionTree::add_to_stats(uint8_t id, uint16_t exemplar, float weight) {
  float x[kMaxFeatures];
  float y[kMaxSensors];
  pool_.features(exemplar, x);
  pool_.targets(exemplar, y);
  linear_model::accumulate(stats(id), features_, pool_.n_s(), x, y, weight);
}

void RegionTree::refit(uint8_t id) {
  if (!valid(id) || !mem_.regions[id].is_leaf()) return;
  Region& r = mem_.regions[id];
  linear_model::clear(stats(id), features_, pool_.n_s());
  for (uint16_t e = r.exemplars.head; e != kNoExemplar; e = pool_.next(e)) add_to_stats(id, e, 1.0f);
  r.downdates = 0;
  ++counters_.refits;
}

bool RegionTree::weights(uint8_t id, float ridge, float* w) const {
  if (!valid(id) || !mem_.regions[id].is_leaf()) return false;
  return linear_model::solve(stats(id), features_, pool_.n_s(), ridge, w);
}

void RegionTree::predict(uint8_t leaf, const float* sm, float ridge, float* s_pred) const {
  float w[kMaxFeatures * kMaxSensors];
  float x[kMaxFeatures];
  x[0] = 1.0f;
  const uint8_t n_in = static_cast<uint8_t>(features_ - 1U);
  for (uint8_t v = 0; v < n_in; ++v) {
    const float q = pool_.quantize_roundtrip(v, sm[v]);  // same clamping and rounding as stored exemplars
    x[v + 1U] = (q - pool_.lo(v)) / (pool_.hi(v) - pool_.lo(v));
  }
  if (!weights(leaf, ridge, w)) {
    // No usable model (a region without exemplars, or a solution that is not
    // finite): predict that nothing changes, S'(t+1) = S(t), as the 2015 code
    // did, rather than 0, which would make the first error the whole reading.
    for (uint8_t i = 0; i < pool_.n_s(); ++i) s_pred[i] = sm[i];
    return;
  }
  linear_model::predict(w, features_, pool_.n_s(), x, s_pred);
}

void RegionTree::evict_one(uint8_t preferred_leaf, float error_threshold) {
  // Learned leaves (mean error ≤ τ2) will never split again and need only
  // enough exemplars to hold their model, so they give up their oldest
  // exemplars first, down to a floor. Otherwise the fullest leaf does (the
  // leaf being appended to wins ties). Regions still worth splitting can so
  // keep collecting towards their threshold, every region keeps its most
  // recent experience, and a changed environment is forgotten.
  const uint16_t floor = static_cast<uint16_t>(kLearnedFloorPerFeature * features_);
  uint8_t victim = kNoRegion;
  uint16_t most = 0;
  for (uint8_t i = 0; i < mem_.region_capacity; ++i) {
    const Region& cand = mem_.regions[i];
    if (cand.in_use && cand.is_leaf() && cand.kga.errors > 0U && cand.kga.mean_error <= error_threshold &&
        cand.exemplars.count > floor && cand.exemplars.count > most) {
      most = cand.exemplars.count;
      victim = i;
    }
  }
  if (victim == kNoRegion) {
    if (valid(preferred_leaf) && mem_.regions[preferred_leaf].is_leaf()) {
      victim = preferred_leaf;
      most = mem_.regions[preferred_leaf].exemplars.count;
    }
    for (uint8_t i = 0; i < mem_.region_capacity; ++i) {
      const Region& cand = mem_.regions[i];
      if (cand.in_use && cand.is_leaf() && cand.exemplars.count > most) {
        most = cand.exemplars.count;
        victim = i;
      }
    }
  }
  if (victim == kNoRegion || most == 0U) return;
  Region& r = mem_.regions[victim];
  const uint16_t e = pool_.pop_front(r.exemplars);
  if (e == kNoExemplar) return;
  add_to_stats(victim, e, -1.0f);
  pool_.release(e);
  ++counters_.evictions;
  if (++r.downdates >= kRefitAfterDowndates) refit(victim);
}

float RegionTree::append(uint8_t leaf, const float* s, const float* m, const float* s_next, float error,
                         const EngineParams& params) {
  if (!valid(leaf) || !mem_.regions[leaf].is_leaf()) return 0.0f;
  if (pool_.full()) evict_one(leaf, params.split_error_threshold);
  const uint16_t e = pool_.store(s, m, s_next);
  Region& r = mem_.regions[leaf];
  if (e != kNoExemplar) {
    CBLA_INVARIANT(e < mem_.exemplar_capacity);  // the pool hands out slots below its capacity
    mem_.exemplar_errors[e] = Kga::to_fixed(error);
    pool_.push_back(r.exemplars, e);
    add_to_stats(leaf, e, 1.0f);
    ++counters_.appends;
  }
  if (r.experience < 0xFFFFFFFFU) ++r.experience;
  const float reward = kga_.update(r.kga, ring(leaf), error, params.kga_window, params.kga_delay);
  r.action_value += params.value_smoothing * (reward - r.action_value);
  return reward;
}

bool RegionTree::wants_split(uint8_t leaf, const EngineParams& params, uint32_t step) const {
  if (!valid(leaf)) return false;
  const Region& r = mem_.regions[leaf];
  // Unsigned difference: correct across a wrap of the step counter.
  if (r.split_locked && step - r.split_locked_at <= params.split_lock_steps) return false;
  return r.is_leaf() && static_cast<float>(r.experience) > r.tau1 && r.kga.mean_error > params.split_error_threshold;
}

SplitOutcome RegionTree::split(uint8_t leaf, const EngineParams& params, SplitSearch search, Prng& prng,
                               uint32_t step) {
  if (!valid(leaf) || !mem_.regions[leaf].is_leaf()) return SplitOutcome::kNone;
  if (count_ + 2U > mem_.region_capacity) {
    ++counters_.splits_refused_full;
    return SplitOutcome::kNone;
  }
  // Each side needs as many exemplars as the model has inputs, or its least
  // squares problem would be under-determined.
  Region& parent = mem_.regions[leaf];
  const SplitCandidate cut =
      Splitter::find(pool_, parent.exemplars, mem_.scratch, mem_.scratch_capacity, features_, search, prng);
  if (!cut.found || cut.quality() < std::max(parent.split_quality_bar, params.split_quality_threshold)) {
    // The cut does not explain enough of the variance: the split is retracted
    // before it takes effect, the region keeps its exemplars and model, and
    // only this region waits split_lock_steps before it tries again.
    parent.split_locked = true;
    parent.split_locked_at = step;
    ++counters_.retractions;
    return SplitOutcome::kRetracted;
  }
  const uint8_t l = allocate(step);
  const uint8_t r = allocate(step);
  CBLA_INVARIANT(l != kNoRegion && r != kNoRegion);  // two free slots were checked above
  Region& left = mem_.regions[l];
  Region& right = mem_.regions[r];
  Region* const children[2] = {&left, &right};
  for (Region* child : children) {
    child->parent = leaf;
    child->depth = static_cast<uint8_t>(parent.depth + 1U);
    child->tau1 = parent.tau1 * params.split_threshold_growth;
    child->split_quality_bar = cut.quality() * kSplitQualityDecay;
  }
  while (parent.exemplars.count > 0U) {
    const uint16_t e = pool_.pop_front(parent.exemplars);
    if (e == kNoExemplar) break;
    pool_.push_back(pool_.value(e, cut.dim) < cut.value ? left.exemplars : right.exemplars, e);
  }
  left.experience = left.exemplars.count;
  right.experience = right.exemplars.count;
  // The parent becomes internal. Its statistics slot passes to the larger
  // child, which gets parent − smaller: one pass over the smaller child's
  // exemplars instead of a refit of both (the split step is the engine's
  // most expensive one on the board).
  Region& bigger = left.exemplars.count >= right.exemplars.count ? left : right;
  Region& smaller = &bigger == &left ? right : left;
  const uint8_t small_id = &smaller == &left ? l : r;
  const uint8_t big_id = &bigger == &left ? l : r;
  bigger.stats_slot = parent.stats_slot;
  bigger.downdates = parent.downdates;
  parent.stats_slot = kNoRegion;
  smaller.stats_slot = take_stats_slot();
  CBLA_INVARIANT(smaller.stats_slot != kNoRegion);  // a tree of R regions has at most (R + 1) / 2 leaves
  refit(small_id);
  float* big_stats = stats(big_id);
  const float* small_stats = stats(small_id);
  const uint16_t size = linear_model::stats_size(features_, pool_.n_s());
  for (uint16_t k = 0; k < size; ++k) big_stats[k] -= small_stats[k];
  parent.split_dim = cut.dim;
  parent.split_value = cut.value;
  parent.left = l;
  parent.right = r;
  inherit_history(l, params);
  inherit_history(r, params);
  ++counters_.splits;
  return SplitOutcome::kSplit;
}

void RegionTree::inherit_history(uint8_t child, const EngineParams& params) {
  // Paper §III-B: "previous errors and rewards are passed on". Each child
  // takes over the errors that were made in its own part of the space: the
  // KGA history is replayed from the errors stored with its exemplars,
  // oldest first, so its mean error, metaM, reward and action value are
  // those of its part alone. (Copying the parent's whole history gave a
  // child the errors of the other half: a quiet child of a noisy parent
  // started with a reward of hundreds of counts and kept it, unvisited.)
  Region& c = mem_.regions[child];
  c.kga = KgaState{};
  uint16_t* ring_of_child = ring(child);
  for (uint16_t k = 0; k < ring_size_; ++k) ring_of_child[k] = 0U;
  const uint32_t history = static_cast<uint32_t>(params.kga_window) + params.kga_delay;
  uint32_t skip = c.exemplars.count > history ? c.exemplars.count - history : 0U;
  float reward = 0.0f;
  for (uint16_t e = c.exemplars.head; e != kNoExemplar; e = pool_.next(e)) {
    if (skip > 0U) {
      --skip;
      continue;
    }
    CBLA_INVARIANT(e < mem_.exemplar_capacity);
    reward = kga_.update(c.kga, ring_of_child, Kga::from_fixed(mem_.exemplar_errors[e]), params.kga_window,
                         params.kga_delay);
  }
  c.action_value = reward;
}

void RegionTree::scale_split_thresholds(float factor) {
  if (!(factor > 0.0f)) return;
  for (uint8_t i = 0; i < mem_.region_capacity; ++i) {
    if (mem_.regions[i].in_use) mem_.regions[i].tau1 *= factor;
  }
}

uint32_t RegionTree::exemplars_in_leaves() const {
  uint32_t n = 0;
  for (uint8_t i = 0; i < mem_.region_capacity; ++i) {
    const Region& r = mem_.regions[i];
    if (r.in_use && r.is_leaf()) n += r.exemplars.count;
  }
  return n;
}

}  // namespace cbla
