"""Bus access for the CLI: opening python-can buses with clear errors and
exit codes, decoding frames into JSON-ready records with the project's
transfer layer (cbla.bus), and host requests (send + collect replies)."""
from __future__ import annotations

import os
import socket
import time
from dataclasses import dataclass, field

import can
from google.protobuf import json_format

import cbla.bus as cbus
from cbla.bus import ids

# ------------------------------------------------------------------ exit codes
EXIT_OK = 0
EXIT_ERROR = 1          # unexpected error (a bug: please report)
EXIT_USAGE = 2          # bad command line (argparse)
EXIT_INTERFACE = 3      # unknown python-can interface or bad interface options
EXIT_NO_BUS = 4         # no adapter / connection refused / bus lost while starting
EXIT_TIMEOUT = 5        # board did not answer (after retries) / nothing heard
EXIT_UNKNOWN = 6        # unknown board, node or parameter name
EXIT_FILE = 7           # input file missing, unreadable or malformed
EXIT_REJECTED = 8       # the board answered and rejected the request
EXIT_BUS_LOST = 9       # the bus went away while running (files were flushed)

EXIT_CODES = {
    EXIT_OK: "success",
    EXIT_ERROR: "unexpected internal error",
    EXIT_USAGE: "bad command line",
    EXIT_INTERFACE: "unknown interface or bad interface options",
    EXIT_NO_BUS: "no adapter / connection refused",
    EXIT_TIMEOUT: "board not answering (timeout)",
    EXIT_UNKNOWN: "unknown board, node or parameter",
    EXIT_FILE: "missing or malformed file",
    EXIT_REJECTED: "request rejected by the board",
    EXIT_BUS_LOST: "bus lost while running (output flushed)",
}


class CliError(Exception):
    def __init__(self, code: int, message: str):
        super().__init__(message)
        self.code = code
        self.message = message


# ------------------------------------------------------------------ decoding
# The transfer layer and message validation are the project's (cbla.bus);
# this adds python-can glue and JSON-ready records.
def message_to_dict(m) -> dict:
    return json_format.MessageToDict(m, preserving_proto_field_name=True,
                                     always_print_fields_with_no_presence=True, use_integers_for_enums=False)


def make_record(kind: ids.Kind, cid: ids.CanId, transfer_id: int, timestamp: float, m) -> dict:
    return {
        "timestamp": timestamp,
        "kind": kind.name.lower(),
        "source": cid.source,
        "destination": cid.destination,
        "priority": cid.priority,
        "transfer_id": transfer_id,
        "message": message_to_dict(m),
    }


# Node index on a board -> name, as cbla-sim's steps.csv and summary.json spell it.
NODE_NAMES = ("protocell", "tentacle1", "tentacle2", "tentacle3")


def mode_name(v) -> str:
    """Engine mode as a short name; the wire carries EngineMode numbers."""
    if isinstance(v, str):
        return v.replace("ENGINE_", "").lower()
    try:
        return cbus.pb.EngineMode.Name(int(v)).replace("ENGINE_", "").lower()
    except ValueError:
        return f"mode{v}"


class Decoder:
    """python-can frames in, (protobuf message, record) out; every drop is
    counted in self.rx.counters (cbla.bus.RxCounters)."""

    def __init__(self, local_node_id: int = 0):
        self.rx = cbus.Reassembler(local_node_id=local_node_id, promiscuous=True)
        self.not_extended = 0  # standard-id, remote or error frames (not ours)

    def push(self, msg: can.Message):
        if msg.is_error_frame or msg.is_remote_frame or not msg.is_extended_id:
            self.not_extended += 1
            self.rx.counters.frames += 1
            self.rx.counters.malformed += 1
            return None
        now_ms = int(round(float(msg.timestamp) * 1000.0)) & 0xFFFFFFFF
        tr = self.rx.push(cbus.Frame.from_can(msg), now_ms)
        if tr is None:
            return None
        m = cbus.decode_transfer(tr, self.rx.counters)
        if m is None:
            return None
        return m, make_record(tr.id.kind, tr.id, tr.transfer_id, float(msg.timestamp), m)


# ------------------------------------------------------------------ bus opening
@dataclass
class BusOptions:
    """How to reach the bus. The defaults are the CLI's (cli.bus_options
    falls back to them after the option, environment and config file)."""
    interface: str = "socketcand"
    channel: str = "can0"
    bitrate: int = 1000000
    kwargs: dict = field(default_factory=dict)
    host_id: int = 126


def parse_kwarg_value(v: str):
    low = v.lower()
    if low in ("true", "false"):
        return low == "true"
    for conv in (int, float):
        try:
            return conv(v)
        except ValueError:
            pass
    return v


