// See cluster_env.h. The environment is deliberately simple but learnable:
// the Protocell's light sensor sees its own LED plus noise and a slow drift,
// each Tentacle's accelerometer sees a fixed pose per action plus a little
// momentum from the previous one, and the IR readings follow slow triangle
// waves standing in for visitors and for the neighbouring boards' shares.
#include "cluster_env.h"

#include <cstring>

#include "board/nodes.h"
#include "cbla/engine.h"
#include "cbla/engine_storage.h"
#include "cbla/prng.h"

namespace target {
namespace {

constexpr int kTentacles = 3;
constexpr uint16_t kProtocellCandidates = 101;  // LED 0..100 in steps of 1
constexpr uint16_t kTentacleCandidates = 4;     // rest, left, right, centre

cbla::ProtocellStorage protocell_storage;
cbla::TentacleStorage tentacle_storage[kTentacles];
cbla::SplitScratch<cbla::ProtocellStorage::kScratchEntries> scratch;
cbla::Engine protocell;
cbla::Engine tentacles[kTentacles];

static_assert(cbla::ProtocellStorage::kScratchEntries >= cbla::TentacleStorage::kScratchEntries,
              "the shared split scratch must fit the largest engine");

// The board application's node definitions, so every build steps the
// same sensorimotor spaces.
cbla::NodeSpec protocell_spec() { return board::ProtocellNode().spec(); }
cbla::NodeSpec tentacle_spec() { return board::TentacleNode().spec(); }

float clampf(float v, float lo, float hi) { return v < lo ? lo : (v > hi ? hi : v); }

// Triangle wave in [lo, hi] with the given period in steps; integer phase so
// it is exact on every target.
float triangle(uint32_t t, uint32_t period, float lo, float hi) {
  const uint32_t half = period / 2U;
  const uint32_t p = t % period;
  const uint32_t up = p < half ? p : period - p;
  return lo + (hi - lo) * (static_cast<float>(up) / static_cast<float>(half));
}

uint32_t fnv1a(uint32_t h, float v) {
  uint32_t bits = 0;
  static_assert(sizeof(bits) == sizeof(v), "float is 32-bit");
  std::memcpy(&bits, &v, sizeof(bits));
  for (int i = 0; i < 4; ++i) {
    h ^= (bits >> (8 * i)) & 0xFFU;
    h *= 16777619U;
  }
  return h;
}

struct Env {
  cbla::Prng noise{0x5eedULL, 0x7a12ULL};
  float tentacle_prev[kTentacles] = {};

  float ir(uint32_t t) const { return triangle(t, 600U, 300.0f, 2600.0f); }
  float ir_neighbours(uint32_t t) const { return triangle(t + 137U, 900U, 200.0f, 1800.0f); }

  // Light = ambient drift + the LED's contribution (saturating above 80 %).
  void protocell(uint32_t t, float led, float* s) {
    const float own = led < 80.0f ? 28.0f * led : 2240.0f + 5.0f * (led - 80.0f);
    const float ambient = triangle(t, 1000U, 200.0f, 700.0f);
    s[0] = clampf(ambient + own + 12.0f * noise.gaussian(), 0.0f, 4095.0f);
    s[1] = clampf(ir(t) + 20.0f * noise.gaussian(), 0.0f, 4095.0f);
    s[2] = clampf(ir_neighbours(t), 0.0f, 4095.0f);
  }

