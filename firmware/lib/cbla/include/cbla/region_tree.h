// The expert tree (paper Figs. 5-6): regions of sensorimotor space, each with
// its exemplars, linear model statistics, KGA and action value; a leaf can be
// split in two by the splitter.
//
// Bounded memory: regions, model statistics, KGA rings and exemplars all live
// in caller-owned arrays (see engine_storage.h). Eviction policy when the
// exemplar pool is full: a learned leaf (mean error ≤ τ2, so it will not
// split again) holding more than 8 exemplars per model feature drops its
// oldest one, the fullest such leaf first; if there is none, the fullest
// leaf drops its oldest (the leaf being appended to wins ties). Regions still
// worth splitting keep collecting towards τ1, every region keeps its most
// recent experience, and a changed environment is forgotten.
// When no two free region slots are left, splitting stops.
#pragma once
#include <cstdint>
#include <cstring>

#include "cbla/exemplar_pool.h"
#include "cbla/float_order.h"
#include "cbla/kga.h"
#include "cbla/limits.h"
#include "cbla/linear_model.h"
#include "cbla/params.h"
#include "cbla/splitter.h"
#include "support/invariant.h"

namespace cbla {

struct Region {
  bool in_use = false;
  uint8_t parent = kNoRegion;
  uint8_t left = kNoRegion;   // SM[split_dim] <  split_value
  uint8_t right = kNoRegion;  // SM[split_dim] >= split_value
  uint8_t split_dim = 0;
  uint8_t depth = 0;
  uint8_t stats_slot = kNoRegion;  // model statistics slot; only leaves hold one
  float split_value = 0.0f;
  float tau1 = 0.0f;               // split threshold of this region
  float split_quality_bar = 0.0f;  // a split of this region must explain at least this much
  float action_value = 0.0f;
  // Experience N of criterion 1: exemplars this region has received (its
  // share of the parent's at the split, plus every append since). It keeps
  // counting when the pool makes the region forget its oldest exemplars, so
  // a region can reach a τ1 larger than what it can store.
  uint32_t experience = 0;
  uint32_t split_locked_at = 0;  // step of the last retraction (valid when split_locked)
  bool split_locked = false;
  uint16_t downdates = 0;  // evictions since the statistics were rebuilt
  uint32_t created_step = 0;
  ExemplarList exemplars;
  KgaState kga;

  bool is_leaf() const { return left == kNoRegion; }
};

// Split scratch entries a tree needs: the cut search sorts one entry per
// exemplar; the refit of a child keeps one 64-bit sum (two entries) per model
// statistic.
constexpr uint16_t split_scratch_entries(uint16_t exemplars, uint8_t features, uint8_t outputs) {
  return exemplars > 2U * linear_model::stats_size(features, outputs)
             ? exemplars
             : 2U * linear_model::stats_size(features, outputs);
}

// Caller-owned memory of one tree.
struct TreeMemory {
  Region* regions = nullptr;
  uint8_t region_capacity = 0;  // ≤ kMaxRegions
  // Only leaves need model statistics and a tree of R regions has at most
  // (R + 1) / 2 leaves, so stats_capacity = (region_capacity + 1) / 2.
  float* model_stats = nullptr;  // stats_capacity × model_stride floats
  uint16_t model_stride = 0;
  uint8_t stats_capacity = 0;
  uint16_t* kga_rings = nullptr;  // region_capacity × Kga::ring_size(window_cap, delay_cap)
  uint8_t kga_window_capacity = 0;
  uint8_t kga_delay_capacity = 0;
  int16_t* exemplar_values = nullptr;  // exemplar_capacity × (2·n_s + n_m)
  uint16_t* exemplar_links = nullptr;  // exemplar_capacity
  // exemplar_capacity: the prediction error made on each stored exemplar
  // (Kga::to_fixed packed by kga::pack_error: 3 % steps), so a split can hand
  // each child the errors of its part.
  uint8_t* exemplar_errors = nullptr;
  uint16_t exemplar_capacity = 0;
  uint32_t* scratch = nullptr;  // ≥ split_scratch_entries(); shared only by engines whose splits never overlap
  uint16_t scratch_capacity = 0;
};

enum class SplitOutcome : uint8_t { kNone = 0, kSplit = 1, kRetracted = 2 };

// A child's split must explain at least this fraction of what its parent's
// split explained (the 2015 code's split_quality_decay).
constexpr float kSplitQualityDecay = 0.5f;

// A split in progress (RegionTree::start_split): the cut search, then the
// model statistics of each child, then the commit. All its state is
// here (fixed size) and in the tree's scratch, which it holds until done.
struct SplitJob {
  enum class Phase : uint8_t { kNone = 0, kSearch = 1, kRefit = 2 };
  Phase phase = Phase::kNone;
  uint8_t leaf = kNoRegion;
  uint8_t small_slot = kNoRegion;  // statistics slot the smaller child will take
  bool small_is_left = false;
  bool refit_larger = false;        // the refit's second pass: the larger child
  uint16_t cursor = kNoExemplar;    // next exemplar of the leaf the refit visits
  int16_t raw_lo[kMaxInputs] = {};  // each input's range bottom in fixed point
  uint32_t step = 0;                // step the split was asked at
  SplitCandidate cut;
  ExactSweep sweep;
};

struct TreeCounters {
  uint32_t appends = 0;
  uint32_t evictions = 0;
  uint32_t splits = 0;
  uint32_t retractions = 0;
  uint32_t splits_refused_full = 0;  // criteria met but no free region slots
  uint32_t refits = 0;
};

class RegionTree {
 public:
  [[nodiscard]] bool init(const NodeSpec& spec, const TreeMemory& mem, const EngineParams& params, uint32_t step);

