/* Section layout shared by both targets' scripts (they define MEMORY and
   STACK_SIZE). Symbols used by startup.cpp: __data_load__/__data_start__/
   __data_end__, __bss_start__/__bss_end__, __stack_bottom__/__stack_top__,
   __init_array_start/__init_array_end. */
ENTRY(Reset_Handler)

SECTIONS
{
  .text :
  {
    KEEP(*(.vectors))
    /* Kinetis reads its flash configuration field (security, protection)
       from 0x400..0x40F; keep the space free as the Teensy core does. */
    . = DEFINED(FLASH_CONFIG) ? 0x410 : .;
    *(.text .text.*)
    *(.rodata .rodata.*)
    . = ALIGN(4);
  } > FLASH

  .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > FLASH

  .init_array :
  {
    . = ALIGN(4);
    __init_array_start = .;
    KEEP(*(SORT(.init_array.*)))
    KEEP(*(.init_array))
    __init_array_end = .;
  } > FLASH

  .data : ALIGN(4)
  {
    __data_start__ = .;
    *(.data .data.*)
    . = ALIGN(4);
    __data_end__ = .;
  } > RAM AT > FLASH
  __data_load__ = LOADADDR(.data);

  .bss (NOLOAD) : ALIGN(4)
  {
    __bss_start__ = .;
    *(.bss .bss.*)
    *(COMMON)
    . = ALIGN(4);
    __bss_end__ = .;
  } > RAM

  /* Measurement-only buffers of the QEMU image (step timings); kept out of
     .bss so ram_static_bytes counts only the board itself. */
  .bench (NOLOAD) : ALIGN(4) { *(.bench .bench.*) } > RAM

  .stack (NOLOAD) : ALIGN(8)
  {
    __stack_bottom__ = .;
    . += STACK_SIZE;
    __stack_top__ = .;
  } > RAM

}
