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

// NS inputs: the node's physical sensors (today's configuration); a node
// may take up to NSVirtual inputs with its virtual inputs on (board/nodes.h).
// The exemplar values are one fixed arena sized for NS: with more inputs the
// same bytes hold fewer, longer exemplars (exemplars_for), and the tree of
// the longer configuration has RegionsVirtual regions, whose leaves'
// statistics must fit in model_stats. With n_s <= NS the memory is exactly
// the plain configuration's, so runs without virtual inputs do not move.
template <uint8_t NS, uint8_t NM, uint8_t Regions, uint16_t Exemplars, uint8_t Window, uint8_t Delay,
          uint8_t NSVirtual = NS, uint8_t RegionsVirtual = Regions>
struct EngineStorage {
  static_assert(NS >= 1 && NS <= kMaxSensors, "sensor count");
  static_assert(NSVirtual >= NS && NSVirtual <= kMaxSensors, "sensor count with virtual inputs");
  static_assert(NM >= 1 && NM <= kMaxMotors, "actuator count");
  static_assert(Regions >= 1 && Regions <= kMaxRegions, "region count");
  static_assert(Regions % 2 == 1, "a full binary tree has an odd number of regions");
  static_assert(RegionsVirtual >= 1 && RegionsVirtual <= Regions && RegionsVirtual % 2 == 1,
                "regions with virtual inputs: an odd count within the region array");
  static_assert(Exemplars >= 2 && Exemplars <= kMaxExemplarsPerEngine, "exemplar count");
  static_assert(Window >= 1 && Window <= kMaxKgaWindow, "KGA window");
  static_assert(Delay >= 1 && Delay <= kMaxKgaDelay, "KGA delay");

  static constexpr uint8_t kSensors = NS;
  static constexpr uint8_t kKgaWindow = Window;  // the largest kga_window its rings hold
  static constexpr uint8_t kKgaDelay = Delay;    // the largest kga_delay
  static constexpr uint8_t kSensorsVirtual = NSVirtual;
  static constexpr uint8_t kMotors = NM;
  static constexpr uint8_t kFeatures = NS + NM + 1;
  static constexpr uint16_t kStatsStride = linear_model::stats_size(kFeatures, NS);
  static constexpr uint8_t kStatsSlots = (Regions + 1) / 2;
  static constexpr uint16_t kRing = Kga::ring_size(Window, Delay);
  static constexpr uint8_t kExemplarStride = 2 * NS + NM;
  static constexpr uint16_t kExemplars = Exemplars;
  static constexpr uint32_t kExemplarValues = static_cast<uint32_t>(Exemplars) * kExemplarStride;

  // Exemplars the arena holds for a node of n_s inputs (0 beyond NSVirtual).
  static constexpr uint16_t exemplars_for(uint8_t n_s) {
    if (n_s <= NS) return Exemplars;
    if (n_s <= NSVirtual) return static_cast<uint16_t>(kExemplarValues / (2U * n_s + NM));
    return 0U;
  }
  static constexpr uint8_t regions_for(uint8_t n_s) {
    if (n_s <= NS) return Regions;
    if (n_s <= NSVirtual) return RegionsVirtual;
    return 0U;
  }
  static constexpr uint16_t stats_stride_for(uint8_t n_s) {
    return n_s <= NS ? kStatsStride : linear_model::stats_size(static_cast<uint8_t>(n_s + NM + 1), n_s);
  }
  static constexpr uint16_t kExemplarsVirtual = exemplars_for(NSVirtual);
  static constexpr uint8_t kStatsSlotsVirtual = (RegionsVirtual + 1) / 2;
  static constexpr uint32_t kStatsFloatsPlain = static_cast<uint32_t>(kStatsSlots) * kStatsStride;
  static constexpr uint32_t kStatsFloatsVirtual =
      static_cast<uint32_t>(kStatsSlotsVirtual) * stats_stride_for(NSVirtual);
  static constexpr uint32_t kStatsFloats =
      kStatsFloatsPlain > kStatsFloatsVirtual ? kStatsFloatsPlain : kStatsFloatsVirtual;
  // Split scratch entries this engine needs (RegionTree::init checks): the
  // larger of the two configurations (exemplars fall and statistics grow
  // with n_s, so the two ends bound every count in between).
  static constexpr uint16_t kScratchEntriesPlain = split_scratch_entries(Exemplars, kFeatures, NS);
  static constexpr uint16_t kScratchEntriesVirtual =
      split_scratch_entries(kExemplarsVirtual, static_cast<uint8_t>(NSVirtual + NM + 1), NSVirtual);
  static constexpr uint16_t kScratchEntries =
      kScratchEntriesPlain > kScratchEntriesVirtual ? kScratchEntriesPlain : kScratchEntriesVirtual;
  static_assert(kStatsSlots <= 32, "statistics slots are tracked in a 32-bit mask");
  static_assert(kExemplarsVirtual >= 2, "the arena must hold exemplars of the longest configuration");
  static_assert(static_cast<uint32_t>(kExemplarsVirtual) * (2U * NSVirtual + NM) <= kExemplarValues,
                "the longest exemplars fit the arena");

