"""Host requests on the bus (ConfigGet/Set, TelemetryRate, TreeRequest ...):
send one, collect the replies addressed to the host id."""

from __future__ import annotations

import os
import time

import can

import cbla.bus as cbus
from cbla.bus import ids
from cbla.errors import BusLost, SendError, UnknownTarget, UsageError
from cbla.records import Decoder
from cbla.transport import bus_alive, check_host_id

# Requests are bounded: every try is a request the board must answer, and
# tries shorter than a reply takes only flood its TX queue.
MAX_RETRIES = 10
MIN_TIMEOUT_S, MAX_TIMEOUT_S = 0.05, 60.0
# Defaults per request, wait per try and extra tries: a ConfigGet/Set (a
# repeated set applies the same values), a TreeRequest (its first region
# extends the wait: a big tree is many transfers).
CONFIG_TIMEOUT_S, CONFIG_RETRIES = 0.5, 3
TREE_TIMEOUT_S, TREE_RETRIES = 2.0, 2
# Every board sends a heartbeat once a second: after listening this long, the
# boards heard are the boards on the bus, and a request to another one can
# fail at once instead of after every retry.
HEARD_ALL_AFTER_S = 1.3


class Requester:
    """Sends host requests and collects replies addressed to the host id."""

    def __init__(self, bus: can.BusABC, host_id: int):
        check_host_id(host_id)
        self.bus = bus
        self.host_id = host_id
        self.decoder = Decoder()
        self.tids = {k: (os.getpid() + int(k)) & cbus.transfer.TRANSFER_ID_MASK for k in ids.Kind}
        self.heard_boards: set[int] = set()
        self.started = time.monotonic()

    def send(self, kind: ids.Kind, board: int, message) -> None:
        try:
            frames = cbus.message_frames(message, source=self.host_id, destination=board, transfer_id=self.tids[kind])
        except ValueError as e:
            raise UsageError(f"request does not fit the wire contract: {e}") from None
        self.tids[kind] = (self.tids[kind] + 1) & cbus.transfer.TRANSFER_ID_MASK
        for f in frames:
            try:
                self.bus.send(f.to_can(), timeout=1.0)
            except can.CanError as e:
                raise SendError(f"cannot send on the bus: {e}") from None

    def absent(self, board: int) -> bool:
        """True when `board` is surely not on the bus: other boards' heartbeats
        have been heard for a whole heartbeat period, never one of its frames."""
        return (
            board != ids.BROADCAST_ID
            and bool(self.heard_boards - {self.host_id})
            and board not in self.heard_boards
            and time.monotonic() - self.started >= HEARD_ALL_AFTER_S
        )

    def check_present(self, board: int) -> None:
        if self.absent(board):
            raise UnknownTarget(
                f"board {board} is not on the bus: no frame of it in {time.monotonic() - self.started:.1f} s "
                f"(boards heard: {sorted(self.heard_boards - {self.host_id})})"
            )

    def receive(self, deadline: float):
        """Yields (message, record) until the deadline."""
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return
            out = self.next_record(min(left, 0.2))
            if out is None:
                continue
            self.heard_boards.add(out[1]["source"])
            yield out

    def next_record(self, timeout: float):
        """The next decoded (message, record) within `timeout`, else None."""
        try:
            msg = self.bus.recv(timeout=timeout)
        except can.CanError as e:
            raise BusLost(f"bus lost: {e}") from None
        if msg is None:
            if not bus_alive(self.bus):
                raise BusLost("bus lost: the server closed the connection")
            return None
        return self.decoder.push(msg)
