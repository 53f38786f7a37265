/* QEMU mps2-an386 (Cortex-M4): code in SSRAM1 at 0x0, data in SSRAM2 at
   0x20000000. The emulated board is not size-bound (that is mk20dx256.ld's
   job); RAM is given 256 KB so the measurement buffers fit beside the board. */
MEMORY
{
  FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 256K
}
STACK_SIZE = 16K;
INCLUDE sections.ld
