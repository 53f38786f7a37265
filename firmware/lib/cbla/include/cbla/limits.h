// Compile-time capacities of the engine. Every array in the engine is sized
// from these; runtime configurations are validated against them.
#pragma once
#include <cstdint>

namespace cbla {

constexpr uint8_t kMaxSensors = 6;                        // dims of S
constexpr uint8_t kMaxMotors = 2;                         // dims of M
constexpr uint8_t kMaxInputs = kMaxSensors + kMaxMotors;  // dims of SM
constexpr uint8_t kMaxFeatures = kMaxInputs + 1;          // SM plus the bias term
constexpr uint8_t kMaxRegions = 31;                       // regions per engine (root included)
constexpr uint8_t kNoRegion = 0xFF;
constexpr uint8_t kMaxKgaWindow = 16;              // δ: errors averaged
constexpr uint8_t kMaxKgaDelay = 48;               // τ: steps metaM looks back
constexpr uint16_t kMaxCandidates = 128;           // candidate actions per step
constexpr uint16_t kMaxIdleWindow = 32;            // steps in the idle-mode window
constexpr uint16_t kMaxExemplarsPerEngine = 4096;  // hard ceiling; pools are sized per engine

static_assert(kMaxRegions < kNoRegion, "region ids must fit uint8_t with a sentinel");
static_assert(kMaxExemplarsPerEngine < 0xFFFFU, "exemplar links are uint16_t with a sentinel");

}  // namespace cbla
