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
  return ok ? 0 : 1;
}
