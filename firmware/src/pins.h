// Pin map of one cluster board (Teensy 3.1 / MK20DX256). The one place that
// names a pin; docs/firmware.md has the same table and the wiring.
#pragma once
#include <stdint.h>

namespace pins {

// CAN: FlexCAN0 on its default pins (FlexCAN_T4 selects them), to a 3.3 V
// transceiver (SN65HVD230; an MCP2551 needs 5 V and a level-safe RX).
constexpr uint8_t kCanTx = 3;
constexpr uint8_t kCanRx = 4;

// Protocell: high-power LED through a constant-current driver's PWM/dim input.
constexpr uint8_t kLedPwm = 5;  // FTM0

// SMA wires, one logic-level N-MOSFET each (e.g. IRLB8721, gate resistor +
// pull-down, flyback diode). All FTM0 so they share one PWM frequency.
constexpr uint8_t kSma[3][2] = {
    {6, 9},    // tentacle 1: left, right
    {10, 20},  // tentacle 2
    {22, 23},  // tentacle 3
};

// Analog inputs (12-bit with analogReadResolution(12)).
constexpr uint8_t kAmbientLight = 14;  // A0: CdS photoresistor (GL5528 class) divider next to the Protocell
constexpr uint8_t kIr = 15;            // A1: Sharp GP2Y0A02YK0F IR proximity sensor (0.4-2.8 V, direct)

// I2C0: SDA 18, SCL 19, 4.7 kΩ pull-ups to 3.3 V. The three tentacles'
// ADXL345 accelerometers all answer at 0x53 (SDO low), so they sit behind a
// TCA9548A multiplexer at 0x70, channels 0..2.
constexpr uint8_t kI2cSda = 18;
constexpr uint8_t kI2cScl = 19;
constexpr uint8_t kI2cMux = 0x70;
constexpr uint8_t kAdxl345 = 0x53;
constexpr uint32_t kI2cClockHz = 400000;

constexpr uint8_t kStatusLed = 13;  // on-board LED

// PWM: 12-bit at 8789 Hz, the highest frequency FTM0 gives 12 bits at F_BUS
// 36 MHz (PJRC's table); inaudible enough for the LED driver, and far faster
// than an SMA wire's thermal time constant.
constexpr uint8_t kPwmBits = 12;
constexpr float kPwmFrequencyHz = 8789.062f;
// analogWrite at 12 bits: 0 = low, 4096 (and above) = a steady high, values
// in between PWM at value/4096, so 4095 is not on but 4095/4096 PWM.
constexpr uint16_t kPwmSteadyOn = 1U << kPwmBits;
// An SMA wire that is "on" is driven steadily; the series current is set by
// the supply and wire length (docs/firmware.md).
constexpr uint16_t kSmaOnDuty = kPwmSteadyOn;

}  // namespace pins
