// Native twin of the emulated board: the same cluster_env.cpp / board_env.cpp
// and portable libraries compiled for the host; tools/target.sh checks both
// print the same digests (same actions chosen, bit for bit).
#include <cstdio>

#include "board_env.h"
#include "cluster_env.h"

int main() {
  const target::ClusterResult r = target::run_cluster(target::StepProbe{});
  std::printf("protocell_steps=%u\ntentacle_steps=%u\nsplits=%u\ndigest=0x%08x\n", r.protocell_steps, r.tentacle_steps,
              r.splits, r.digest);
  bool ok = r.ok;
  const target::BoardResult b = target::run_board(target::StepProbe{});
  std::printf("board_protocell_steps=%u\nboard_tentacle_steps=%u\nboard_digest=0x%08x\n", b.protocell_steps,
              b.tentacle_steps, b.digest);
  ok = ok && b.ok;
  const target::WorstTickResult w = target::run_worst_tick(target::StepProbe{});
  std::printf("worst_tick_full_pools=%u\nworst_tick_splitting_engines=%u\nworst_tick_config_writes=%u\n", w.full_pools,
              w.splitting_engines, w.config_writes);
  std::printf("worst_run_splits=%u\nworst_digest=0x%08x\n", w.splits, w.digest);
  ok = ok && w.ok;
  const target::BoardResult v = target::run_board(target::StepProbe{}, true);
  std::printf("vi_board_protocell_steps=%u\nvi_board_tentacle_steps=%u\nvi_board_digest=0x%08x\n", v.protocell_steps,
              v.tentacle_steps, v.digest);
  ok = ok && v.ok;
  const target::WorstTickResult vw = target::run_worst_tick(target::StepProbe{}, true);
  std::printf("vi_worst_tick_full_pools=%u\nvi_worst_tick_splitting_engines=%u\nvi_worst_tick_config_writes=%u\n",
              vw.full_pools, vw.splitting_engines, vw.config_writes);
  std::printf("vi_worst_run_splits=%u\nvi_worst_digest=0x%08x\n", vw.splits, vw.digest);
  ok = ok && vw.ok;
  return ok ? 0 : 1;
}
