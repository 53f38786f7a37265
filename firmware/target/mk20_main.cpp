// Size check only: the board linked with mk20dx256.ld (the Teensy 3.1's real
// flash and RAM, minus the core's share) so that a board that would not fit
// fails to link. Never run. This is the product's portable part (Board,
// engines, safety, bus service).
#include "board_env.h"
int main() { return target::run_board(target::StepProbe{}).ok ? 0 : 1; }
