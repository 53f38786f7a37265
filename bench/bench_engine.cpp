// Engine benchmarks: native time per step, the worst step that splits, the
// two split searches compared, and bytes per engine. Prints `name=value unit`.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <vector>

#include "board/nodes.h"
#include "cbla/engine.h"
#include "cbla/engine_storage.h"

using namespace cbla;
using Clock = std::chrono::steady_clock;

namespace {

// A benchmark whose engine refuses its set-up measures nothing: stop loudly.
void require(bool ok, const char* what) {
  if (ok) return;
  std::fprintf(stderr, "bench_engine: %s failed\n", what);
  std::exit(1);
}

// The board application's node definitions, so every build steps the
// same sensorimotor spaces.
NodeSpec protocell_spec() { return board::ProtocellNode().spec(); }
NodeSpec tentacle_spec() { return board::TentacleNode().spec(); }

struct Timing {
  double mean_ns = 0;
  double split_max_ns = 0;
};

template <typename Storage, typename Env>
Timing time_engine(const NodeSpec& spec, EngineParams p, int steps, Env env, SplitSearch search) {
  auto storage = std::make_unique<Storage>();
  auto scratch = std::make_unique<SplitScratch<Storage::kScratchEntries>>();
  p.idle_enabled = false;
  Engine e;
  EngineOptions opt;
  opt.search = search;
  require(e.init(spec, p, storage->memory(scratch->indices, scratch->kCapacity), opt), "engine init");
  float s[kMaxSensors] = {};
  env(0.0f, s);
  e.start(s);
  float cands[kMaxCandidates];
  const uint16_t n = spec.m[0].hi > 10.0f ? grid_candidates(0, 100, 100, cands, kMaxCandidates)
                                          : grid_candidates(0, 3, 4, cands, kMaxCandidates);
  Timing t;
  double total = 0;
  for (int i = 0; i < steps; ++i) {
    const auto t0 = Clock::now();
    float m[1];
    const float idle[1] = {0.0f};
    require(e.select(cands, n, idle, m), "select");
    env(m[0], s);
    StepRecord rec;
    require(e.learn(s, &rec), "learn");
    const double ns = std::chrono::duration<double, std::nano>(Clock::now() - t0).count();
    total += ns;
    if (rec.split != SplitOutcome::kNone) t.split_max_ns = std::max(t.split_max_ns, ns);
  }
  t.mean_ns = total / steps;
  return t;
}

}  // namespace

int main() {
  Prng noise(1234);
  auto light = [&noise](float m, float* s) {
    const float sigma = 2.0f + 0.006f * m * m;
    s[0] = 400.0f + 30.0f * m + sigma * noise.gaussian();
    s[1] = 300.0f + 4.0f * noise.gaussian();
    s[2] = 310.0f + 4.0f * noise.gaussian();
  };
  auto frond = [&noise](float m, float* s) {
    const int a = static_cast<int>(m + 0.5f);
    const float x[4] = {0.0f, -34.0f, 34.0f, 0.0f}, y[4] = {0.0f, 21.0f, 21.0f, 41.0f};
    s[0] = x[a] + noise.gaussian();
    s[1] = y[a] + noise.gaussian();
    s[2] = 256.0f - static_cast<float>(a != 0) * 8.0f + noise.gaussian();
    s[3] = 300.0f + 4.0f * noise.gaussian();
    s[4] = 300.0f + 4.0f * noise.gaussian();
  };
  const Timing pc = time_engine<ProtocellStorage>(protocell_spec(), EngineParams::protocell_defaults(), 20000, light,
                                                  SplitSearch::kExactSweep);
  const Timing tc = time_engine<TentacleStorage>(tentacle_spec(), EngineParams::tentacle_defaults(), 2000, frond,
                                                 SplitSearch::kExactSweep);
  const Timing pr = time_engine<ProtocellStorage>(protocell_spec(), EngineParams::protocell_defaults(), 20000, light,
                                                  SplitSearch::kRandomCuts);
  std::printf("native_protocell_step_ns=%.0f ns\n", pc.mean_ns);
  std::printf("native_tentacle_step_ns=%.0f ns\n", tc.mean_ns);
  std::printf("native_split_step_ns=%.0f ns\n", std::max(pc.split_max_ns, tc.split_max_ns));

  // The two split searches on the same full region (512 exemplars of 3-D S).
  auto storage = std::make_unique<ProtocellStorage>();
  auto scratch = std::make_unique<SplitScratch<ProtocellStorage::kScratchEntries>>();
  ExemplarPool pool;
  require(pool.init(protocell_spec(), storage->exemplar_values, storage->exemplar_links, ProtocellStorage::kExemplars),
          "exemplar pool init");
  ExemplarList all;
  Prng prng(5);
  for (int i = 0; i < ProtocellStorage::kExemplars; ++i) {
    float s[3], m[1] = {prng.uniform(0.0f, 100.0f)}, sn[3];
    light(prng.uniform(0.0f, 100.0f), s);
    light(m[0], sn);
    pool.push_back(all, pool.store(s, m, sn));
  }
  for (SplitSearch search : {SplitSearch::kExactSweep, SplitSearch::kRandomCuts}) {
    const int reps = 50;
    SplitCandidate c;
    const auto t0 = Clock::now();
    for (int r = 0; r < reps; ++r) c = Splitter::find(pool, all, scratch->indices, scratch->kCapacity, 5, search, prng);
    const double ns = std::chrono::duration<double, std::nano>(Clock::now() - t0).count() / reps;
    const char* name = search == SplitSearch::kExactSweep ? "exact" : "random100";
    std::printf("split_search_%s_ns=%.0f ns\n", name, ns);
    std::printf("split_search_%s_quality=%.5f ratio\n", name, static_cast<double>(c.quality()));
  }
  std::printf("native_split_step_random100_ns=%.0f ns\n", pr.split_max_ns);

  const size_t engine_obj = sizeof(Engine);
  std::printf("engine_bytes_protocell=%zu B\n", sizeof(ProtocellStorage) + engine_obj);
  std::printf("engine_bytes_tentacle=%zu B\n", sizeof(TentacleStorage) + engine_obj);
  // Each engine of a board has its own (their split jobs can overlap).
  std::printf("split_scratch_bytes_protocell=%zu B\n", sizeof(SplitScratch<ProtocellStorage::kScratchEntries>));
  std::printf("split_scratch_bytes_tentacle=%zu B\n", sizeof(SplitScratch<TentacleStorage::kScratchEntries>));
  return 0;
}
