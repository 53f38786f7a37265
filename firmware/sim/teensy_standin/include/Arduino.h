// Native stand-in of the part of the Teensy 3.1 core (Arduino API, MK20
// registers) that firmware/src calls, written for this project so the entry
// point runs in the tests. It behaves as the core does where the firmware
// depends on it (docs/firmware.md, "The entry point, natively"):
// - time is virtual: every call costs the time it takes on the board, and
//   interrupts (the FlexCAN receive interrupt) run when that time passes;
// - analogWrite at 12 bits: 0 = pin low, >= 4096 = pin high (steady), in
//   between a PWM duty of value / 4096;
// - the Kinetis watchdog resets the board when not refreshed within its
//   timeout; a write of SYSRESETREQ to SCB_AIRCR resets it at once; the
//   default fault handler spins (as the core's fault_isr) until the watchdog
//   fires. A reset loses all RAM but the .noinit section: the board's next
//   life starts from its static initialisers (teensy_standin/bench.h).
// Not here: anything the firmware does not call.
#pragma once
#include <stddef.h>
#include <stdint.h>

#ifndef F_CPU
#define F_CPU 72000000
#endif
#ifndef F_BUS
#define F_BUS 36000000
#endif

// Variables the board keeps across a warm reset (watchdog, fault handler):
// the Teensy's linker script keeps .noinit* out of the start-up zeroing;
// here the bench saves and restores this section between lives.
#define CBLA_NOINIT __attribute__((section("cbla_noinit"), used))

namespace teensy_standin {

// A 32-bit register the firmware reads or writes; the stand-in sees the
// accesses (on_write) so a write can have the hardware's effect.
class Reg32 {
 public:
  using WriteHook = void (*)(Reg32* reg, uint32_t value);
  constexpr explicit Reg32(WriteHook hook = nullptr) : hook_(hook) {}
  operator uint32_t() const { return value_; }  // NOLINT(google-explicit-constructor): a register reads as its value
  Reg32& operator=(uint32_t v) {
    if (hook_ != nullptr)
      hook_(this, v);
    else
      value_ = v;
    return *this;
  }
  Reg32& operator|=(uint32_t v) { return *this = value_ | v; }
  Reg32& operator&=(uint32_t v) { return *this = value_ & v; }
  uint32_t value_ = 0U;  // the hardware side sets this directly

 private:
  WriteHook hook_;
};

struct CoreRegs {
  Reg32 wdog_stctrlh;
  Reg32 wdog_tovalh;
  Reg32 wdog_tovall;
  Reg32 wdog_presc;
  Reg32 wdog_refresh;
  Reg32 rcm_srs0;
  Reg32 rcm_srs1;
  Reg32 arm_demcr;
  Reg32 arm_dwt_ctrl;
  Reg32 arm_dwt_cyccnt;
  Reg32 scb_aircr;
};
CoreRegs& core_regs();
// Reads that depend on the time (the cycle counter).
uint32_t cycle_count();

}  // namespace teensy_standin

#define WDOG_STCTRLH (teensy_standin::core_regs().wdog_stctrlh)
#define WDOG_TOVALH (teensy_standin::core_regs().wdog_tovalh)
#define WDOG_TOVALL (teensy_standin::core_regs().wdog_tovall)
#define WDOG_PRESC (teensy_standin::core_regs().wdog_presc)
#define WDOG_REFRESH (teensy_standin::core_regs().wdog_refresh)
#define WDOG_STCTRLH_WDOGEN ((uint16_t)0x0001)
#define WDOG_STCTRLH_ALLOWUPDATE ((uint16_t)0x0010)
#define WDOG_STCTRLH_STOPEN ((uint16_t)0x0040)
#define WDOG_STCTRLH_WAITEN ((uint16_t)0x0080)
#define RCM_SRS0 (teensy_standin::core_regs().rcm_srs0)
#define RCM_SRS1 (teensy_standin::core_regs().rcm_srs1)
#define RCM_SRS0_WDOG ((uint8_t)0x20)
#define RCM_SRS0_POR ((uint8_t)0x80)
#define RCM_SRS1_SW ((uint8_t)0x04)
#define RCM_SRS1_LOCKUP ((uint8_t)0x02)
#define ARM_DEMCR (teensy_standin::core_regs().arm_demcr)
#define ARM_DEMCR_TRCENA (1U << 24)
#define ARM_DWT_CTRL (teensy_standin::core_regs().arm_dwt_ctrl)
#define ARM_DWT_CTRL_CYCCNTENA (1U << 0)
#define ARM_DWT_CYCCNT (teensy_standin::cycle_count())
#define SCB_AIRCR (teensy_standin::core_regs().scb_aircr)

// Interrupt vectors in RAM, as the core keeps them (kinetis.h).
#define IRQ_CAN_MESSAGE 29
#define NVIC_NUM_INTERRUPTS 95
extern void (*_VectorsRam[NVIC_NUM_INTERRUPTS + 16])(void);

#define HIGH 1
#define LOW 0
#define INPUT 0
#define OUTPUT 1

void pinMode(uint8_t pin, uint8_t mode);
void digitalWrite(uint8_t pin, uint8_t value);
inline void digitalWriteFast(uint8_t pin, uint8_t value) { digitalWrite(pin, value); }
uint8_t digitalRead(uint8_t pin);

int analogRead(uint8_t pin);
void analogReadResolution(unsigned int bits);
void analogReadAveraging(unsigned int num);
void analogWriteResolution(uint32_t bits);
void analogWriteFrequency(uint8_t pin, float frequency);
void analogWrite(uint8_t pin, int value);

uint32_t millis(void);
uint32_t micros(void);
void delay(uint32_t ms);
void delayMicroseconds(uint32_t us);

void noInterrupts(void);
void interrupts(void);
#define __disable_irq() noInterrupts()
#define __enable_irq() interrupts()

// Arduino's setup()/loop(), defined by the sketch (firmware/src/main.cpp).
void setup(void);
void loop(void);

// The fault handlers and the start-up hook the core lets a sketch override
// (weak in the core: fault_isr spins, polling USB, until the watchdog fires).
extern "C" {
void hard_fault_isr(void);
void memmanage_fault_isr(void);
void bus_fault_isr(void);
void usage_fault_isr(void);
void startup_early_hook(void);
}
