"""`cbla commission`, `cbla commission --dump`, `cbla set-id`: the installation
of a whole sculpture from one file (docs/installation.md).

An installation file (TOML or JSON) is close to a simulator scenario's
`boards` list; a scenario file is accepted as it is (its simulator-only
fields are ignored):

    name = "row of 8"
    [params.protocell]            # engine parameters of every board's Protocell
    split_threshold = 250
    [[boards]]
    id = 1                        # the board's CAN id (1..127), as it answers now
    name = "north-1"              # up to 16 printable ASCII characters
    nodes = ["protocell", "tentacle", "tentacle", "tentacle"]
    neighbours = [2]
    seed = 11
    position = [0.0, 0.0]         # room layout of `cbla web` (not sent)
    [boards.params.tentacle]      # this board's Tentacles; tentacle1..3 for one
    kga_window = 2

Settings a board entry leaves out stay as the board has them. Installation
settings take effect at a board's next start; engine parameters at once.
"""

from __future__ import annotations

import difflib
import json
import math
import struct
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cbla import params as P
from cbla.bus import ids
from cbla.bus.proto import pb
from cbla.bus.wire_tables import MAX_NEIGHBOURS, MAX_NODE_ID, MAX_TENTACLES, MIN_NODE_ID
from cbla.errors import (
    BoardTimeout,
    CblaError,
    FileError,
    NoBoardHeard,
    OutputFileError,
    ReplyRejected,
    UnknownOnBoard,
    UnknownTarget,
    UsageError,
)
from cbla.records import NODE_NAMES
from cbla.requester import Requester
from cbla.transport import open_bus

TELEMETRY_KEY = "telemetry_decimation"
NAME_BYTES = 16
BOARD_KEYS = ("id", "name", "nodes", "neighbours", "seed", "params", "position", "facing_deg")
TOP_KEYS = ("name", "description", "params", "boards")
# A scenario file is an installation file too: these fields are the simulator's.
SCENARIO_ONLY_KEYS = (
    "duration_s",
    "seed",
    "tick_s",
    "tree_snapshot_every_s",
    "idle",
    "sma_activation_s",
    "neighbour_timeout_s",
    "protocell_candidate_span",
    "protocell_inputs",
    "telemetry_every",
    "physics",
    "safety",
    "occupants",
    "bus",
    "power_cycles",
)
PARAM_GROUPS = ("protocell", "tentacle", *NODE_NAMES[1:])


class InstallationFileError(FileError):
    """An installation file is missing or malformed."""


def did_you_mean(word: str, choices) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def f32(v: float) -> float:
    """The value as the wire's float carries it."""
    return struct.unpack("<f", struct.pack("<f", float(v)))[0]


# ------------------------------------------------------------------ the file
@dataclass
class BoardEntry:
    id: int
    name: str | None = None
    protocell: bool | None = None
    tentacles: int | None = None
    neighbours: list[int] | None = None
    seed: int | None = None
    params: dict[str, dict[str, float]] = field(default_factory=dict)  # group -> name -> value
    position: tuple[float, float] | None = None


@dataclass
class InstallationFile:
    name: str = ""
    params: dict[str, dict[str, float]] = field(default_factory=dict)
    boards: list[BoardEntry] = field(default_factory=list)

    def node_params(self, entry: BoardEntry, node: int) -> dict[str, float]:
        """The values the file gives node `node` of `entry`, most specific last."""
        groups = ["protocell"] if node == 0 else ["tentacle", NODE_NAMES[node]]
        out: dict[str, float] = {}
        for table in (self.params, entry.params):
            for g in groups:
                out.update(table.get(g, {}))
        return out


def read_table(path: Path) -> dict:
    if not path.exists():
        raise InstallationFileError(f"{path}: no such file")
    try:
        text = path.read_text(encoding="utf-8")
        if path.suffix.lower() == ".json":
            data = json.loads(text)
        elif path.suffix.lower() == ".toml":
            try:
                import tomllib
            except ModuleNotFoundError:  # Python 3.10
                import tomli as tomllib  # type: ignore
            data = tomllib.loads(text)
        else:
            raise InstallationFileError(f"{path}: an installation file is .toml or .json")
    except InstallationFileError:
        raise
    except Exception as e:
        raise InstallationFileError(f"{path}: malformed installation file: {e}") from None
    if not isinstance(data, dict):
        raise InstallationFileError(f"{path}: expected a table at the top")
    return data


