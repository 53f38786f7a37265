"""The raw frames `cbla web` keeps for its log download, in a fixed ring of
flat arrays: 29 bytes a frame (host time and frame timestamp as doubles, the
identifier with the extended flag in bit 31, the length and 8 data bytes),
allocated once at start, instead of a Python tuple of objects per frame
(about 230 bytes, more with the allocator's overhead). tools/bench_web_memory.py
measures what a held frame costs in the whole LiveView.

Not thread-safe by itself: LiveView calls it under its lock.
"""

from __future__ import annotations

from array import array
from collections.abc import Iterator

import can

EXTENDED = 0x8000_0000
DATA_BYTES = 8  # classic CAN: the project's bus carries no CAN FD frames
BYTES_PER_FRAME = 8 + 8 + 4 + 1 + DATA_BYTES


class FrameRing:
    def __init__(self, capacity: int):
        if capacity < 1:
            raise ValueError("capacity must be >= 1")
        self.capacity = capacity
        self.t = array("d", bytes(8 * capacity))  # host seconds since the view started
        self.ts = array("d", bytes(8 * capacity))  # the frame's own timestamp
        self.ident = array("I", bytes(4 * capacity))
        self.length = bytearray(capacity)
        self.data = bytearray(DATA_BYTES * capacity)
        self.count = 0  # frames held, <= capacity
        self.next = 0  # slot the next frame goes to
        self.dropped = 0  # frames that fell out (the oldest first)

    def __len__(self) -> int:
        return self.count

    def append(self, t: float, timestamp: float, arbitration_id: int, extended: bool, data: bytes | bytearray) -> None:
        i = self.next
        if self.count == self.capacity:
            self.dropped += 1
        else:
            self.count += 1
        n = min(len(data), DATA_BYTES)
        self.t[i] = t
        self.ts[i] = timestamp
        self.ident[i] = (arbitration_id & 0x1FFF_FFFF) | (EXTENDED if extended else 0)
        self.length[i] = n
        self.data[i * DATA_BYTES : i * DATA_BYTES + n] = data[:n]
        self.next = (i + 1) % self.capacity

    def oldest_t(self) -> float | None:
        if self.count == 0:
            return None
        return self.t[(self.next - self.count) % self.capacity]

    def _first_at_or_after(self, t_from: float) -> int:
        """Index (0 = oldest held) of the first frame heard at or after t_from
        (host times only grow, so a binary search)."""
        lo, hi = 0, self.count
        base = self.next - self.count
        while lo < hi:
            mid = (lo + hi) // 2
            if self.t[(base + mid) % self.capacity] < t_from:
                lo = mid + 1
            else:
                hi = mid
        return lo

    def copy_since(self, t_from: float) -> FrameRing:
        """The frames heard at or after t_from, copied (29 bytes a frame, by
        array slices: milliseconds for the whole ring, so the caller's lock is
        held briefly) to be written out after the lock is released."""
        first = self._first_at_or_after(t_from)
        n = self.count - first
        start = (self.next - self.count + first) % self.capacity
        runs = [(start, min(start + n, self.capacity))]  # at most two contiguous runs of slots
        if start + n > self.capacity:
            runs.append((0, start + n - self.capacity))
        out = FrameRing.__new__(FrameRing)
        out.capacity = max(n, 1)
        out.t, out.ts, out.ident = array("d"), array("d"), array("I")
        out.length, out.data = bytearray(), bytearray()
        for lo, hi in runs:
            out.t += self.t[lo:hi]
            out.ts += self.ts[lo:hi]
            out.ident += self.ident[lo:hi]
            out.length += self.length[lo:hi]
            out.data += self.data[lo * DATA_BYTES : hi * DATA_BYTES]
        if n == 0:  # one empty slot, as the constructor makes
            out.t.append(0.0)
            out.ts.append(0.0)
            out.ident.append(0)
            out.length.append(0)
            out.data += bytes(DATA_BYTES)
        out.count = n
        out.next = n % out.capacity
        out.dropped = 0
        return out

    def frames(self) -> Iterator[tuple[float, float, int, bool, bytes]]:
        """(host t, timestamp, id, extended, data), oldest first."""
        base = self.next - self.count
        for k in range(self.count):
            i = (base + k) % self.capacity
            ident = self.ident[i]
            n = self.length[i]
            yield (
                self.t[i],
                self.ts[i],
                ident & 0x1FFF_FFFF,
                bool(ident & EXTENDED),
                bytes(self.data[i * DATA_BYTES : i * DATA_BYTES + n]),
            )

    def messages(self) -> list[can.Message]:
        return [
            can.Message(timestamp=ts, arbitration_id=i, is_extended_id=ext, data=data)
            for _t, ts, i, ext, data in self.frames()
        ]

    def log_chunks(self, channel: str = "can0", frames_per_chunk: int = 5000) -> Iterator[str]:
        """The frames as python-can's CanutilsLogWriter writes them (candump -L
        `.log`, timestamps never going backwards), a few thousand lines a chunk."""
        last: float | None = None
        lines: list[str] = []
        for _t, ts, ident, ext, data in self.frames():
            if last is None or ts >= last:
                last = ts
            name = f"{ident:08X}" if ext else f"{ident:03X}"
            lines.append(f"({last:f}) {channel} {name}#{data.hex().upper()} R\n")
            if len(lines) >= frames_per_chunk:
                yield "".join(lines)
                lines = []
        if lines:
            yield "".join(lines)
