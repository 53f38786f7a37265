"""`cbla boards`, `cbla config get|set`: heartbeats and request/response."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

from cbla import params as P
from cbla.bus import ids
from cbla.bus.proto import pb
from cbla.errors import (
    BoardTimeout,
    HostIdInUse,
    NoBoardHeard,
    ParamFileError,
    ReplyRejected,
    UnknownOnBoard,
    UnknownTarget,
    UsageError,
)
from cbla.numbers import decimal_int
from cbla.records import mode_name, node_name
from cbla.requester import Requester
from cbla.transport import open_bus

MAX_NODES = 4
TELEMETRY_KEY = "telemetry_decimation"
# Without a terminal (a pipe, a file) tables are this wide; on one, as wide as it is.
PIPE_WIDTH = 100


def console() -> Console:
    """A console as wide as the terminal, or PIPE_WIDTH columns when not on one
    ($COLUMNS overrides both)."""
    c = Console()
    return c if c.is_terminal or "COLUMNS" in os.environ else Console(width=PIPE_WIDTH)


def fitted_table(title: str) -> Table:
    """A table that folds its cells to fit the console instead of running past it."""
    return Table(title=title)


def check_target(board: int, node: int) -> None:
    if not ids.MIN_NODE_ID <= board <= ids.MAX_NODE_ID:
        raise UnknownTarget(f"board id must be {ids.MIN_NODE_ID}..{ids.MAX_NODE_ID}, got {board}")
    if not 0 <= node < MAX_NODES:
        raise UnknownTarget(f"node must be 0..{MAX_NODES - 1} (protocell, tentacle1..3), got {node}")


# ------------------------------------------------------------------ boards
SHORT_NODE = ("P", "T1", "T2", "T3")  # protocell, tentacle1..3
MODE_LETTER = {"active": "a", "idle": "i", "absent": "-"}


def collect_boards(opts, wait: float) -> dict[int, dict]:
    """Every board heard within `wait`: its last heartbeat, and its stored
    installation (name, nodes fitted) from a broadcast InstallationGet."""
    bus = open_bus(opts)
    try:
        req = Requester(bus, opts.host_id)
        boards: dict[int, dict] = {}
        req.send(ids.Kind.INSTALLATION_GET, ids.BROADCAST_ID, pb.InstallationGet())
        for _msg, rec in req.receive(time.monotonic() + wait):
            src = rec["source"]
            b = boards.setdefault(
                src,
                {
                    "heartbeat": None,
                    "installation": None,
                    "last_seen": None,
                    "host_seen": None,
                    "messages": 0,
                    "telemetry": 0,
                },
            )
            b["messages"] += 1
            b["last_seen"] = rec["timestamp"]  # bus clock of the frame
            b["host_seen"] = time.monotonic()
            if rec["kind"] == "heartbeat":
                b["heartbeat"] = rec["message"]
            elif rec["kind"] == "step_telemetry":
                b["telemetry"] += 1
            elif rec["kind"] == "installation_reply" and rec["destination"] == req.host_id:
                b["installation"] = rec["message"]
        return boards
    finally:
        bus.shutdown()


def fitted_nodes(b: dict) -> list[int]:
    """The nodes a board has: from its installation, else the engines its heartbeat reports."""
    inst = b.get("installation")
    if inst:
        return ([0] if inst.get("protocell") else []) + list(range(1, 1 + int(inst.get("tentacles", 0))))
    modes = (b.get("heartbeat") or {}).get("engine_mode", [])
    return [i for i, m in enumerate(modes) if mode_name(m) != "absent"]


def run_boards(opts, wait: float, as_json: bool) -> None:
    boards = collect_boards(opts, wait)
    if as_json:
        out = {}
        for k, v in sorted(boards.items()):
            row = {kk: vv for kk, vv in v.items() if kk != "host_seen"}
            row["nodes"] = [node_name(n) for n in fitted_nodes(v)]
            row["name"] = (v.get("installation") or {}).get("name", "")
            out[str(k)] = row
        print(json.dumps(out))
    else:
        t = fitted_table(f"boards heard in {wait:g} s")
        for c in (
            "id",
            "name",
            "nodes",
            "up s",
            "overruns",
            "rx drop/crc/tog/tmo",
            "tx ovf",
            "TEC/REC",
            "IR missed",
            "CAN abort/off/lost",
            "cfg",
            "writes",
            "faults",
            "step µs",
            "seen",
        ):
            t.add_column(c, overflow="fold")
        for bid, b in sorted(boards.items()):
            hb = b["heartbeat"] or {}
            modes = hb.get("engine_mode", [])
            nodes = " ".join(
                SHORT_NODE[n] + (MODE_LETTER.get(mode_name(modes[n]), "?") if n < len(modes) else "?")
                for n in fitted_nodes(b)
            )
            errs = "/".join(str(hb.get(k, "?")) for k in ("rx_dropped", "crc_errors", "toggle_errors", "timeouts"))
            age = f"{time.monotonic() - b['host_seen']:.1f} s ago"
            can = "/".join(str(hb.get(k, "?")) for k in ("can_tx_error_count", "can_rx_error_count"))
            inst = b.get("installation") or {}
            name = inst.get("name", "") + (" (restart needed)" if inst.get("restart_needed") else "")
            t.add_row(
                str(bid),
                name,
                nodes or "?",
                str(hb.get("uptime_s", "?")),
                str(hb.get("step_overruns", "?")),
                errs,
                str(hb.get("tx_overflow", "?")),
                can,
                str(hb.get("ir_shares_missed", "?")),
                "/".join(str(hb.get(k, "?")) for k in ("can_tx_aborted", "can_bus_off_events", "can_rx_lost")),
                str(hb.get("config_version", "?")),
                str(hb.get("store_writes", "?")),
                f"0x{int(hb.get('fault_flags', 0)):x}",
                str(hb.get("max_step_time_us", "?")),
                age,
            )
        con = console()
        con.print(t)
        con.print(
            "nodes: P = protocell (node 0), T1..T3 = tentacle1..3 (nodes 1..3); a = active, i = idle; "
            "TEC/REC = CAN error counters; IR missed = IR shares of other boards missed; "
            "CAN abort/off/lost = stale frames withdrawn / bus-off events / received frames lost; writes = store writes"
        )
    if not boards:
        raise NoBoardHeard(f"no board heard within {wait:g} s")


# ------------------------------------------------------------------ config
def request_reply(req: Requester, kind: ids.Kind, board: int, message, node: int, timeout: float, retries: int):
    """Sends and waits for the ConfigReply from `board` to the host; retries."""
    for _attempt in range(retries + 1):
        req.send(kind, board, message)
        for m, rec in req.receive(time.monotonic() + timeout):
            req.check_present(board)
            if (
                rec["kind"] == "config_reply"
                and rec["source"] == board
                and rec["destination"] == req.host_id
                and m.node == node
            ):
                return m, rec
    heard = sorted(req.heard_boards)
    if req.host_id in req.heard_boards:
        raise HostIdInUse(
            f"a board on this bus uses the host id {req.host_id} (its frames were heard), so "
            f"replies to the host cannot be told apart; pick a --host-id no board uses"
        )
    hint = f"boards heard: {heard}" if heard else "no board heard at all"
    raise BoardTimeout(
        f"board {board} did not answer {kind.name} for node {node} after {retries + 1} tries of {timeout:g} s ({hint})"
    )


def reply_values(m) -> dict[str, float]:
    return {P.param_name(v.id): v.value for v in m.values}


def reason_of(m) -> str:
    reason = pb.ReasonCode.Name(m.reason) if m.reason in pb.ReasonCode.values() else str(m.reason)
    what = f" ({P.param_name(m.param)})" if m.param else ""
    return f"{reason}{what}: {m.reason_text or 'no reason given'}"


def check_reply(m) -> None:
    if m.accepted:
        return
    error = UnknownOnBoard if m.reason in (pb.REASON_UNKNOWN_NODE, pb.REASON_UNKNOWN_PARAM) else ReplyRejected
    raise error(f"board rejected the request: {reason_of(m)}", m.reason)


def reply_dict(m, rec, keys: list[str] | None) -> dict:
    """A ConfigReply as JSON: what `config get/set --json` prints and `cbla web` serves
    (booleans as true/false, integers whole; `reply` is the message as the wire has it)."""
    vals = {k: P.json_value(k, v) for k, v in reply_values(m).items()}
    if keys:
        vals = {k: vals[k] for k in keys if k in vals}
    return {
        "board": rec["source"],
        "node": m.node,
        "accepted": m.accepted,
        "config_version": m.config_version,
        "telemetry_decimation": m.telemetry_decimation,
        "values": vals,
        "reply": rec["message"],
    }


def print_reply(m, rec, keys: list[str] | None, as_json: bool, title: str) -> None:
    out = reply_dict(m, rec, keys)
    if as_json:
        print(json.dumps(out))
        return
    t = fitted_table(
        f"{title} — board {rec['source']} {node_name(m.node)} (node {m.node}), config version {m.config_version}, "
        f"telemetry every {m.telemetry_decimation} steps"
    )
    t.add_column("parameter")
    t.add_column("id", justify="right")
    t.add_column("value", justify="right")
    for k, v in out["values"].items():
        t.add_row(k, str(P.BY_NAME.get(k, "?")), P.format_value(k, float(v)))
    console().print(t)


def parse_keys(keys: list[str]) -> list[str]:
    out = []
    for k in keys:
        try:
            P.param_id(k)
        except P.ParamError as e:
            raise UnknownTarget(str(e)) from None
        out.append(k.strip().lower().replace("-", "_"))
    return out


def run_config_get(opts, board: int, node: int, keys: list[str], timeout: float, retries: int, as_json: bool) -> None:
    check_target(board, node)
    keys = parse_keys(keys)
    bus = open_bus(opts)
    try:
        req = Requester(bus, opts.host_id)
        m, rec = request_reply(req, ids.Kind.CONFIG_GET, board, pb.ConfigGet(node=node), node, timeout, retries)
    finally:
        bus.shutdown()
    check_reply(m)
    print_reply(m, rec, keys, as_json, "configuration")


def load_param_file(path: Path) -> dict:
    if not path.exists():
        raise ParamFileError(f"{path}: no such file")
    try:
        if path.suffix.lower() == ".json":
            data = json.loads(path.read_text(encoding="utf-8"))
        elif path.suffix.lower() == ".toml":
            try:
                import tomllib
            except ModuleNotFoundError:  # Python 3.10
                import tomli as tomllib  # type: ignore
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        else:
            raise ParamFileError(f"{path}: parameter files must be .toml or .json")
    except ParamFileError:
        raise
    except Exception as e:
        raise ParamFileError(f"{path}: malformed parameter file: {e}") from None
    if isinstance(data, dict) and isinstance(data.get("params"), dict):
        data = data["params"]
    if not isinstance(data, dict) or not all(isinstance(v, (int, float, bool, str)) for v in data.values()):
        raise ParamFileError(f"{path}: expected a table of name = value (optionally under [params])")
    return data


def parse_assignments(items: list[str], file: Path | None) -> tuple[dict[str, float], int | None]:
    raw: dict = {}
    if file is not None:
        raw.update(load_param_file(file))
    for item in items:
        if "=" not in item:
            raise UsageError(f"expected key=value, got '{item}'")
        k, v = item.split("=", 1)
        raw[k.strip()] = v.strip()
    if not raw:
        raise UsageError("nothing to set: give key=value pairs or --file")
    values: dict[str, float] = {}
    decimation = None
    for k, v in raw.items():
        key = k.strip().lower().replace("-", "_")
        if key == TELEMETRY_KEY:
            try:
                decimation = v if isinstance(v, int) and not isinstance(v, bool) else decimal_int(str(v))
            except ValueError:
                raise UsageError(f"{TELEMETRY_KEY} must be an integer, got '{v}'") from None
            if not 0 <= decimation <= 65535:
                raise UsageError(f"{TELEMETRY_KEY} must be 0..65535, got {decimation}")
            continue
        try:
            P.param_id(key)
        except P.ParamError as e:
            raise UnknownTarget(str(e)) from None
        try:
            values[key] = P.parse_value(key, v)
        except P.ParamError as e:
            raise UsageError(str(e)) from None
    return values, decimation


def apply_config(
    req: Requester,
    board: int,
    node: int,
    values: dict[str, float],
    decimation: int | None,
    timeout: float,
    retries: int,
):
    """ConfigSet of `values` (all or none), then TelemetryRate if asked. Returns
    the last (ConfigReply, record); a refusal is returned, not raised."""
    last = None
    if values:
        msg = pb.ConfigSet(node=node, values=[pb.ParamValue(id=P.BY_NAME[k], value=v) for k, v in values.items()])
        last = request_reply(req, ids.Kind.CONFIG_SET, board, msg, node, timeout, retries)
        if not last[0].accepted:
            return last
    if decimation is not None:
        msg = pb.TelemetryRate(node=node, decimation=decimation)
        last = request_reply(req, ids.Kind.TELEMETRY_RATE, board, msg, node, timeout, retries)
    return last


def run_config_set(
    opts, board: int, node: int, items: list[str], file: Path | None, timeout: float, retries: int, as_json: bool
) -> None:
    check_target(board, node)
    values, decimation = parse_assignments(items, file)
    bus = open_bus(opts)
    try:
        m, rec = apply_config(Requester(bus, opts.host_id), board, node, values, decimation, timeout, retries)
    finally:
        bus.shutdown()
    check_reply(m)
    print_reply(m, rec, list(values) or None, as_json, "accepted")