def _int(where: str, v: Any, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise InstallationFileError(f"{where} must be a whole number {lo}..{hi}, got {v!r}")
    return v


def _params(where: str, table: Any) -> dict[str, dict[str, float]]:
    if not isinstance(table, dict):
        raise InstallationFileError(f"{where} must be a table of node types")
    out: dict[str, dict[str, float]] = {}
    for group, values in table.items():
        if group not in PARAM_GROUPS:
            raise InstallationFileError(
                f"{where}.{group}: not a node type or name (one of {', '.join(PARAM_GROUPS)})"
                + did_you_mean(group, PARAM_GROUPS)
            )
        if not isinstance(values, dict):
            raise InstallationFileError(f"{where}.{group} must be a table of name = value")
        got: dict[str, float] = {}
        for k, v in values.items():
            key = k.strip().lower().replace("-", "_")
            if key == TELEMETRY_KEY:
                got[key] = _int(f"{where}.{group}.{k}", v, 0, 65535)
                continue
            if key not in P.BY_NAME:
                raise InstallationFileError(
                    f"{where}.{group}: unknown parameter '{k}'" + did_you_mean(key, [*P.BY_NAME, TELEMETRY_KEY])
                )
            try:
                got[key] = P.parse_value(key, v)
            except P.ParamError as e:
                raise InstallationFileError(f"{where}.{group}: {e}") from None
        out[group] = got
    return out


def _nodes(where: str, v: Any) -> tuple[bool, int]:
    if not isinstance(v, list) or not all(isinstance(n, str) for n in v):
        raise InstallationFileError(f'{where} must be a list like ["protocell", "tentacle"]')
    for n in v:
        if n not in ("protocell", "tentacle"):
            raise InstallationFileError(f"{where}: unknown node '{n}'" + did_you_mean(n, ("protocell", "tentacle")))
    protocell, tentacles = v.count("protocell"), v.count("tentacle")
    if protocell > 1 or tentacles > MAX_TENTACLES or protocell + tentacles == 0:
        raise InstallationFileError(f"{where}: at most one protocell and {MAX_TENTACLES} tentacles, at least one node")
    return protocell == 1, tentacles


def parse_installation(data: dict, where: str = "installation") -> InstallationFile:
    for k in data:
        if k not in TOP_KEYS and k not in SCENARIO_ONLY_KEYS:
            raise InstallationFileError(f"{where}: unknown field '{k}'" + did_you_mean(k, TOP_KEYS))
    inst = InstallationFile(name=str(data.get("name", "")))
    if "params" in data:
        inst.params = _params(f"{where}: params", data["params"])
    boards = data.get("boards")
    if not isinstance(boards, list) or not boards:
        raise InstallationFileError(f"{where}: 'boards' must be a non-empty list")
    seen: set[int] = set()
    for i, b in enumerate(boards):
        at = f"{where}: boards[{i}]"
        if not isinstance(b, dict):
            raise InstallationFileError(f"{at} must be a table")
        for k in b:
            if k not in BOARD_KEYS:
                raise InstallationFileError(f"{at}: unknown field '{k}'" + did_you_mean(k, BOARD_KEYS))
        if "id" not in b:
            raise InstallationFileError(f"{at}: 'id' is required")
        e = BoardEntry(id=_int(f"{at}.id", b["id"], MIN_NODE_ID, MAX_NODE_ID))
        if e.id in seen:
            raise InstallationFileError(f"{at}: board {e.id} is listed twice")
        seen.add(e.id)
        at = f"{where}: board {e.id}"
        if "name" in b:
            name = b["name"]
            if not isinstance(name, str) or len(name.encode()) > NAME_BYTES or not all(" " <= c <= "~" for c in name):
                raise InstallationFileError(f"{at}: name must be up to {NAME_BYTES} printable ASCII characters")
            e.name = name
        if "nodes" in b:
            e.protocell, e.tentacles = _nodes(f"{at}.nodes", b["nodes"])
        if "neighbours" in b:
            nb = b["neighbours"]
            if not isinstance(nb, list) or len(nb) > MAX_NEIGHBOURS:
                raise InstallationFileError(f"{at}.neighbours must be a list of at most {MAX_NEIGHBOURS} board ids")
            e.neighbours = [_int(f"{at}.neighbours", n, MIN_NODE_ID, MAX_NODE_ID) for n in nb]
            if e.id in e.neighbours or len(set(e.neighbours)) != len(e.neighbours):
                raise InstallationFileError(f"{at}.neighbours: not itself, and each board once")
        if "seed" in b:
            e.seed = _int(f"{at}.seed", b["seed"], 0, 0xFFFFFFFF)
        if "params" in b:
            e.params = _params(f"{at}.params", b["params"])
        if "position" in b:
            pos = b["position"]
            if not (isinstance(pos, list) and len(pos) == 2 and all(isinstance(x, (int, float)) for x in pos)):
                raise InstallationFileError(f"{at}.position must be [x, y] in metres")
            e.position = (float(pos[0]), float(pos[1]))
        inst.boards.append(e)
    return inst


def load_installation_file(path: Path) -> InstallationFile:
    return parse_installation(read_table(path), str(path))


# ------------------------------------------------------------------ requests
def installation_request(req: Requester, board: int, message, kind: ids.Kind, timeout: float, retries: int):
    """Sends an InstallationGet/Set to `board` and waits for its InstallationReply."""
    for _ in range(retries + 1):
        req.send(kind, board, message)
        for m, rec in req.receive(time.monotonic() + timeout):
            req.check_present(board)
            if rec["kind"] == "installation_reply" and rec["source"] == board and rec["destination"] == req.host_id:
                return m
    raise BoardTimeout(
        f"board {board} did not answer {kind.name} after {retries + 1} tries of {timeout:g} s"
        + (f" (boards heard: {sorted(req.heard_boards)})" if req.heard_boards else " (no board heard at all)")
    )


def config_request(req: Requester, board: int, kind: ids.Kind, message, node: int, timeout: float, retries: int):
    from cbla.config import request_reply

    return request_reply(req, kind, board, message, node, timeout, retries)[0]


def reason_text(m) -> str:
    name = pb.ReasonCode.Name(m.reason) if m.reason in pb.ReasonCode.values() else str(m.reason)
    return f"{name}: {m.reason_text or 'no reason given'}"


def stored_settings(m) -> dict:
    """The stored installation an InstallationReply carries."""
    return {
        "id": m.board_id,
        "name": m.name,
        "protocell": m.protocell,
        "tentacles": m.tentacles,
        "neighbours": list(m.neighbours),
        "seed": m.seed,
    }


def nodes_list(protocell: bool, tentacles: int) -> list[str]:
    return (["protocell"] if protocell else []) + ["tentacle"] * tentacles


def fitted(settings: dict) -> list[int]:
    return ([0] if settings["protocell"] else []) + list(range(1, 1 + settings["tentacles"]))


def wanted_settings(current: dict, e: BoardEntry) -> dict:
    """`current` with what the file sets for this board (the id stays: `cbla set-id` changes it)."""
    want = dict(current)
    for k in ("name", "protocell", "tentacles", "neighbours", "seed"):
        v = getattr(e, k)
        if v is not None:
            want[k] = list(v) if isinstance(v, list) else v
    return want


def installation_set(settings: dict, confirm: int = 0):
    return pb.InstallationSet(
        board_id=settings["id"],
        protocell=settings["protocell"],
        tentacles=settings["tentacles"],
        neighbours=settings["neighbours"],
        seed=settings["seed"],
        name=settings["name"],
        confirm=confirm,
    )


# ------------------------------------------------------------------ commission
@dataclass
class Row:
    board: int
    name: str = ""
    installation: str = ""
    params: str = ""
    verified: str = ""
    error: CblaError | None = None


def _differing(want: dict[str, float], m) -> dict[str, float]:
    have = {P.param_name(v.id): v.value for v in m.values}
    return {k: v for k, v in want.items() if k != TELEMETRY_KEY and (k not in have or f32(have[k]) != f32(v))}


def commission_board(req: Requester, inst: InstallationFile, e: BoardEntry, timeout: float, retries: int) -> Row:
    row = Row(board=e.id)
    get = installation_request(req, e.id, pb.InstallationGet(), ids.Kind.INSTALLATION_GET, timeout, retries)
    current = stored_settings(get)
    want = wanted_settings(current, e)
    row.name = want["name"]
    restart = get.restart_needed
    if want != current:
        r = installation_request(req, e.id, installation_set(want), ids.Kind.INSTALLATION_SET, timeout, retries)
        if not r.accepted:
            raise ReplyRejected(f"board {e.id} refused the installation: {reason_text(r)}", r.reason)
        got = stored_settings(r)
        if got != want:
            raise ReplyRejected(f"board {e.id} stored {got}, not {want}", pb.REASON_STORAGE_ERROR)
        changed = [k for k in want if want[k] != current[k]]
        row.installation = "written: " + ", ".join(changed)
        restart = r.restart_needed
    else:
        row.installation = "unchanged"
    if restart:
        row.installation += " (restart to apply)"
    written = unchanged = 0
    waiting: list[str] = []
    for node in fitted(want):
        values = inst.node_params(e, node)
        if not values:
            continue
        m = config_request(req, e.id, ids.Kind.CONFIG_GET, pb.ConfigGet(node=node), node, timeout, retries)
        if m.reason == pb.REASON_UNKNOWN_NODE:
            waiting.append(NODE_NAMES[node])  # fitted from the next start: its parameters then
            continue
        if not m.accepted:
            raise ReplyRejected(f"board {e.id} {NODE_NAMES[node]}: {reason_text(m)}", m.reason)
        diff = _differing(values, m)
        unchanged += len([k for k in values if k != TELEMETRY_KEY]) - len(diff)
        if diff:
            msg = pb.ConfigSet(node=node, values=[pb.ParamValue(id=P.BY_NAME[k], value=v) for k, v in diff.items()])
            m = config_request(req, e.id, ids.Kind.CONFIG_SET, msg, node, timeout, retries)
            if not m.accepted:
                error = UnknownOnBoard if m.reason == pb.REASON_UNKNOWN_PARAM else ReplyRejected
                raise error(f"board {e.id} {NODE_NAMES[node]} refused {sorted(diff)}: {reason_text(m)}", m.reason)
            if _differing(values, m):
                raise ReplyRejected(f"board {e.id} {NODE_NAMES[node]} reads back other values", m.reason)
            written += len(diff)
        if TELEMETRY_KEY in values:
            if m.telemetry_decimation != values[TELEMETRY_KEY]:
                rate = pb.TelemetryRate(node=node, decimation=int(values[TELEMETRY_KEY]))
                m = config_request(req, e.id, ids.Kind.TELEMETRY_RATE, rate, node, timeout, retries)
                if not m.accepted or m.telemetry_decimation != values[TELEMETRY_KEY]:
                    raise ReplyRejected(f"board {e.id} {NODE_NAMES[node]}: telemetry rate not set", m.reason)
                written += 1
            else:
                unchanged += 1
    row.params = f"{written} written, {unchanged} unchanged"
    if waiting:
        row.params += f"; {', '.join(waiting)} after the restart"
    row.verified = "yes"
    return row


def print_rows(rows: list[Row], title: str) -> None:
    from cbla.config import console, fitted_table

    t = fitted_table(title)
    for c in ("board", "name", "installation", "parameters", "read back"):
        t.add_column(c, overflow="fold")
    for r in rows:
        t.add_row(
            str(r.board),
            r.name,
            r.installation if r.error is None else f"[red]{r.error}[/red]",
            r.params,
            r.verified or "[red]no[/red]",
        )
    console().print(t)


def run_commission(opts, path: Path, timeout: float, retries: int) -> None:
    inst = load_installation_file(path)
    bus = open_bus(opts)
    rows: list[Row] = []
    try:
        req = Requester(bus, opts.host_id)
        for e in inst.boards:
            try:
                rows.append(commission_board(req, inst, e, timeout, retries))
            except (BoardTimeout, ReplyRejected, UnknownTarget) as err:
                rows.append(Row(board=e.id, error=err))
    finally:
        bus.shutdown()
    print_rows(rows, f"commissioning {inst.name or path.name}: {len(inst.boards)} boards")
    failed = [r for r in rows if r.error is not None]
    if any("restart" in r.installation for r in rows):
        print("Installation settings take effect when a board restarts (power it off and on).")
    if failed:
        raise failed[0].error  # type: ignore[misc]


# ------------------------------------------------------------------ dump
def discover(req: Requester, wait: float) -> dict[int, Any]:
    """InstallationReplies of every board that answers a broadcast InstallationGet within `wait`."""
    found: dict[int, Any] = {}
    req.send(ids.Kind.INSTALLATION_GET, ids.BROADCAST_ID, pb.InstallationGet())
    asked_again = False
    end = time.monotonic() + wait
    for m, rec in req.receive(end):
        if rec["kind"] == "installation_reply" and rec["destination"] == req.host_id:
            found[rec["source"]] = m
        if not asked_again and time.monotonic() > end - wait / 2:
            # Boards heard (heartbeats) but not yet answered: a lost reply gets a second chance.
            for b in sorted(req.heard_boards - set(found) - {req.host_id}):
                req.send(ids.Kind.INSTALLATION_GET, b, pb.InstallationGet())
            asked_again = True
    return found


def _fmt(v: float, name: str):
    if name in P.BOOL_PARAMS:
        return v != 0.0
    if name in P.INTEGER_PARAMS or name == TELEMETRY_KEY:
        return int(v)
    return float(f"{v:.7g}")


def dump_installation(opts, wait: float, timeout: float, retries: int) -> dict:
    bus = open_bus(opts)
    try:
        req = Requester(bus, opts.host_id)
        found = discover(req, wait)
        if not found:
            raise NoBoardHeard(f"no board answered InstallationGet within {wait:g} s")
        boards = []
        for bid in sorted(found):
            s = stored_settings(found[bid])
            nodes: dict[str, dict] = {}
            for node in fitted(s):
                m = config_request(req, bid, ids.Kind.CONFIG_GET, pb.ConfigGet(node=node), node, timeout, retries)
                if m.accepted:
                    vals = {P.param_name(v.id): _fmt(v.value, P.param_name(v.id)) for v in m.values}
                    vals[TELEMETRY_KEY] = m.telemetry_decimation
                    nodes[NODE_NAMES[node]] = vals
            boards.append((bid, s, nodes, found[bid].restart_needed))
    finally:
        bus.shutdown()
    return installation_document(boards)


def installation_document(boards: list[tuple[int, dict, dict[str, dict], bool]]) -> dict:
    """The installation file of what the boards store: values every node of a
    type agrees on go to the top-level params, the rest to the board."""

    def kind(node: str) -> str:
        return "protocell" if node == "protocell" else "tentacle"

    common: dict[str, dict] = {}
    for k in ("protocell", "tentacle"):
        tables = [vals for _, _, nodes, _ in boards for n, vals in nodes.items() if kind(n) == k]
        if tables:
            common[k] = {p: v for p, v in tables[0].items() if all(t.get(p) == v for t in tables)}
    doc_boards = []
    for bid, s, nodes, _restart in boards:
        entry: dict[str, Any] = {
            "id": bid,
            "name": s["name"],
            "nodes": nodes_list(s["protocell"], s["tentacles"]),
            "neighbours": s["neighbours"],
            "seed": s["seed"],
        }
        params: dict[str, dict] = {}
        extra = {n: {p: v for p, v in vals.items() if common.get(kind(n), {}).get(p) != v} for n, vals in nodes.items()}
        tentacles = [n for n in extra if kind(n) == "tentacle"]
        if tentacles:
            # What all of this board's Tentacles share is said once, for "tentacle".
            first = extra[tentacles[0]]
            shared = {p: v for p, v in first.items() if all(extra[n].get(p) == v for n in tentacles)}
            if shared:
                params["tentacle"] = shared
            for n in tentacles:
                extra[n] = {p: v for p, v in extra[n].items() if p not in shared}
        for n, vals in extra.items():
            if vals:
                params[n] = vals
        if params:
            entry["params"] = params
        doc_boards.append(entry)
    return {"name": "installation as read from the bus", "params": common, "boards": doc_boards}


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else "nan"
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a TOML basic string for printable ASCII
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise TypeError(f"no TOML for {v!r}")


def to_toml(doc: dict) -> str:
    """The installation document as TOML (scalars, arrays, tables of scalars, an array of boards)."""
    out = [f"name = {toml_value(doc['name'])}", ""]
    for group, vals in doc.get("params", {}).items():
        out.append(f"[params.{group}]")
        out += [f"{k} = {toml_value(v)}" for k, v in vals.items()]
        out.append("")
    for b in doc["boards"]:
        out.append("[[boards]]")
        out += [f"{k} = {toml_value(v)}" for k, v in b.items() if k != "params"]
        for group, vals in b.get("params", {}).items():
            out.append(f"[boards.params.{group}]")
            out += [f"{k} = {toml_value(v)}" for k, v in vals.items()]
        out.append("")
    return "\n".join(out)


def run_dump(opts, path: Path, wait: float, timeout: float, retries: int) -> None:
    if path.suffix.lower() not in (".toml", ".json"):
        raise UsageError(f"{path}: the installation is written as .toml or .json")
    doc = dump_installation(opts, wait, timeout, retries)
    text = json.dumps(doc, indent=2) + "\n" if path.suffix.lower() == ".json" else to_toml(doc)
    try:
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
    except OSError as e:
        raise OutputFileError(f"{path}: cannot write: {e}") from None
    print(f"{path}: {len(doc['boards'])} boards: {', '.join(str(b['id']) for b in doc['boards'])}")


# ------------------------------------------------------------------ set-id
def run_set_id(opts, old: int, new: int, yes: bool, timeout: float, retries: int) -> None:
    for v in (old, new):
        if not MIN_NODE_ID <= v <= MAX_NODE_ID:
            raise UsageError(f"board ids are {MIN_NODE_ID}..{MAX_NODE_ID}, got {v}")
    if new in (old, opts.host_id):
        raise UsageError(f"the new id must differ from {old} and from the host id {opts.host_id}")
    bus = open_bus(opts)
    try:
        req = Requester(bus, opts.host_id)
        get = installation_request(req, old, pb.InstallationGet(), ids.Kind.INSTALLATION_GET, timeout, retries)
        want = dict(stored_settings(get), id=new)
        if new in want["neighbours"]:
            raise UsageError(f"board {old} lists {new} as a neighbour: change its neighbours first")
        first = installation_request(req, old, installation_set(want), ids.Kind.INSTALLATION_SET, timeout, retries)
        if first.reason != pb.REASON_CONFIRM_NEEDED:
            raise ReplyRejected(f"board {old} refused the id change: {reason_text(first)}", first.reason)
        if not yes:
            if not sys.stdin.isatty():
                raise UsageError("confirm the id change with --yes (no terminal to ask)")
            answer = input(f"Board {old} ({get.name or 'no name'}) becomes board {new}. Type {new} to confirm: ")
            if answer.strip() != str(new):
                raise UsageError("not confirmed: nothing changed")
        final = installation_request(
            req, old, installation_set(want, first.confirm_token), ids.Kind.INSTALLATION_SET, timeout, retries
        )
    finally:
        bus.shutdown()
    if not final.accepted or final.board_id != new:
        raise ReplyRejected(f"board {old} refused the id change: {reason_text(final)}", final.reason)
    print(f"board {old} is board {new} from its next start: restart it, then update the installation file")
