// Minimal ARM semihosting (the debugger/QEMU services behind `bkpt 0xAB`):
// write a string to the host console and exit with a status. Used instead of
// newlib's stdio because printf's buffering pulls malloc into the image, and
// the image must link no heap at all.
#pragma once
#include <cstdint>

namespace semihost {

void write(const char* text);                                  // NUL-terminated, to the host's stdout
void write_u32(uint32_t value);                                // decimal
void write_hex(uint32_t value);                                // 0x + 8 hex digits
void line(const char* key, uint32_t value);                    // "key=value\n"
void line(const char* key, uint32_t value, const char* unit);  // "key=value unit\n"
[[noreturn]] void exit(int status);                            // QEMU exits 0 for status 0, else 1

}  // namespace semihost
