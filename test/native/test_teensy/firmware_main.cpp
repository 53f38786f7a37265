// firmware/src/main.cpp as the Teensy build compiles it, here against the
// native stand-in of the Teensy API (firmware/sim/teensy_standin).
// The suite flashes board id 5 (as `-DCBLA_BOARD_ID=5` at flash time).
#define CBLA_BOARD_ID 5
#include "../../../firmware/src/main.cpp"  // NOLINT(bugprone-suspicious-include)
