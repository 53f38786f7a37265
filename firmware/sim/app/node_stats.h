// What a run remembers of each engine's steps for summary.json: M(t), idle
// intervals, per-region counts and series. Everything else about a step
// goes to steps.csv and is not kept.
#pragma once
#include <cstdint>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "board/board.h"
#include "thinned_series.h"

namespace cbla::sim {

inline constexpr const char* kNodeNames[board::kNodesPerBoard] = {"protocell", "tentacle1", "tentacle2", "tentacle3"};

struct RegionStats {
  uint64_t n = 0;
  double sum_m = 0.0;
  ThinnedSeries value, error;  // per step in this region
  double first_t = 0.0, last_t = 0.0;
};

struct NodeStats {
  std::string key;
  bool protocell = false;
  ThinnedSeries m;  // M(t) per step, for the quarter/half metrics
  std::vector<std::pair<double, double>> idle_intervals;
  bool in_idle = false;
  double idle_start = 0.0;
  uint64_t idle_steps = 0, stale_steps = 0, band_steps = 0;
  uint8_t last_region_count = 1;
  std::map<int, RegionStats> regions;

  // One step of this node; `in_band`: the Protocell's M is inside the
  // scenario's band (exp. 1 band variant).
  void record(const board::StepEvent& ev, bool in_band);
  // The idle intervals, the one still open closed at `now_s`.
  std::vector<std::pair<double, double>> closed_idle_intervals(double now_s) const;
};

}  // namespace cbla::sim
