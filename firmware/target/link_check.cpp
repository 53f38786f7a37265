// Cortex-M4 link check of the portable engine: a full board's engines in
// static storage, stepped against a trivial environment. Built by
// tools/build_arm.sh with the Teensy 3.1 flags; the script then fails if the
// image pulls in malloc or operator new.
#include <cstdint>

#include "cbla/engine.h"
#include "cbla/engine_storage.h"

namespace {

cbla::ProtocellStorage protocell_storage;
cbla::TentacleStorage tentacle_storage[3];
cbla::SplitScratch<cbla::ProtocellStorage::kExemplars> scratch;
cbla::Engine engines[4];

cbla::NodeSpec protocell_spec() {
  cbla::NodeSpec s;
  s.n_s = 3;
  s.n_m = 1;
  s.s[0] = {"ambient_light", 0.0f, 4095.0f};
  s.s[1] = {"ir", 0.0f, 4095.0f};
  s.s[2] = {"ir_neighbours", 0.0f, 4095.0f};
  s.m[0] = {"led", 0.0f, 100.0f};
  return s;
}

cbla::NodeSpec tentacle_spec() {
  cbla::NodeSpec s;
  s.n_s = 5;
  s.n_m = 1;
  s.s[0] = {"accel_x", -512.0f, 512.0f};
  s.s[1] = {"accel_y", -512.0f, 512.0f};
  s.s[2] = {"accel_z", -512.0f, 512.0f};
  s.s[3] = {"ir", 0.0f, 4095.0f};
  s.s[4] = {"ir_neighbours", 0.0f, 4095.0f};
  s.m[0] = {"motion", 0.0f, 3.0f};
  return s;
}

}  // namespace

int main() {
  cbla::EngineOptions opt;
  const cbla::NodeSpec ps = protocell_spec();
  const cbla::NodeSpec ts = tentacle_spec();
  bool ok = engines[0].init(ps, cbla::EngineParams::protocell_defaults(),
                            protocell_storage.memory(scratch.indices, scratch.kCapacity), opt);
  for (int i = 0; i < 3; ++i) {
    opt.seed = static_cast<uint64_t>(i + 2);
    ok = ok && engines[i + 1].init(ts, cbla::EngineParams::tentacle_defaults(),
                                   tentacle_storage[i].memory(scratch.indices, scratch.kCapacity), opt);
  }
  if (!ok) return 1;
  float s[cbla::kMaxSensors] = {300.0f, 300.0f, 300.0f, 300.0f, 300.0f};
  for (cbla::Engine& e : engines) e.start(s);
  float candidates[cbla::kMaxCandidates];
  uint32_t checksum = 0;
  for (int step = 0; step < 300; ++step) {
    const uint16_t n = cbla::grid_candidates(0.0f, 100.0f, 101, candidates, cbla::kMaxCandidates);
    float m[1];
    const float idle[1] = {0.0f};
    engines[0].select(candidates, n, idle, m);
    const float light[3] = {300.0f + 30.0f * m[0], 300.0f, 300.0f};
    cbla::StepRecord rec;
    engines[0].learn(light, &rec);
    checksum += static_cast<uint32_t>(m[0]);
  }
  return checksum == 0U ? 2 : 0;
}
