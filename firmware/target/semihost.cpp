#include "semihost.h"

namespace semihost {
namespace {

constexpr uint32_t kSysWrite0 = 0x04U;
constexpr uint32_t kSysExit = 0x18U;
constexpr uint32_t kApplicationExit = 0x20026U;  // ADP_Stopped_ApplicationExit
constexpr uint32_t kRunTimeErrorUnknown = 0x20023U;

uint32_t call(uint32_t op, const void* arg) {
  register uint32_t r0 asm("r0") = op;
  register const void* r1 asm("r1") = arg;
  asm volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
  return r0;
}

}  // namespace

void write(const char* text) { (void)call(kSysWrite0, text); }

void write_u32(uint32_t value) {
  char buf[11];
  int i = 10;
  buf[i] = '\0';
  do {
    buf[--i] = static_cast<char>('0' + value % 10U);
    value /= 10U;
  } while (value != 0U && i > 0);
  write(&buf[i]);
}

void write_hex(uint32_t value) {
  char buf[11] = {'0', 'x'};
  for (int i = 0; i < 8; ++i) {
    const uint32_t nib = (value >> (28 - 4 * i)) & 0xFU;
    buf[2 + i] = static_cast<char>(nib < 10U ? '0' + nib : 'a' + nib - 10U);
  }
  buf[10] = '\0';
  write(buf);
}

void line(const char* key, uint32_t value) {
  write(key);
  write("=");
  write_u32(value);
  write("\n");
}

void line(const char* key, uint32_t value, const char* unit) {
  write(key);
  write("=");
  write_u32(value);
  write(" ");
  write(unit);
  write("\n");
}

void exit(int status) {
  // On AArch32 SYS_EXIT takes the reason code itself; QEMU maps
  // ApplicationExit to exit status 0 and anything else to 1.
  const uint32_t reason = status == 0 ? kApplicationExit : kRunTimeErrorUnknown;
  for (;;) (void)call(kSysExit, reinterpret_cast<const void*>(reason));
}

}  // namespace semihost
