#include "node_stats.h"

namespace cbla::sim {

void NodeStats::record(const board::StepEvent& ev, bool in_band) {
  const cbla::StepRecord& r = *ev.record;
  const double t = static_cast<double>(ev.t_us) * 1e-6;
  const double ts = static_cast<double>(ev.t_select_us) * 1e-6;  // idle is a property of the choice
  m.push(r.m[0]);
  if (r.idle && !in_idle) {
    in_idle = true;
    idle_start = ts;
  } else if (!r.idle && in_idle) {
    in_idle = false;
    idle_intervals.emplace_back(idle_start, ts);
  }
  if (r.idle) ++idle_steps;
  if (ev.neighbours_stale) ++stale_steps;
  if (in_band) ++band_steps;
  last_region_count = r.region_count;
  RegionStats& rs = regions[r.region];
  if (rs.n == 0) rs.first_t = t;
  rs.last_t = t;
  ++rs.n;
  rs.sum_m += r.m[0];
  rs.value.push(r.action_value);
  rs.error.push(r.mean_error);
}

std::vector<std::pair<double, double>> NodeStats::closed_idle_intervals(double now_s) const {
  std::vector<std::pair<double, double>> out = idle_intervals;
  if (in_idle) out.emplace_back(idle_start, now_s);
  return out;
}

}  // namespace cbla::sim