  Region regions[Regions];
  float model_stats[kStatsFloats];
  uint16_t kga_rings[Regions * kRing];
  int16_t exemplar_values[kExemplarValues];
  uint16_t exemplar_links[Exemplars];
  uint8_t exemplar_errors[Exemplars];

  // The memory of a node with n_s inputs (default: the plain NS, today's
  // layout). `scratch` is split workspace (>= kScratchEntries). An n_s this
  // storage cannot hold gives a memory RegionTree::init refuses.
  TreeMemory memory(uint32_t* scratch, uint16_t scratch_capacity, uint8_t n_s = NS) {
    TreeMemory m;
    const uint8_t regions_used = regions_for(n_s);
    const uint16_t exemplars_used = exemplars_for(n_s);
    if (regions_used == 0U || exemplars_used == 0U) return m;  // null pointers: refused
    m.regions = regions;
    m.region_capacity = regions_used;
    m.model_stats = model_stats;
    m.model_stride = stats_stride_for(n_s);
    m.stats_capacity = static_cast<uint8_t>((regions_used + 1U) / 2U);
    m.kga_rings = kga_rings;
    m.kga_window_capacity = Window;
    m.kga_delay_capacity = Delay;
    m.exemplar_values = exemplar_values;
    m.exemplar_links = exemplar_links;
    m.exemplar_errors = exemplar_errors;
    m.exemplar_capacity = exemplars_used;
    m.scratch = scratch;
    m.scratch_capacity = scratch_capacity;
    return m;
  }
};

// Protocell: S = [ambient light, IR, neighbours' IR], M = [LED duty]; with
// virtual inputs + neighbours' activity (4 inputs: 298 exemplars, 9 regions,
// so the leaves' statistics fit the plain configuration's bytes).
// KGA rings hold up to δ 12 / τ 36 (twice the defaults; the 2015 code's
// 10 / 30), a Tentacle's up to 4 / 6 (the 2015 code's 3 / 5): a larger
// kga_window or kga_delay is refused by Engine::set_params.
using ProtocellStorage = EngineStorage<3, 1, 15, 384, 12, 36, 4, 9>;
// Tentacle: S = [accel x, y, z, IR, neighbours' IR], M = [motion 0..3]; with
// virtual inputs + cluster activity (6 inputs: 81 exemplars, 7 regions, so
// the leaves' statistics fit the plain configuration's bytes).
using TentacleStorage = EngineStorage<5, 1, 11, 96, 4, 6, 6, 7>;
static_assert(ProtocellStorage::kExemplarsVirtual == 298U, "documented in docs/firmware.md");
static_assert(TentacleStorage::kExemplarsVirtual == 81U, "documented in docs/firmware.md");
// The virtual configurations cost no statistics RAM (the MK20 link has only
// a few bytes to spare: docs/firmware.md, "Memory budget"); a Tentacle's split
// scratch grows (2 x its larger statistics), a Protocell's does not.
static_assert(ProtocellStorage::kStatsFloats == ProtocellStorage::kStatsFloatsPlain &&
                  TentacleStorage::kStatsFloats == TentacleStorage::kStatsFloatsPlain,
              "virtual inputs cost no statistics RAM");
static_assert(ProtocellStorage::kScratchEntries == ProtocellStorage::kScratchEntriesPlain, "Protocell scratch");

// Split workspace for the largest engine of a board; engines of one board
// step one at a time, so they share it.
template <uint16_t N>
struct SplitScratch {
  uint32_t indices[N];  // sort key and exemplar index per entry
  static constexpr uint16_t kCapacity = N;
};

}  // namespace cbla