  // Leaf containing the sensorimotor point sm (n_s + n_m values).
  uint8_t find_leaf(const float* sm) const;
  // The leaves find_leaf() reaches from sm when only SM[dim] varies, in
  // ascending order of SM[dim], each with its range of key(SM[dim]) values
  // [lo, hi): find_leaf's decisions for a whole row of candidates at once.
  struct Slice {
    int64_t lo;
    int64_t hi;
    uint8_t leaf;
  };
  uint8_t slices(const float* sm, uint8_t dim, Slice* out, uint8_t capacity) const;
  // A float's order as an integer's (cbla/float_order.h; NaN above
  // everything, as `NaN < v` is false): find_leaf compares integers, not soft
  // floats, with exactly the decisions of `sm[d] < split_value`.
  static int32_t key(float v) { return float_order_key(v); }
  // Model prediction S'(t+1) of the leaf for sm. A linear model says
  // nothing about inputs beyond its data (an input that sat still in the
  // region has a slope fitted on its noise), so an input certainly beyond
  // the leaf's exemplars (linear_model::beyond_samples) is first held to
  // the span it has among them: such a query is answered as at the edge of
  // the data, not extrapolated.
  void predict(uint8_t leaf, const float* sm, float ridge, float* s_pred) const;
  // Stores [S, M, S'] in the leaf (evicting as documented), updates its model
  // statistics and KGA with `error`; returns the reward.
  float append(uint8_t leaf, const float* s, const float* m, const float* s_next, float error,
               const EngineParams& params);
  // Split criteria N > τ1 and <e> > τ2, and the region's own split lock
  // (free slots are split()'s business). Wrap-safe in `step`.
  bool wants_split(uint8_t leaf, const EngineParams& params, uint32_t step) const;
  // Attempts the split of `leaf`: finds the best cut; keeps it when its
  // quality reaches both the threshold and the region's own bar (its
  // parent's split quality × kSplitQualityDecay, as in the 2015 code),
  // otherwise retracts it and locks splitting of this region alone for
  // split_lock_steps. Runs to the end (start_split with no budget).
  SplitOutcome split(uint8_t leaf, const EngineParams& params, SplitSearch search, Prng& prng, uint32_t step);
  // The same split as a job: starts it and works on it for about `*budget`
  // units (≈ Cortex-M4 instructions; what was spent is subtracted). Returns
  // the outcome when it finished, kNone while it is still pending
  // (split_pending(); continue_split() goes on with it). The exact sweep
  // runs in slices; the paper's random cuts draw from `prng` and run at once.
  // Until it finishes, the tree is as before the split, and nothing may
  // append to or evict from this tree (the engine finishes a pending split
  // before its next learning step).
  SplitOutcome start_split(uint8_t leaf, const EngineParams& params, SplitSearch search, Prng& prng, uint32_t step,
                           uint32_t* budget);
  SplitOutcome continue_split(const EngineParams& params, uint32_t* budget);
  bool split_pending() const { return job_.phase != SplitJob::Phase::kNone; }

  uint8_t capacity() const { return mem_.region_capacity; }
  uint8_t count() const { return count_; }
  uint8_t leaf_count() const;
  // `id` must be a slot of this tree (find_leaf, valid() or a Region link).
  const Region& region(uint8_t id) const {
    CBLA_INVARIANT(id < mem_.region_capacity);
    return mem_.regions[id];
  }
  bool valid(uint8_t id) const { return id < mem_.region_capacity && mem_.regions[id].in_use; }
  const ExemplarPool& pool() const { return pool_; }
  const TreeCounters& counters() const { return counters_; }
  uint8_t features() const { return features_; }
  uint8_t outputs() const { return pool_.n_s(); }
  // Solved model weights of a region (features × outputs floats); false if unusable.
  [[nodiscard]] bool weights(uint8_t id, float ridge, float* w) const;
  // Multiplies every region's τ1 by `factor` (the root threshold changed).
  void scale_split_thresholds(float factor);
  // Rebuilds the model statistics of a region from its exemplars.
  void refit(uint8_t id);
  // Sum of exemplars over leaves; equals pool().used() (test invariant).
  uint32_t exemplars_in_leaves() const;

 private:
  float* stats(uint8_t id) const;
  uint16_t* ring(uint8_t id) const { return mem_.kga_rings + static_cast<uint32_t>(id) * ring_size_; }
  void add_to_stats(uint8_t id, uint16_t exemplar, float weight);
  // Holds the inputs of `q` (SM in the pool's fixed point) flagged in
  // `beyond` to their span among the leaf's exemplars (predict()).
  void hold_to_data(uint8_t leaf, const bool* beyond, int16_t* q) const;
  uint8_t allocate(uint32_t step);
  uint8_t take_stats_slot();
  void evict_one(uint8_t preferred_leaf, float error_threshold);
  // The exemplar just before the oldest of leaf `id` whose action lies within
  // √3 standard deviations of the leaf's mean action, in every action
  // dimension; kNoExemplar when that is the oldest itself (or none is).
  uint16_t before_forgettable(uint8_t id) const;
  void inherit_history(uint8_t child, const EngineParams& params);
  SplitOutcome decide_split(const EngineParams& params);
  SplitOutcome commit_split(const EngineParams& params);
  // One child's exact refit (SplitJob::refit_larger says which); false while
  // the budget ran out before its last exemplar.
  bool refit_pass(uint32_t* budget);
  void clear_sums();

  TreeMemory mem_;
  ExemplarPool pool_;
  Kga kga_;
  TreeCounters counters_;
  uint16_t ring_size_ = 0;
  uint8_t features_ = 0;
  uint8_t count_ = 0;
  uint32_t stats_in_use_ = 0;  // bit per statistics slot
  SplitJob job_;
};

}  // namespace cbla
