// Helpers shared by the engine suites: a one-sensor, one-actuator spec and
// engine memory sized like a small Protocell.
#pragma once
#include "cbla/engine.h"
#include "cbla/engine_storage.h"

namespace cbla_test {

inline cbla::NodeSpec led_spec() {
  cbla::NodeSpec spec;
  spec.n_s = 1;
  spec.n_m = 1;
  spec.s[0] = {"light", 0.0f, 4095.0f};
  spec.m[0] = {"led", 0.0f, 100.0f};
  return spec;
}

template <typename Storage>
struct Memory {
  Storage storage{};
  cbla::SplitScratch<Storage::kScratchEntries> scratch{};
  cbla::TreeMemory get() { return storage.memory(scratch.indices, scratch.kCapacity); }
};

using SmallStorage = cbla::EngineStorage<1, 1, 15, 600, 16, 40>;

}  // namespace cbla_test
