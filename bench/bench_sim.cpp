// Simulator speed: simulated seconds per wall-clock second, full run folder
// written (steps.csv, trees, summary) as a user's run would.
//   sim_speed_exp2      experiment 2 (one cluster, 900 s)
//   sim_speed_row8_1h   8 clusters in a row, one simulated hour
#include <unistd.h>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "scenario.h"
#include "sim.h"

int main() {
  char tmpl[] = "/tmp/cbla-bench-XXXXXX";
  const char* dir = mkdtemp(tmpl);
  if (dir == nullptr) return 1;
  const std::string root = CBLA_SOURCE_DIR;
  try {
    cbla::sim::RunOptions opt;
    opt.progress = false;
    const cbla::sim::Scenario exp2 = cbla::sim::load_scenario(root + "/scenarios/exp2.json");
    opt.out_dir = std::string(dir) + "/exp2";
    const cbla::sim::RunResult a = cbla::sim::run(exp2, "exp2", opt);
    std::printf("sim_speed_exp2=%.0f x\n", a.simulated_s / a.wall_s);

    cbla::sim::Scenario row = cbla::sim::load_scenario(root + "/scenarios/row4.json");
    row.name = "row8_1h";
    row.duration_s = 3600.0;
    row.tree_every_s = 600.0f;
    row.boards.clear();
    for (int i = 0; i < 8; ++i) {
      cbla::sim::BoardSpec b;
      b.id = static_cast<uint8_t>(i + 1);
      b.x_m = 1.2f * static_cast<float>(i);
      b.facing_deg = 90.0f;
      if (i > 0) b.neighbours.push_back(static_cast<uint8_t>(i));
      if (i < 7) b.neighbours.push_back(static_cast<uint8_t>(i + 2));
      row.boards.push_back(b);
    }
    opt.out_dir = std::string(dir) + "/row8";
    const cbla::sim::RunResult r = cbla::sim::run(row, "row8_1h", opt);
    std::printf("sim_speed_row8_1h=%.0f x\n", r.simulated_s / r.wall_s);
    std::printf("sim_row8_1h_steps=%llu steps\n", static_cast<unsigned long long>(r.steps));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_sim: %s\n", e.what());
    return 1;
  }
  const std::string cleanup = std::string("rm -rf ") + dir;
  return std::system(cleanup.c_str()) == 0 ? 0 : 1;
}