  // Pose per action in accelerometer counts (256 LSB/g), plus momentum.
  void tentacle(int k, uint32_t t, float motion, float* s) {
    static const float kPose[4][3] = {
        {0.0f, 0.0f, 256.0f}, {-90.0f, 20.0f, 240.0f}, {90.0f, -20.0f, 240.0f}, {0.0f, 60.0f, 248.0f}};
    int a = static_cast<int>(motion + 0.5f);
    a = a < 0 ? 0 : (a > 3 ? 3 : a);
    const float carry = 0.3f * tentacle_prev[k];
    tentacle_prev[k] = kPose[a][0];
    s[0] = clampf(kPose[a][0] + carry + 6.0f * noise.gaussian(), -512.0f, 512.0f);
    s[1] = clampf(kPose[a][1] + 6.0f * noise.gaussian(), -512.0f, 512.0f);
    s[2] = clampf(kPose[a][2] + 6.0f * noise.gaussian(), -512.0f, 512.0f);
    s[3] = clampf(ir(t) + 20.0f * noise.gaussian(), 0.0f, 4095.0f);
    s[4] = clampf(ir_neighbours(t), 0.0f, 4095.0f);
  }
};

Env env;

uint32_t now_or_zero(const StepProbe& p) { return p.now != nullptr ? p.now() : 0U; }

void count(const cbla::StepRecord& rec, ClusterResult* r) {
  if (rec.split == cbla::SplitOutcome::kSplit) ++r->splits;
  if (rec.split == cbla::SplitOutcome::kRetracted) ++r->retractions;
  if (rec.idle) ++r->idle_steps;
}

}  // namespace

ClusterResult run_cluster(const StepProbe& probe) {
  ClusterResult r;
  r.digest = 2166136261U;
  cbla::EngineOptions opt;
  opt.seed = 1U;
  bool ok = protocell.init(protocell_spec(), cbla::EngineParams::protocell_defaults(),
                           protocell_storage.memory(scratch.indices, scratch.kCapacity), opt);
  for (int k = 0; k < kTentacles; ++k) {
    opt.seed = static_cast<uint64_t>(k) + 2U;
    ok = ok && tentacles[k].init(tentacle_spec(), cbla::EngineParams::tentacle_defaults(),
                                 tentacle_storage[k].memory(scratch.indices, scratch.kCapacity), opt);
  }
  if (!ok) return r;

  float s[cbla::kMaxSensors] = {};
  env.protocell(0U, 0.0f, s);
  protocell.start(s);
  for (int k = 0; k < kTentacles; ++k) {
    env.tentacle(k, 0U, 0.0f, s);
    tentacles[k].start(s);
  }

  float candidates[cbla::kMaxCandidates];
  const uint16_t np = cbla::grid_candidates(0.0f, 100.0f, kProtocellCandidates, candidates, cbla::kMaxCandidates);
  float tentacle_candidates[kTentacleCandidates];
  const uint16_t nt = cbla::grid_candidates(0.0f, 3.0f, kTentacleCandidates, tentacle_candidates, kTentacleCandidates);
  if (np != kProtocellCandidates || nt != kTentacleCandidates) return r;
  const float idle_action[1] = {0.0f};
  cbla::StepRecord rec;

  for (uint32_t t = 1; t <= kProtocellSteps; ++t) {
    float m[cbla::kMaxMotors] = {};
    // Only the engine's two halves are timed, not the environment.
    uint32_t t0 = now_or_zero(probe);
    ok = ok && protocell.select(candidates, np, idle_action, m);
    uint32_t ticks = now_or_zero(probe) - t0;
    env.protocell(t, m[0], s);
    t0 = now_or_zero(probe);
    ok = ok && protocell.learn(s, &rec);
    ticks += now_or_zero(probe) - t0;
    if (probe.on_step != nullptr) {
      probe.on_step(StepKind::kProtocell, ticks, rec.split != cbla::SplitOutcome::kNone);
    }
    r.digest = fnv1a(r.digest, m[0]);
    ++r.protocell_steps;
    count(rec, &r);

    if (t % kTentacleEvery != 0U) continue;
    for (int k = 0; k < kTentacles; ++k) {
      t0 = now_or_zero(probe);
      ok = ok && tentacles[k].select(tentacle_candidates, nt, idle_action, m);
      ticks = now_or_zero(probe) - t0;
      env.tentacle(k, t, m[0], s);
      t0 = now_or_zero(probe);
      ok = ok && tentacles[k].learn(s, &rec);
      ticks += now_or_zero(probe) - t0;
      if (probe.on_step != nullptr) {
        probe.on_step(StepKind::kTentacle, ticks, rec.split != cbla::SplitOutcome::kNone);
      }
      r.digest = fnv1a(r.digest, m[0]);
      ++r.tentacle_steps;
      count(rec, &r);
    }
  }
  r.protocell_regions = protocell.tree().count();
  r.ok = ok;
  return r;
}

}  // namespace target