def parse_bus_kwargs(items: list[str] | None) -> dict:
    out = {}
    for item in items or []:
        if "=" not in item or item.startswith("="):
            raise CliError(EXIT_USAGE, f"--bus-kwargs expects key=value, got '{item}'")
        k, v = item.split("=", 1)
        out[k.strip().replace("-", "_")] = parse_kwarg_value(v.strip())
    return out


def _probe_tcp(host: str, port: int) -> None:
    """python-can's socketcand client retries a refused connect for 10 s with
    a warning per attempt; probe once so the user gets a clear, fast error."""
    try:
        if isinstance(port, bool) or not isinstance(port, int) or not 0 < port < 65536:
            raise ValueError(port)  # 29536.5 or "0x10" is not taken for some port
    except ValueError:
        raise CliError(EXIT_INTERFACE, f"socketcand port must be 1..65535, got {port!r}") from None
    try:
        with socket.create_connection((str(host), port), timeout=3.0):
            pass
    except (TimeoutError, ConnectionRefusedError, OSError) as e:
        raise CliError(EXIT_NO_BUS, f"cannot connect to socketcand at {host}:{port}: {e}") from None


def open_bus(opts: BusOptions) -> can.BusABC:
    kwargs = dict(opts.kwargs)
    if opts.interface not in can.interfaces.VALID_INTERFACES:
        raise CliError(EXIT_INTERFACE, f"unknown interface '{opts.interface}' "
                       f"(python-can knows: {', '.join(sorted(can.interfaces.VALID_INTERFACES))})")
    if opts.interface == "socketcand":
        kwargs.setdefault("host", "127.0.0.1")
        kwargs.setdefault("port", 29536)
        _probe_tcp(kwargs["host"], kwargs["port"])
    try:
        return can.Bus(interface=opts.interface, channel=opts.channel, bitrate=opts.bitrate, **kwargs)
    except can.CanInterfaceNotImplementedError as e:
        raise CliError(EXIT_INTERFACE, f"interface '{opts.interface}' unavailable: {e}") from None
    except TypeError as e:
        raise CliError(EXIT_INTERFACE, f"bad options for interface '{opts.interface}': {e}") from None
    except (can.CanError, OSError, TimeoutError, ValueError) as e:
        raise CliError(EXIT_NO_BUS, f"cannot open {opts.interface} channel {opts.channel}: {e}") from None


def bus_alive(bus: can.BusABC) -> bool:
    """False once a TCP-backed bus (socketcand) has been closed by the server;
    python-can would otherwise report that as silence forever."""
    sock = getattr(bus, "_SocketCanDaemonBus__socket", None)
    if sock is None:
        return True
    try:
        data = sock.recv(1, socket.MSG_PEEK | socket.MSG_DONTWAIT)
        return len(data) > 0
    except BlockingIOError:
        return True
    except OSError:
        return False


# ------------------------------------------------------------------ requests
class Requester:
    """Sends host requests (ConfigGet/Set, TreeRequest ...) and collects replies
    addressed to the host id."""

    def __init__(self, bus: can.BusABC, host_id: int):
        if not ids.MIN_NODE_ID <= host_id <= ids.MAX_NODE_ID:
            raise CliError(EXIT_USAGE, f"--host-id must be {ids.MIN_NODE_ID}..{ids.MAX_NODE_ID}, got {host_id}")
        self.bus = bus
        self.host_id = host_id
        self.decoder = Decoder()
        self.tids = {k: (os.getpid() + int(k)) & cbus.transfer.TRANSFER_ID_MASK for k in ids.Kind}
        self.heard_boards: set[int] = set()

    def send(self, kind: ids.Kind, board: int, message) -> None:
        try:
            frames = cbus.message_frames(message, source=self.host_id, destination=board,
                                         transfer_id=self.tids[kind])
        except ValueError as e:
            raise CliError(EXIT_USAGE, f"request does not fit the wire contract: {e}") from None
        self.tids[kind] = (self.tids[kind] + 1) & cbus.transfer.TRANSFER_ID_MASK
        for f in frames:
            try:
                self.bus.send(f.to_can(), timeout=1.0)
            except can.CanError as e:
                raise CliError(EXIT_NO_BUS, f"cannot send on the bus: {e}") from None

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
            raise CliError(EXIT_BUS_LOST, f"bus lost: {e}") from None
        if msg is None:
            if not bus_alive(self.bus):
                raise CliError(EXIT_BUS_LOST, "bus lost: the server closed the connection")
            return None
        return self.decoder.push(msg)
