// Native stand-in of the Teensy 3 core's EEPROM emulation (FlexRAM backed by
// FlexNVM) as firmware/src calls it, written for this project: 2 KB, erased
// as 0xFF; a write only touches the aligned 32/16/8-bit pieces whose value
// changes, and each such piece keeps the controller busy (EEERDY low) for
// its write time, which eeprom_write_* wait out (the core waits with no
// timeout). eeprom_is_ready() reads EEERDY.
#pragma once
#include <stdint.h>

extern "C" {
uint8_t eeprom_read_byte(const uint8_t* addr);
void eeprom_read_block(void* buf, const void* addr, uint32_t len);
void eeprom_write_byte(uint8_t* addr, uint8_t value);
void eeprom_write_word(uint16_t* addr, uint16_t value);
void eeprom_write_block(const void* buf, void* addr, uint32_t len);
int eeprom_is_ready(void);
}
