#include "teensy_hal.h"

#include <Arduino.h>
#include <Wire.h>

#include "pins.h"

namespace {

// ADXL345 registers (datasheet rev. G, table 19).
constexpr uint8_t kRegDevId = 0x00;
constexpr uint8_t kDevId = 0xE5;
constexpr uint8_t kRegBwRate = 0x2C;
constexpr uint8_t kRegPowerCtl = 0x2D;
constexpr uint8_t kRegDataFormat = 0x31;
constexpr uint8_t kRegDataX0 = 0x32;
// 6.25 Hz output rate, 3.125 Hz bandwidth: below the 5 Hz Nyquist limit of
// the board's 10 Hz sampling, so frond vibration (5-50 Hz) does not alias
// into the Tentacle's means (at 100 Hz / 50 Hz bandwidth it did).
constexpr uint8_t kBwRate6Hz25 = 0x06;
constexpr uint8_t kMeasure = 0x08;
constexpr uint8_t kFullRes2g = 0x08;  // FULL_RES, ±2 g: 256 LSB/g, so ±512 counts
// A faulted accelerometer is retried this often: each failed attempt can
// cost the Wire library's few-millisecond timeouts, so not on every sample.
constexpr uint32_t kRetryMs = 2000U;

uint16_t clamp12(int v) { return static_cast<uint16_t>(v < 0 ? 0 : (v > 4095 ? 4095 : v)); }

}  // namespace

uint8_t TeensyHal::begin() {
  pinMode(pins::kStatusLed, OUTPUT);
  analogReadResolution(12);
  analogReadAveraging(4);  // hardware averaging: less noise in S, still ~10 µs a read
  analogWriteResolution(pins::kPwmBits);
  analogWriteFrequency(pins::kLedPwm, pins::kPwmFrequencyHz);  // sets all of FTM0
  analogWrite(pins::kLedPwm, 0);
  for (uint8_t k = 0; k < board::kTentacles; ++k) {
    for (uint8_t w = 0; w < board::kWiresPerTentacle; ++w) {
      pinMode(pins::kSma[k][w], OUTPUT);
      analogWrite(pins::kSma[k][w], 0);
    }
  }
  Wire.begin();
  Wire.setClock(pins::kI2cClockHz);
  uint8_t found = 0;
  for (uint8_t k = 0; k < board::kTentacles; ++k) {
    const bool ok = adxl_init(k);
    set_fault(k, !ok);
    if (ok) ++found;
  }
  return found;
}

uint64_t TeensyHal::now_us() {
  const uint32_t m = micros();
  if (m < last_micros_) high_us_ += (1ULL << 32);
  last_micros_ = m;
  return high_us_ | m;
}

// The ADC's sample capacitor still holds the last channel's voltage after a
// switch: the first conversion on a new channel is thrown away so a
// high-impedance source (the CdS divider, ~10-100 kΩ) has settled. The light
// read-out relies on the CdS cell's slow response (~20 ms rise, ~30 ms
// decay) to average the LED's 8.8 kHz PWM (docs/firmware.md, "Light
// read-out"), so one conversion at any PWM phase is the mean light.
uint16_t TeensyHal::read_ambient_light() {
  (void)analogRead(pins::kAmbientLight);
  return clamp12(analogRead(pins::kAmbientLight));
}

uint16_t TeensyHal::read_ir() {
  (void)analogRead(pins::kIr);
  return clamp12(analogRead(pins::kIr));
}

void TeensyHal::set_led_duty(float duty_pct) {
  // The board already clamped to its LED cap; clamp again against NaN/range
  // because a wrong PWM value here is a hardware-visible fault.
  float d = duty_pct;
  if (!(d >= 0.0f)) d = 0.0f;
  if (d > 100.0f) d = 100.0f;
  analogWrite(pins::kLedPwm, static_cast<int>(d * (static_cast<float>(pins::kPwmSteadyOn) / 100.0f) + 0.5f));
}

void TeensyHal::set_sma(uint8_t tentacle, uint8_t wire, bool on) {
  if (tentacle >= board::kTentacles || wire >= board::kWiresPerTentacle) return;
  const bool drive = on && !sensor_fault(tentacle);
  sma_on_[tentacle][wire] = drive;
  analogWrite(pins::kSma[tentacle][wire], drive ? pins::kSmaOnDuty : 0);
}

