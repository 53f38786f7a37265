// Native stand-in of the Teensy's Wire (I2C0 master) as firmware/src calls
// it, written for this project: the bus carries a TCA9548A multiplexer
// (0x70) and one ADXL345 (0x53) per channel, behind which the simulator's
// Tentacle models answer (teensy_standin/bench.h). Each byte takes its
// 400 kHz bus time; a device that is absent NACKs (endTransmission 2,
// requestFrom 0), as WireKinetis reports it.
#pragma once
#include <stddef.h>
#include <stdint.h>

class TwoWire {
 public:
  void begin();
  void setClock(uint32_t hz);
  void beginTransmission(uint8_t address);
  size_t write(uint8_t data);
  uint8_t endTransmission(uint8_t sendStop = 1);
  uint8_t requestFrom(uint8_t address, uint8_t quantity, uint8_t sendStop = 1);
  int available();
  int read();

 private:
  uint8_t address_ = 0U;
  uint8_t tx_[8] = {};
  uint8_t tx_len_ = 0U;
  uint8_t rx_[8] = {};
  uint8_t rx_len_ = 0U;
  uint8_t rx_pos_ = 0U;
  uint32_t clock_hz_ = 100000U;
};

extern TwoWire Wire;
