"""Reaching the bus: how to (BusOptions and their defaults, --bus-kwargs
parsing), opening a python-can bus with an error that names what failed,
and telling a lost TCP bus from a silent one."""

from __future__ import annotations

import difflib
import importlib
import inspect
import logging
import re
import socket
from dataclasses import dataclass, field

import can

from cbla.bus import ids
from cbla.errors import BusOpenError, InterfaceError, UsageError

# Where the simulator's socketcand endpoint listens unless --bus-kwargs says otherwise.
SOCKETCAND_HOST = "127.0.0.1"
SOCKETCAND_PORT = 29536


def check_host_id(host_id: int) -> None:
    """The host sends requests under this id and takes the replies sent to it."""
    if not ids.MIN_NODE_ID <= host_id <= ids.MAX_NODE_ID:
        raise UsageError(f"--host-id must be {ids.MIN_NODE_ID}..{ids.MAX_NODE_ID}, got {host_id}")


@dataclass
class BusOptions:
    """How to reach the bus. These defaults are the CLI's: it falls back to
    them after the option, the environment and the config file."""

    interface: str = "socketcand"
    channel: str = "can0"
    bitrate: int = 1000000
    kwargs: dict = field(default_factory=dict)
    host_id: int = 126

    def __post_init__(self) -> None:
        check_host_id(self.host_id)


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
            raise UsageError(f"--bus-kwargs expects key=value, got '{item}'")
        k, v = item.split("=", 1)
        out[k.strip().replace("-", "_")] = parse_kwarg_value(v.strip())
    return out


# Options python-can itself handles for any interface (can.util, can.BusABC).
GENERIC_BUS_KWARGS = ("can_filters", "receive_own_messages", "fd", "data_bitrate", "timing")
# Taken from -c/-b, never from --bus-kwargs.
OWN_OPTIONS = ("channel", "bitrate", "interface")


def interface_options(interface: str) -> set[str] | None:
    """The keyword arguments interface `interface` takes: its bus class's named
    parameters and those its docstring documents (python-can's `:param name:`
    style, where the rest arrive through **kwargs). None when the class cannot
    be imported here (a missing vendor package): then nothing is checked."""
    backend = can.interfaces.BACKENDS.get(interface)
    if backend is None:
        return None
    module, cls_name = backend
    quiet = logging.getLogger("can")
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)  # some modules log about missing vendor libraries on import
    try:
        cls = getattr(importlib.import_module(module), cls_name)
    except Exception:
        return None
    finally:
        quiet.setLevel(level)
    doc = (cls.__init__.__doc__ or "") + (cls.__doc__ or "")
    named = {p for p in inspect.signature(cls.__init__).parameters if p not in ("self", "kwargs", "args")}
    documented = set(re.findall(r":param\s+(?:[\w\[\], .|]+\s+)?(\w+)\s*:", doc)) - {"kwargs", "args"}
    return (named | documented | set(GENERIC_BUS_KWARGS)) - set(OWN_OPTIONS)


def check_bus_kwargs(interface: str, kwargs: dict) -> None:
    """Refuses --bus-kwargs the interface does not take (python-can would
    ignore most of them silently), naming the ones it does."""
    for k in kwargs:
        if k in OWN_OPTIONS:
            raise InterfaceError(f"--bus-kwargs {k}=...: give it with -{k[0]}/--{k} instead")
    valid = interface_options(interface)
    if valid is None:
        return
    unknown = sorted(set(kwargs) - valid)
    if unknown:
        close = difflib.get_close_matches(unknown[0], sorted(valid), n=1, cutoff=0.6)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise InterfaceError(
            f"interface '{interface}' takes no option {', '.join(unknown)}{hint}; "
            f"its options: {', '.join(sorted(valid))}"
        )


def _probe_tcp(host: str, port: int) -> None:
    """python-can's socketcand client retries a refused connect for 10 s with
    a warning per attempt; probe once so the user gets a clear, fast error."""
    if isinstance(port, bool) or not isinstance(port, int) or not 0 < port < 65536:
        # 29536.5 or "0x10" is not taken for some port
        raise InterfaceError(f"socketcand port must be 1..65535, got {port!r}")
    try:
        with socket.create_connection((str(host), port), timeout=3.0):
            pass
    except (TimeoutError, ConnectionRefusedError, OSError) as e:
        raise BusOpenError(f"cannot connect to socketcand at {host}:{port}: {e}") from None


def open_bus(opts: BusOptions) -> can.BusABC:
    kwargs = dict(opts.kwargs)
    if opts.interface not in can.interfaces.VALID_INTERFACES:
        raise InterfaceError(
            f"unknown interface '{opts.interface}' "
            f"(python-can knows: {', '.join(sorted(can.interfaces.VALID_INTERFACES))})"
        )
    check_bus_kwargs(opts.interface, kwargs)
    if opts.interface == "socketcand":
        kwargs.setdefault("host", SOCKETCAND_HOST)
        kwargs.setdefault("port", SOCKETCAND_PORT)
        _probe_tcp(kwargs["host"], kwargs["port"])
    try:
        return can.Bus(interface=opts.interface, channel=opts.channel, bitrate=opts.bitrate, **kwargs)
    except can.CanInterfaceNotImplementedError as e:
        raise InterfaceError(f"interface '{opts.interface}' unavailable: {e}") from None
    except TypeError as e:
        raise InterfaceError(f"bad options for interface '{opts.interface}': {e}") from None
    except (can.CanError, OSError, TimeoutError, ValueError) as e:
        raise BusOpenError(f"cannot open {opts.interface} channel {opts.channel}: {e}") from None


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