void TeensyHal::park_all() {
  analogWrite(pins::kLedPwm, 0);
  for (uint8_t k = 0; k < board::kTentacles; ++k) {
    for (uint8_t w = 0; w < board::kWiresPerTentacle; ++w) {
      sma_on_[k][w] = false;
      analogWrite(pins::kSma[k][w], 0);
    }
  }
}

bool TeensyHal::read_accel(uint8_t tentacle, board::AccelCounts* out) {
  if (tentacle >= board::kTentacles || out == nullptr) return false;
  if (sensor_fault(tentacle)) {
    // Retry now and then; re-initialise because a brown-out resets the part.
    if (static_cast<int32_t>(millis() - retry_at_ms_[tentacle]) < 0) return false;
    retry_at_ms_[tentacle] = millis() + kRetryMs;
    if (!adxl_init(tentacle)) return false;
    set_fault(tentacle, false);
  }
  uint8_t raw[6] = {};
  if (!mux_select(tentacle) || !read_regs(kRegDataX0, raw, sizeof(raw))) {
    set_fault(tentacle, true);
    retry_at_ms_[tentacle] = millis() + kRetryMs;
    return false;
  }
  // Little-endian, right-justified two's complement in full-resolution mode.
  out->x = static_cast<int16_t>(static_cast<uint16_t>(raw[0] | (raw[1] << 8)));
  out->y = static_cast<int16_t>(static_cast<uint16_t>(raw[2] | (raw[3] << 8)));
  out->z = static_cast<int16_t>(static_cast<uint16_t>(raw[4] | (raw[5] << 8)));
  return true;
}

bool TeensyHal::sensor_fault(uint8_t tentacle) const {
  return tentacle < board::kTentacles && (fault_mask_ & (1U << tentacle)) != 0U;
}

uint8_t TeensyHal::take_fault_changes() {
  const uint8_t c = fault_changes_;
  fault_changes_ = 0U;
  return c;
}

void TeensyHal::set_fault(uint8_t tentacle, bool fault) {
  if (tentacle >= board::kTentacles) return;
  const uint8_t bit = static_cast<uint8_t>(1U << tentacle);
  const bool was = (fault_mask_ & bit) != 0U;
  if (was == fault) return;
  fault_mask_ = static_cast<uint8_t>(fault ? (fault_mask_ | bit) : (fault_mask_ & ~bit));
  fault_changes_ = static_cast<uint8_t>(fault_changes_ | bit);
  if (fault) {  // park this node: its wires off until the sensor is back
    for (uint8_t w = 0; w < board::kWiresPerTentacle; ++w) {
      sma_on_[tentacle][w] = false;
      analogWrite(pins::kSma[tentacle][w], 0);
    }
  }
}

bool TeensyHal::adxl_init(uint8_t tentacle) {
  uint8_t id = 0;
  return mux_select(tentacle) && read_regs(kRegDevId, &id, 1) && id == kDevId && write_reg(kRegBwRate, kBwRate6Hz25) &&
         write_reg(kRegDataFormat, kFullRes2g) && write_reg(kRegPowerCtl, kMeasure);
}

bool TeensyHal::mux_select(uint8_t channel) {
  Wire.beginTransmission(pins::kI2cMux);
  Wire.write(static_cast<uint8_t>(1U << channel));
  if (Wire.endTransmission() != 0) {  // 2/3 = NACK, 4 = bus timeout (WireKinetis)
    ++i2c_errors_;
    return false;
  }
  return true;
}

bool TeensyHal::write_reg(uint8_t reg, uint8_t value) {
  Wire.beginTransmission(pins::kAdxl345);
  Wire.write(reg);
  Wire.write(value);
  if (Wire.endTransmission() != 0) {
    ++i2c_errors_;
    return false;
  }
  return true;
}

bool TeensyHal::read_regs(uint8_t reg, uint8_t* buf, uint8_t n) {
  Wire.beginTransmission(pins::kAdxl345);
  Wire.write(reg);
  if (Wire.endTransmission(false) != 0) {  // repeated start
    ++i2c_errors_;
    return false;
  }
  // requestFrom returns the bytes received; 0 after its internal timeout.
  if (Wire.requestFrom(pins::kAdxl345, n) != n) {
    ++i2c_errors_;
    while (Wire.available() > 0) (void)Wire.read();
    return false;
  }
  for (uint8_t i = 0; i < n; ++i) {
    const int b = Wire.read();
    if (b < 0) {
      ++i2c_errors_;
      return false;
    }
    buf[i] = static_cast<uint8_t>(b);
  }
  return true;
}
