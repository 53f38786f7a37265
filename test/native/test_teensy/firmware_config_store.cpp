// firmware/src/config_store.cpp as the Teensy build compiles it, here against the
// native stand-in of the Teensy API (firmware/sim/teensy_standin).
#include "../../../firmware/src/config_store.cpp"  // NOLINT(bugprone-suspicious-include)
