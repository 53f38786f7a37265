// A full cluster (1 Protocell + 3 Tentacle engines) stepped against a small
// deterministic environment, shared by the QEMU image and its native twin so
// that both must choose exactly the same actions (tools/target.sh compares
// the digests). Portable: no stdio, no heap, firmware warning flags.
#pragma once
#include <cstdint>

namespace target {

enum class StepKind : uint8_t { kProtocell = 0, kTentacle = 1 };

// Called around each engine step (select + actuate + learn). `split` is true
// when that step split or retracted a region. May be null.
struct StepProbe {
  uint32_t (*now)() = nullptr;  // monotonic tick counter (QEMU: FPGAIO)
  void (*on_step)(StepKind kind, uint32_t ticks, bool split) = nullptr;
};

struct ClusterResult {
  uint32_t digest = 0;  // FNV-1a over the bits of every chosen M
  uint32_t protocell_steps = 0;
  uint32_t tentacle_steps = 0;  // summed over the three tentacles
  uint32_t splits = 0;          // successful splits, all engines
  uint32_t retractions = 0;
  uint32_t idle_steps = 0;        // steps whose M was chosen in idle mode
  uint8_t protocell_regions = 0;  // regions in the Protocell tree at the end
  bool ok = false;
};

constexpr uint32_t kProtocellSteps = 2000;
// Tentacles run every kTentacleEvery Protocell steps (the real ratio is 250;
// compressed so that they get enough steps to split in a short run).
constexpr uint32_t kTentacleEvery = 50;
constexpr uint32_t kTentacleStepsEach = kProtocellSteps / kTentacleEvery;

// Runs the whole cluster once from a fixed seed. Deterministic.
ClusterResult run_cluster(const StepProbe& probe);

}  // namespace target
