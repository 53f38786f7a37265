"""Bus load from what the host hears: the exact length on the wire of each
classic CAN 2.0B extended data frame, stuff bits included (the simulator's
SimBus charges frames the same way, firmware/sim/simbus/can_bits.h).

Layout: SOF 1, base id 11, SRR 1, IDE 1, id extension 18, RTR 1, r1 r0 2,
DLC 4, data 8·n, CRC-15; stuffing (one complementary bit after five equal
bits) from SOF to the end of the CRC; then a fixed tail of CRC delimiter,
ACK slot, ACK delimiter and EOF (10 bits) and the 3-bit intermission.
"""

from __future__ import annotations

import re

HEADER_BITS = 39
CRC_BITS = 15
FIXED_TAIL_BITS = 10
INTERMISSION_BITS = 3
_CRC15_POLY = 0x4599
_RUNS = re.compile(r"0+|1+")


def _crc15_table() -> list[int]:
    table = []
    for byte in range(256):
        crc = byte << 7
        for _ in range(8):
            crc = ((crc << 1) ^ _CRC15_POLY) if crc & 0x4000 else (crc << 1)
            crc &= 0x7FFF
        table.append(crc)
    return table


_TABLE = _crc15_table()


def crc15(value: int, nbits: int) -> int:
    """CAN CRC-15 (init 0) over the `nbits` low bits of `value`, most
    significant first: the odd leading bits one by one, then whole bytes."""
    crc = 0
    lead = nbits % 8
    for i in range(lead - 1, -1, -1) if lead else ():
        bit = (value >> (nbits - lead + i)) & 1
        top = (crc >> 14) & 1
        crc = (crc << 1) & 0x7FFF
        if bit != top:
            crc ^= _CRC15_POLY
    for shift in range(nbits - lead - 8, -1, -8):
        byte = (value >> shift) & 0xFF
        crc = ((crc << 8) & 0x7FFF) ^ _TABLE[((crc >> 7) ^ byte) & 0xFF]
    return crc


def stuff_bits(bits: str) -> int:
    """Stuff bits a transmitter inserts into `bits` ('0'/'1', SOF first): after
    five equal bits one complementary bit, which itself starts the next run."""
    stuffed = 0
    carry = 0  # 1 when the previous run ended with a stuff bit of this run's value
    for run in _RUNS.finditer(bits):
        count = run.end() - run.start() + carry
        n = count // 5
        stuffed += n
        carry = 1 if n and count % 5 == 0 else 0
    return stuffed


def frame_bits(arbitration_id: int, data: bytes) -> int:
    """Bits one extended data frame occupies on the bus, intermission included;
    0 for a frame that cannot exist (id over 29 bits, more than 8 bytes)."""
    n = len(data)
    if not 0 <= arbitration_id <= 0x1FFFFFFF or n > 8:
        return 0
    # SOF(0) base(11) SRR(1) IDE(1) ext(18) RTR(0) r1 r0(00) DLC(4)
    header = ((arbitration_id >> 18) << 27) | (0b11 << 25) | ((arbitration_id & 0x3FFFF) << 7) | n
    value = (header << (8 * n)) | int.from_bytes(data, "big")
    nbits = HEADER_BITS + 8 * n
    value = (value << CRC_BITS) | crc15(value, nbits)
    nbits += CRC_BITS
    return nbits + stuff_bits(format(value, f"0{nbits}b")) + FIXED_TAIL_BITS + INTERMISSION_BITS
