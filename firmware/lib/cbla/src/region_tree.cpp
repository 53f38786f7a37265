#include "cbla/region_tree.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>

#include "cbla/linear_model.h"

namespace cbla {

namespace {
// Rebuild a region's statistics from its exemplars after this many evictions,
// so float round-off of add/remove pairs cannot accumulate over months.
constexpr uint16_t kRefitAfterDowndates = 256;
// Exemplars a learned leaf keeps per model feature when others need room.
constexpr uint16_t kLearnedFloorPerFeature = 8;
// Work units (≈ Cortex-M4 instructions) of a split's pieces after the cut
// search: per statistics float and exemplar of a child's refit,
// per exemplar passed over, and per exemplar moved at the commit.
constexpr uint32_t kCostPerRefitSum = 8;  // per statistics entry and exemplar (64-bit integer sums)
constexpr uint32_t kCostPerExemplarVisit = 60;
constexpr uint32_t kCostPerExemplarMoved = 80;
constexpr uint32_t kCostPerStatsConversion = 250;  // per statistics entry, once

// The refit's 64-bit sums live in the split scratch (the search is done with
// it), as two 32-bit words each.
inline void add_to_sum(uint32_t* sums, uint16_t k, int64_t v) {
  uint64_t cur = static_cast<uint64_t>(sums[2U * k]) | (static_cast<uint64_t>(sums[2U * k + 1U]) << 32U);
  cur += static_cast<uint64_t>(v);
  sums[2U * k] = static_cast<uint32_t>(cur);
  sums[2U * k + 1U] = static_cast<uint32_t>(cur >> 32U);
}
inline int64_t int_sum_of(const uint32_t* sums, uint16_t k) {
  const uint64_t v = static_cast<uint64_t>(sums[2U * k]) | (static_cast<uint64_t>(sums[2U * k + 1U]) << 32U);
  return static_cast<int64_t>(v);
}

inline void charge(uint32_t* budget, uint32_t cost) { *budget = *budget > cost ? *budget - cost : 0U; }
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
  if (mem.scratch_capacity < split_scratch_entries(mem.exemplar_capacity, features_, spec.n_s)) return false;
  if (mem.stats_capacity < (mem.region_capacity + 1U) / 2U || mem.stats_capacity > 32U) return false;
  mem_ = mem;
  kga_ = Kga(mem.kga_window_capacity, mem.kga_delay_capacity);
  ring_size_ = Kga::ring_size(mem.kga_window_capacity, mem.kga_delay_capacity);
  counters_ = TreeCounters{};
  for (uint8_t i = 0; i < mem_.region_capacity; ++i) mem_.regions[i] = Region{};
  count_ = 0;
  stats_in_use_ = 0;
  job_ = SplitJob{};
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

uint8_t RegionTree::slices(const float* sm, uint8_t dim, Slice* out, uint8_t capacity) const {
  // Depth-first, left (smaller SM[dim]) first, each region with the range of
  // SM[dim] keys that reaches it; splits on other dimensions go the way sm goes.
  struct Pending {
    int64_t lo;
    int64_t hi;
    uint8_t id;
  };
  Pending stack[kMaxRegions];
  uint8_t depth = 0;
  uint8_t n = 0;
  constexpr int64_t kBelowAll = -(int64_t{1} << 40);
  constexpr int64_t kAboveAll = int64_t{1} << 40;
  stack[depth++] = Pending{kBelowAll, kAboveAll, 0};
  // Each region is visited at most once (a tree), the guard also stops a corrupt cycle.
  for (uint16_t visits = 0; depth > 0U && visits < 2U * mem_.region_capacity; ++visits) {
    const Pending p = stack[--depth];
    const Region& r = mem_.regions[p.id];
    const bool usable = !r.is_leaf() && r.left < mem_.region_capacity && r.right < mem_.region_capacity;
    if (!usable) {  // a leaf, or where find_leaf stops at a bad link
      if (n < capacity) out[n++] = Slice{p.lo, p.hi, p.id};
      continue;
    }
    if (r.split_dim != dim) {
      if (depth < kMaxRegions)
        stack[depth++] = Pending{p.lo, p.hi, key(sm[r.split_dim]) < key(r.split_value) ? r.left : r.right};
      continue;
    }
    const int64_t v = key(r.split_value);
    // Right pushed first, so the left range comes out first.
    if (v < p.hi && depth < kMaxRegions) stack[depth++] = Pending{v > p.lo ? v : p.lo, p.hi, r.right};
    if (v > p.lo && depth < kMaxRegions) stack[depth++] = Pending{p.lo, v < p.hi ? v : p.hi, r.left};
  }
  return n;
}

uint8_t RegionTree::find_leaf(const float* sm) const {
  uint8_t id = 0;
  // Depth is bounded by the region count; the guard also stops a corrupt cycle.
  for (uint8_t hops = 0; hops < mem_.region_capacity; ++hops) {
    const Region& r = mem_.regions[id];
    if (r.is_leaf()) return id;
    const uint8_t next = key(sm[r.split_dim]) < key(r.split_value) ? r.left : r.right;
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

void RegionTree::hold_to_data(uint8_t leaf, const bool* beyond, int16_t* q) const {
  uint16_t e = region(leaf).exemplars.head;  // predict() asks only for a usable leaf
  if (e == kNoExemplar) return;
  const uint8_t n_in = static_cast<uint8_t>(features_ - 1U);
  uint8_t held[kMaxInputs];
  uint8_t n_held = 0;
  int16_t lo[kMaxInputs];
  int16_t hi[kMaxInputs];
  const int16_t* first = pool_.row_unchecked(e);
  for (uint8_t v = 0; v < n_in; ++v) {
    if (!beyond[v]) continue;
    held[n_held++] = v;
    lo[v] = hi[v] = first[v];
  }
  // At most capacity hops: a corrupt list cannot hold the step.
  for (uint16_t hops = 0; n_held > 0U && hops < pool_.capacity(); ++hops) {
    e = pool_.next(e);
    if (e == kNoExemplar) break;
    const int16_t* row = pool_.row_unchecked(e);
    for (uint8_t k = 0; k < n_held; ++k) {
      const uint8_t v = held[k];
      if (row[v] < lo[v]) lo[v] = row[v];
      if (row[v] > hi[v]) hi[v] = row[v];
    }
  }
  for (uint8_t k = 0; k < n_held; ++k) {
    const uint8_t v = held[k];
    q[v] = q[v] < lo[v] ? lo[v] : (q[v] > hi[v] ? hi[v] : q[v]);
  }
}

void RegionTree::predict(uint8_t leaf, const float* sm, float ridge, float* s_pred) const {
  const bool usable = valid(leaf) && mem_.regions[leaf].is_leaf();
  float x[kMaxFeatures];
  x[0] = 1.0f;
  const uint8_t n_in = static_cast<uint8_t>(features_ - 1U);
  int16_t q[kMaxInputs];
  bool beyond[kMaxInputs];
  bool any_beyond = false;
  for (uint8_t v = 0; v < n_in; ++v) {
    q[v] = pool_.quantized(v, sm[v]);  // as stored exemplars are
    x[v + 1U] = pool_.normalised(v, static_cast<float>(q[v]) * pool_.resolution(v));
    beyond[v] = usable && linear_model::beyond_samples(stats(leaf), features_, static_cast<uint8_t>(v + 1U), x[v + 1U]);
    any_beyond = any_beyond || beyond[v];
  }
  if (any_beyond) {
    hold_to_data(leaf, beyond, q);
    for (uint8_t v = 0; v < n_in; ++v) {
      if (beyond[v]) x[v + 1U] = pool_.normalised(v, static_cast<float>(q[v]) * pool_.resolution(v));
    }
  }
  if (!usable || !linear_model::predict_at(stats(leaf), features_, pool_.n_s(), ridge, x, s_pred)) {
    // No usable model (a region without exemplars, or a solution that is not
    // finite): predict that nothing changes, S'(t+1) = S(t), as the 2015 code
    // did, rather than 0, which would make the first error the whole reading.
    for (uint8_t i = 0; i < pool_.n_s(); ++i) s_pred[i] = sm[i];
  }
}

void RegionTree::evict_one(uint8_t preferred_leaf, float error_threshold) {
  // Learned leaves (mean error ≤ τ2) will never split again and need only
  // enough exemplars to hold their model, so they give up exemplars first,
  // down to a floor. Otherwise the fullest leaf does (the leaf being appended
  // to wins ties). Regions still worth splitting can so keep collecting
  // towards their threshold, every region keeps its recent experience, and a
  // changed environment is forgotten. A leaf still worth splitting gives up
  // its oldest; a learned one its oldest ordinary exemplar, one whose action
  // is not rarer than an even spread of the leaf's actions would make it
  // (before_forgettable): a leaf is asked about every candidate action, and
  // at rest, where one action fills 95 % of the steps, forgetting the oldest
  // left it only that action within seconds of each probe (docs/engine.md,
  // change 6).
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
  const bool learned = r.kga.errors > 0U && r.kga.mean_error <= error_threshold;
  const uint16_t e = pool_.remove_after(r.exemplars, learned ? before_forgettable(victim) : kNoExemplar);
  if (e == kNoExemplar) return;
  add_to_stats(victim, e, -1.0f);
  pool_.release(e);
  ++counters_.evictions;
  if (++r.downdates >= kRefitAfterDowndates) refit(victim);
}

uint16_t RegionTree::before_forgettable(uint8_t id) const {
  // Ordinary: d² ≤ 3σ², within √3 σ of the leaf's mean action. Actions
  // spread evenly over any interval (the widest use of a range) have none
  // beyond √3 σ, so a leaf whose actions are spread like that forgets its
  // oldest as before; an action beyond it is rarer than any even use of the
  // range makes it (a probe among idle steps: while under a quarter of the
  // leaf) and stays. Per action, the leaf's mean and the bound on n·d² are
  // put in the pool's fixed point once, so the walk compares stored values
  // as they are.
  const Region& r = mem_.regions[id];
  const float* st = stats(id);
  const float n = linear_model::count(st);
  const uint8_t n_s = pool_.n_s();
  const uint8_t n_m = pool_.n_m();
  float mean_q[kMaxMotors];
  float bound_q[kMaxMotors];
  for (uint8_t k = 0; k < n_m && k < kMaxMotors; ++k) {
    const uint8_t v = static_cast<uint8_t>(n_s + k);
    const uint8_t j = static_cast<uint8_t>(v + 1U);  // its feature: x = [1, S(t), M(t)]
    const float span = pool_.hi(v) - pool_.lo(v);
    const float per_unit = span * pool_.scale(v);  // fixed-point steps per normalised unit
    mean_q[k] = (st[linear_model::tri_index(0, j, features_)] * span + pool_.lo(v)) * pool_.scale(v);
    bound_q[k] = 3.0f * st[linear_model::tri_index(j, j, features_)] * per_unit * per_unit;
  }
  uint16_t prev = kNoExemplar;
  uint16_t e = r.exemplars.head;
  for (uint16_t hops = 0; e != kNoExemplar && hops < r.exemplars.count; ++hops) {
    const int16_t* row = pool_.row_unchecked(e);
    bool inside = true;
    for (uint8_t k = 0; k < n_m && k < kMaxMotors && inside; ++k) {
      const float d = static_cast<float>(row[n_s + k]) - mean_q[k];
      inside = d * d * n <= bound_q[k];
    }
    if (inside) return prev;
    prev = e;
    e = pool_.next(e);
  }
  return kNoExemplar;
}

float RegionTree::append(uint8_t leaf, const float* s, const float* m, const float* s_next, float error,
                         const EngineParams& params) {
  while (split_pending()) {  // the split job reads this tree's exemplars: finish it first
    uint32_t unlimited = 0xFFFFFFFFU;
    (void)continue_split(params, &unlimited);
  }
  if (!valid(leaf) || !mem_.regions[leaf].is_leaf()) return 0.0f;
  if (pool_.full()) evict_one(leaf, params.split_error_threshold);
  const uint16_t e = pool_.store(s, m, s_next);
  Region& r = mem_.regions[leaf];
  if (e != kNoExemplar) {
    CBLA_INVARIANT(e < mem_.exemplar_capacity);  // the pool hands out slots below its capacity
    mem_.exemplar_errors[e] = Kga::pack_error(Kga::to_fixed(error));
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
  uint32_t unlimited = 0xFFFFFFFFU;
  return start_split(leaf, params, search, prng, step, &unlimited);
}

SplitOutcome RegionTree::start_split(uint8_t leaf, const EngineParams& params, SplitSearch search, Prng& prng,
                                     uint32_t step, uint32_t* budget) {
  if (split_pending() || !valid(leaf) || !mem_.regions[leaf].is_leaf()) return SplitOutcome::kNone;
  if (count_ + 2U > mem_.region_capacity) {
    ++counters_.splits_refused_full;
    return SplitOutcome::kNone;
  }
  job_ = SplitJob{};
  job_.leaf = leaf;
  job_.step = step;
  job_.phase = SplitJob::Phase::kSearch;
  // Each side needs as many exemplars as the model has inputs, or its least
  // squares problem would be under-determined.
  const ExemplarList& exemplars = mem_.regions[leaf].exemplars;
  if (search == SplitSearch::kRandomCuts) {
    // Draws from the engine's generator: run now, so the draws stay in step order.
    job_.cut = Splitter::find(pool_, exemplars, mem_.scratch, mem_.scratch_capacity, features_, search, prng);
    charge(budget, kCostPerExemplarVisit * exemplars.count);
    const SplitOutcome decided = decide_split(params);
    return split_pending() ? continue_split(params, budget) : decided;
  }
  job_.sweep.start(pool_, exemplars, mem_.scratch, mem_.scratch_capacity, features_);
  return continue_split(params, budget);
}

SplitOutcome RegionTree::continue_split(const EngineParams& params, uint32_t* budget) {
  if (job_.phase == SplitJob::Phase::kSearch) {
    if (!job_.sweep.run(pool_, mem_.scratch, budget)) return SplitOutcome::kNone;
    job_.cut = job_.sweep.result();
    const SplitOutcome decided = decide_split(params);
    if (!split_pending()) return decided;
  }
  if (job_.phase != SplitJob::Phase::kRefit) return SplitOutcome::kNone;
  // Each child's statistics as exact integer sums over its fixed-point
  // exemplars, one exemplar of the leaf at a time, in the scratch: first the
  // smaller child's (into its new slot), then the larger's (into the
  // parent's slot, which it takes over at the commit). Taking the larger as
  // parent − smaller would cost half the visits but loses the larger child's
  // spread whenever the cut leaves it much narrower than the parent.
  while (true) {
    if (!refit_pass(budget)) return SplitOutcome::kNone;
    if (job_.refit_larger) break;
    job_.refit_larger = true;
    job_.cursor = mem_.regions[job_.leaf].exemplars.head;
    clear_sums();
  }
  charge(budget, kCostPerExemplarMoved * mem_.regions[job_.leaf].exemplars.count);
  return commit_split(params);
}

void RegionTree::clear_sums() {
  const uint16_t words = 2U * linear_model::stats_size(features_, pool_.n_s());
  for (uint16_t k = 0; k < words; ++k) mem_.scratch[k] = 0U;
}

bool RegionTree::refit_pass(uint32_t* budget) {
  uint32_t* sums = mem_.scratch;
  const uint8_t n_s = pool_.n_s();
  const uint8_t n_in = static_cast<uint8_t>(features_ - 1U);
  const uint16_t tri = static_cast<uint16_t>(features_ * (features_ + 1U) / 2U);
  const uint32_t refit_cost = kCostPerRefitSum * linear_model::stats_size(features_, n_s);
  const bool want_left = job_.refit_larger ? !job_.small_is_left : job_.small_is_left;
  while (job_.cursor != kNoExemplar) {
    if (*budget == 0U) return false;
    const uint16_t e = job_.cursor;
    job_.cursor = pool_.next(e);
    const bool left = pool_.value(e, job_.cut.dim) < job_.cut.value;
    if (left != want_left) {
      charge(budget, kCostPerExemplarVisit);
      continue;
    }
    const int16_t* row = pool_.row_unchecked(e);
    int32_t p[kMaxFeatures];  // features as integers from the bottom of each range
    p[0] = 1;
    for (uint8_t v = 0; v < n_in; ++v) p[v + 1U] = row[v] - job_.raw_lo[v];
    uint16_t k = 0;
    for (uint8_t i = 0; i < features_; ++i) {
      for (uint8_t j = i; j < features_; ++j) add_to_sum(sums, k++, static_cast<int64_t>(p[i]) * p[j]);
    }
    for (uint8_t i = 0; i < features_; ++i) {
      for (uint8_t o = 0; o < n_s; ++o) {
        add_to_sum(sums, static_cast<uint16_t>(tri + i * n_s + o), static_cast<int64_t>(p[i]) * row[n_in + o]);
      }
    }
    charge(budget, refit_cost);
  }
  // To the model's units: feature i is c_i (p_i + δ_i) (c_i = resolution /
  // range, δ_i = where the range's bottom falls between two fixed-point
  // steps, 0 for integer ranges), output o is a_o q_o. The centred moments
  // come from the integer sums exactly, n Σ p_i p_j − Σ p_i Σ p_j (at most
  // 4096² · 65535² < 2⁶³), and are rounded to float only then.
  const uint8_t slot = job_.refit_larger ? mem_.regions[job_.leaf].stats_slot : job_.small_slot;
  CBLA_INVARIANT(slot < mem_.stats_capacity);
  float* stats = mem_.model_stats + static_cast<uint32_t>(slot) * mem_.model_stride;
  const int64_t n = int_sum_of(sums, 0);
  if (n <= 0) {
    linear_model::clear(stats, features_, n_s);
    charge(budget, kCostPerStatsConversion * linear_model::stats_size(features_, n_s));
    return true;
  }
  const float nf = static_cast<float>(n);
  const float inv_n = 1.0f / nf;
  float c[kMaxInputs];
  float mean_x[kMaxInputs];
  float mean_y[kMaxSensors];
  float comoments[kMaxInputs * (kMaxInputs + 1) / 2];
  float cross[kMaxInputs * kMaxSensors];
  for (uint8_t v = 0; v < n_in; ++v) {
    c[v] = pool_.resolution(v) / (pool_.hi(v) - pool_.lo(v));
    const float delta = static_cast<float>(job_.raw_lo[v]) - pool_.lo(v) / pool_.resolution(v);
    mean_x[v] = c[v] * (static_cast<float>(int_sum_of(sums, static_cast<uint16_t>(v + 1U))) * inv_n + delta);
  }
  uint16_t k = 0;
  for (uint8_t i = 0; i < n_in; ++i) {
    const int64_t sum_i = int_sum_of(sums, static_cast<uint16_t>(i + 1U));
    for (uint8_t j = i; j < n_in; ++j) {
      const int64_t sum_j = int_sum_of(sums, static_cast<uint16_t>(j + 1U));
      const uint16_t at =
          linear_model::tri_index(static_cast<uint8_t>(i + 1U), static_cast<uint8_t>(j + 1U), features_);
      const int64_t centred = n * int_sum_of(sums, at) - sum_i * sum_j;
      comoments[k++] = c[i] * c[j] * static_cast<float>(centred) * inv_n;
    }
  }
  for (uint8_t o = 0; o < n_s; ++o) {
    const float a = pool_.resolution(static_cast<uint8_t>(n_in + o));
    const int64_t q_sum = int_sum_of(sums, static_cast<uint16_t>(tri + o));  // Σ q_o (row 0)
    mean_y[o] = a * static_cast<float>(q_sum) * inv_n;
    for (uint8_t i = 0; i < n_in; ++i) {
      const int64_t sum_i = int_sum_of(sums, static_cast<uint16_t>(i + 1U));
      const int64_t pq = int_sum_of(sums, static_cast<uint16_t>(tri + (i + 1U) * n_s + o));
      cross[i * n_s + o] = c[i] * a * static_cast<float>(n * pq - sum_i * q_sum) * inv_n;
    }
  }
  linear_model::set_moments(stats, features_, n_s, nf, mean_x, mean_y, comoments, cross);
  charge(budget, kCostPerStatsConversion * linear_model::stats_size(features_, n_s));
  return true;
}

SplitOutcome RegionTree::decide_split(const EngineParams& params) {
  Region& parent = mem_.regions[job_.leaf];
  const SplitCandidate& cut = job_.cut;
  if (!cut.found || cut.quality() < std::max(parent.split_quality_bar, params.split_quality_threshold)) {
    // The cut does not explain enough of the variance: the split is retracted
    // before it takes effect, the region keeps its exemplars and model, and
    // only this region waits split_lock_steps before it tries again.
    parent.split_locked = true;
    parent.split_locked_at = job_.step;
    ++counters_.retractions;
    job_.phase = SplitJob::Phase::kNone;
    return SplitOutcome::kRetracted;
  }
  // The parent's statistics slot will pass to the larger child (the left on
  // a tie), the smaller takes a new one; both are refitted from their
  // exemplars before the commit.
  job_.small_is_left = cut.left_count < cut.right_count;
  job_.refit_larger = false;
  job_.small_slot = take_stats_slot();
  CBLA_INVARIANT(job_.small_slot != kNoRegion);  // a tree of R regions has at most (R + 1) / 2 leaves
  clear_sums();
  const uint8_t n_in = static_cast<uint8_t>(features_ - 1U);
  for (uint8_t v = 0; v < n_in; ++v) {
    // What storing the range's bottom gives (exemplars are clamped to it).
    job_.raw_lo[v] = static_cast<int16_t>(std::nearbyint(pool_.lo(v) / pool_.resolution(v)));
  }
  job_.cursor = parent.exemplars.head;
  job_.phase = SplitJob::Phase::kRefit;
  return SplitOutcome::kNone;
}

SplitOutcome RegionTree::commit_split(const EngineParams& params) {
  const uint8_t leaf = job_.leaf;
  const uint32_t step = job_.step;
  const SplitCandidate cut = job_.cut;
  Region& parent = mem_.regions[leaf];
  const uint8_t l = allocate(step);
  const uint8_t r = allocate(step);
  CBLA_INVARIANT(l != kNoRegion && r != kNoRegion);  // two free slots were checked at the start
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
  // The parent becomes internal; its statistics slot passes to the larger child.
  const uint8_t small_id = job_.small_is_left ? l : r;
  const uint8_t big_id = job_.small_is_left ? r : l;
  Region& smaller = mem_.regions[small_id];
  Region& bigger = mem_.regions[big_id];
  CBLA_INVARIANT(smaller.exemplars.count <= bigger.exemplars.count);
  bigger.stats_slot = parent.stats_slot;
  bigger.downdates = 0;
  parent.stats_slot = kNoRegion;
  smaller.stats_slot = job_.small_slot;
  smaller.downdates = 0;
  counters_.refits += 2U;
  parent.split_dim = cut.dim;
  parent.split_value = cut.value;
  parent.left = l;
  parent.right = r;
  inherit_history(l, params);
  inherit_history(r, params);
  ++counters_.splits;
  job_.phase = SplitJob::Phase::kNone;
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
    reward = kga_.update(c.kga, ring_of_child, Kga::from_fixed(Kga::unpack_error(mem_.exemplar_errors[e])),
                         params.kga_window, params.kga_delay);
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
