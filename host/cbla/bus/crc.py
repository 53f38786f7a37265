"""CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor).

Same as bus/crc16.h: a multi-frame transfer carries it big-endian after the
payload, and the CRC over payload + CRC is 0 for an intact transfer.
"""

from __future__ import annotations

from .wire_tables import CRC_INITIAL


def _table() -> list[int]:
    out = []
    for i in range(256):
        c = i << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x1021) if c & 0x8000 else (c << 1)
        out.append(c & 0xFFFF)
    return out


_TABLE = _table()


def crc16(data: bytes, crc: int = CRC_INITIAL) -> int:
    for b in data:
        crc = ((crc << 8) & 0xFFFF) ^ _TABLE[((crc >> 8) ^ b) & 0xFF]
    return crc
