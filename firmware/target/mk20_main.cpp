// Size check only: the board linked with mk20dx256.ld (the Teensy 3.1's real
// flash and RAM, minus the core's share) so that a board that would not fit
// fails to link. Never run. With the board application present this is the
// product's portable part (Board + engines + safety); otherwise the bare
// engines of one cluster.
#ifdef TARGET_WITH_BOARD
#include "board_env.h"
int main() { return target::run_board(target::StepProbe{}).ok ? 0 : 1; }
#else
#include "cluster_env.h"
int main() { return target::run_cluster(target::StepProbe{}).ok ? 0 : 1; }
#endif
