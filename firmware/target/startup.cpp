// Cortex-M4 reset path and vector table for the emulated board (QEMU
// mps2-an386) and for the MK20DX256 size check. newlib ships neither, so the
// image brings its own: copy .data from flash, zero .bss, paint the stack so
// its high-water mark can be measured, run the static constructors, call
// main() and hand its status to the host through semihosting.
#include <cstdint>

#include "semihost.h"
#include "stack_paint.h"

extern "C" {
// Linker-script symbols (see mps2_an386.ld / mk20dx256.ld).
// Declared as arrays: each marks the start of a region, indexed from there.
extern uint32_t __data_load__[], __data_start__[], __data_end__[];
extern uint32_t __bss_start__[], __bss_end__[];
extern uint32_t __stack_bottom__[], __stack_top__[];
extern void (*__init_array_start[])();
extern void (*__init_array_end[])();

int main();
void Reset_Handler();
void Fault_Handler();
void Default_Handler();
}

namespace {
uint32_t* stack_bottom() { return __stack_bottom__; }

// Linker symbols are distinct objects to the compiler, so regions are
// walked by a word count computed from their addresses, never by comparing
// pointers to different objects.
uint32_t words_between(const void* begin, const void* end) {
  return static_cast<uint32_t>((reinterpret_cast<uintptr_t>(end) - reinterpret_cast<uintptr_t>(begin)) / 4U);
}
}  // namespace

namespace stack_paint {

uint32_t high_water_bytes() {
  const uint32_t* p = stack_bottom();
  const uint32_t n = words_between(__stack_bottom__, __stack_top__);
  uint32_t untouched = 0;
  while (untouched < n && p[untouched] == kPattern) ++untouched;
  return (n - untouched) * 4U;
}

uint32_t size_bytes() { return words_between(__stack_bottom__, __stack_top__) * 4U; }

}  // namespace stack_paint

extern "C" void Reset_Handler() {
  for (uint32_t i = 0, n = words_between(__data_start__, __data_end__); i < n; ++i)
    __data_start__[i] = __data_load__[i];
  for (uint32_t i = 0, n = words_between(__bss_start__, __bss_end__); i < n; ++i) __bss_start__[i] = 0U;
  // Paint from the bottom of the stack up to a little below the live frame
  // (this function's own few words stay untouched).
  uint32_t sp;
  asm volatile("mov %0, sp" : "=r"(sp));
  uint32_t* stack = stack_bottom();
  const uint32_t paint = words_between(stack, reinterpret_cast<const void*>(sp - 64U));
  for (uint32_t i = 0; i < paint; ++i) stack[i] = stack_paint::kPattern;
  const uint32_t ctors = static_cast<uint32_t>(
      (reinterpret_cast<uintptr_t>(__init_array_end) - reinterpret_cast<uintptr_t>(__init_array_start)) /
      sizeof(__init_array_start[0]));
  for (uint32_t i = 0; i < ctors; ++i) __init_array_start[i]();
  semihost::exit(main());
}

extern "C" void Fault_Handler() {
  semihost::write("FAULT: hard fault / bus fault / usage fault\n");
  semihost::exit(3);
}

extern "C" void Default_Handler() {
  semihost::write("FAULT: unexpected interrupt\n");
  semihost::exit(4);
}

// The 16 system vectors; neither target uses peripheral interrupts here.
__attribute__((section(".vectors"), used)) void (*const vector_table[16])() = {
    reinterpret_cast<void (*)()>(__stack_top__),
    Reset_Handler,
    Default_Handler,  // NMI
    Fault_Handler,    // HardFault
    Fault_Handler,    // MemManage
    Fault_Handler,    // BusFault
    Fault_Handler,    // UsageFault
    nullptr,
    nullptr,
    nullptr,
    nullptr,
    Default_Handler,  // SVCall
    Default_Handler,  // DebugMon
    nullptr,
    Default_Handler,  // PendSV
    Default_Handler,  // SysTick
};
