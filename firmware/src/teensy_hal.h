// board::Hal on the Teensy 3.1: 12-bit ADC, FTM PWM for the LED and the SMA
// MOSFETs, ADXL345 accelerometers over I2C (behind a TCA9548A). The SMA
// requests arriving here have already passed the board application's safety
// layer (board::SmaGuard); this layer can only make them safer: a tentacle
// whose accelerometer stops answering is parked (wires off) until it
// answers again.
#pragma once
#include <stdint.h>

#include "board/hal.h"

class TeensyHal final : public board::Hal {
 public:
  // Pins, ADC, PWM and I2C; probes the accelerometers. Returns the number
  // of accelerometers found (a missing one is a sensor fault, not a halt).
  uint8_t begin();

  uint64_t now_us() override;
  uint16_t read_ambient_light() override;
  uint16_t read_ir() override;
  void set_led_duty(float duty_pct) override;
  void set_sma(uint8_t tentacle, uint8_t wire, bool on) override;
  bool read_accel(uint8_t tentacle, board::AccelCounts* out) override;

  // Forces every actuator off (fault, watchdog about to fire, bus command).
  void park_all();

  bool sensor_fault(uint8_t tentacle) const;
  bool any_sensor_fault() const { return fault_mask_ != 0U; }
  // Tentacles whose fault state changed since the last call (bit k =
  // tentacle k); the caller reports them on the bus.
  uint8_t take_fault_changes();
  uint32_t i2c_errors() const { return i2c_errors_; }

 private:
  bool adxl_init(uint8_t tentacle);
  bool mux_select(uint8_t channel);
  bool write_reg(uint8_t reg, uint8_t value);
  bool read_regs(uint8_t reg, uint8_t* buf, uint8_t n);
  void set_fault(uint8_t tentacle, bool fault);

  uint32_t last_micros_ = 0U;
  uint64_t high_us_ = 0U;  // extends micros() past its 71-minute wrap
  uint8_t fault_mask_ = 0U;
  uint8_t fault_changes_ = 0U;
  uint32_t retry_at_ms_[board::kTentacles] = {};
  uint32_t i2c_errors_ = 0U;
  bool sma_on_[board::kTentacles][board::kWiresPerTentacle] = {};
};
