/* The real Teensy 3.1 (NXP MK20DX256VLH7) limits, so that a board
   application that would not fit fails to link here rather than on a user's
   desk: 256 KB flash at 0x0, 64 KB RAM at 0x1FFF8000..0x20008000 (SRAM_L +
   SRAM_U, used as one block as the Teensy core's own script does).

   The Teensy core with FlexCAN_T4 (RX_SIZE_256, TX_SIZE_16) takes about
   12 KB flash and 14 KB RAM by itself, so those are reserved, rounded up,
   and the stack gets 8 KB: what is left for the portable part is 40 KB of
   RAM, its budget (docs/firmware.md, "Memory budget"). */
MEMORY
{
  FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 256K - 16K
  RAM   (rwx) : ORIGIN = 0x1FFF8000, LENGTH = 64K - 16K
}
STACK_SIZE = 8K;
FLASH_CONFIG = 1;
INCLUDE sections.ld
