// The hardware interface of one cluster board. Everything above it (nodes,
// synchronisation groups, safety limits, engines) is portable; the Teensy
// implements it on Arduino/FlexCAN, the simulator on the physical models.
#pragma once
#include <cstdint>

namespace board {

constexpr uint8_t kTentacles = 3U;
constexpr uint8_t kWiresPerTentacle = 2U;  // 0 = left, 1 = right

struct AccelCounts {
  int16_t x = 0;
  int16_t y = 0;
  int16_t z = 0;
};

class Hal {
 public:
  virtual uint64_t now_us() = 0;                  // monotonic board time
  virtual uint16_t read_ambient_light() = 0;      // 12-bit ADC, Protocell light sensor
  virtual uint16_t read_ir() = 0;                 // 12-bit ADC, the cluster's IR proximity sensor
  virtual void set_led_duty(float duty_pct) = 0;  // 0..100, after safety limits
  // One SMA wire on or off, after safety limits (the drive is a fixed PWM duty).
  virtual void set_sma(uint8_t tentacle, uint8_t wire, bool on) = 0;
  // One accelerometer sample; false when the sensor did not answer.
  virtual bool read_accel(uint8_t tentacle, AccelCounts* out) = 0;

 protected:
  ~Hal() = default;
};

}  // namespace board
