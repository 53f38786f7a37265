// Compile-time sized memory for one engine, and the default configurations
// of the two node types. Static storage of these types is the whole memory
// an engine will ever use; sizeof() is its footprint.
#pragma once
#include <cstddef>
#include <cstdint>

#include "cbla/kga.h"
#include "cbla/limits.h"
#include "cbla/linear_model.h"
#include "cbla/region_tree.h"

namespace cbla {

template <uint8_t NS, uint8_t NM, uint8_t Regions, uint16_t Exemplars, uint8_t Window, uint8_t Delay>
struct EngineStorage {
  static_assert(NS >= 1 && NS <= kMaxSensors, "sensor count");
  static_assert(NM >= 1 && NM <= kMaxMotors, "actuator count");
  static_assert(Regions >= 1 && Regions <= kMaxRegions, "region count");
  static_assert(Regions % 2 == 1, "a full binary tree has an odd number of regions");
  static_assert(Exemplars >= 2 && Exemplars <= kMaxExemplarsPerEngine, "exemplar count");
  static_assert(Window >= 1 && Window <= kMaxKgaWindow, "KGA window");
  static_assert(Delay >= 1 && Delay <= kMaxKgaDelay, "KGA delay");

  static constexpr uint8_t kSensors = NS;
  static constexpr uint8_t kMotors = NM;
  static constexpr uint8_t kFeatures = NS + NM + 1;
  static constexpr uint16_t kStatsStride = linear_model::stats_size(kFeatures, NS);
  static constexpr uint8_t kStatsSlots = (Regions + 1) / 2;
  static constexpr uint16_t kRing = Kga::ring_size(Window, Delay);
  static constexpr uint8_t kExemplarStride = 2 * NS + NM;
  static constexpr uint16_t kExemplars = Exemplars;
  // Split scratch entries this engine needs (RegionTree::init checks).
  static constexpr uint16_t kScratchEntries = split_scratch_entries(Exemplars, kFeatures, NS);
  static_assert(kStatsSlots <= 32, "statistics slots are tracked in a 32-bit mask");

  Region regions[Regions];
  float model_stats[kStatsSlots * kStatsStride];
  uint16_t kga_rings[Regions * kRing];
  int16_t exemplar_values[Exemplars * kExemplarStride];
  uint16_t exemplar_links[Exemplars];
  uint8_t exemplar_errors[Exemplars];

  // `scratch` is shared split workspace (≥ Exemplars entries).
  TreeMemory memory(uint32_t* scratch, uint16_t scratch_capacity) {
    TreeMemory m;
    m.regions = regions;
    m.region_capacity = Regions;
    m.model_stats = model_stats;
    m.model_stride = kStatsStride;
    m.stats_capacity = kStatsSlots;
    m.kga_rings = kga_rings;
    m.kga_window_capacity = Window;
    m.kga_delay_capacity = Delay;
    m.exemplar_values = exemplar_values;
    m.exemplar_links = exemplar_links;
    m.exemplar_errors = exemplar_errors;
    m.exemplar_capacity = Exemplars;
    m.scratch = scratch;
    m.scratch_capacity = scratch_capacity;
    return m;
  }
};

// Protocell: S = [ambient light, IR, neighbours' IR], M = [LED duty].
// KGA rings hold up to δ 12 / τ 36 (twice the defaults; the 2015 code's
// 10 / 30), a Tentacle's up to 4 / 6 (the 2015 code's 3 / 5): a larger
// kga_window or kga_delay is refused by Engine::set_params.
using ProtocellStorage = EngineStorage<3, 1, 15, 384, 12, 36>;
// Tentacle: S = [accel x, y, z, IR, neighbours' IR], M = [motion 0..3].
using TentacleStorage = EngineStorage<5, 1, 11, 96, 4, 6>;

// Split workspace for the largest engine of a board; engines of one board
// step one at a time, so they share it.
template <uint16_t N>
struct SplitScratch {
  uint32_t indices[N];  // sort key and exemplar index per entry
  static constexpr uint16_t kCapacity = N;
};

}  // namespace cbla
