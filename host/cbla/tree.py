"""`cbla tree`: fetch a region tree dump (TreeRequest -> TreeRegion transfers)
or read the latest complete dump from a recording, print it as a rich Tree."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

from rich.console import Console
from rich.markup import escape
from rich.tree import Tree

from cbla.bus import ids
from cbla.bus.proto import pb
from cbla.config import check_target
from cbla.errors import BoardTimeout, HostIdInUse, RecordingError
from cbla.records import node_name
from cbla.requester import Requester
from cbla.transport import open_bus

NONE = 255
# The node's variables as the board names them (firmware/lib/board/src/nodes.cpp):
# S(t) first (a board without neighbours, or experiment 1, has fewer), then M(t).
PROTOCELL_S = ("ambient_light", "ir", "ir_neighbours")
TENTACLE_S = ("accel_x", "accel_y", "accel_z", "ir", "ir_neighbours")
MOTOR = ("led_duty", "motion")
TENTACLE_ACTIONS = ("rest", "left", "right", "centre")


def sm_names(node: int, regions: list[dict]) -> list[str]:
    """Names of SM = S(t) + M(t): |S| from a leaf's model, |S| x (|S| + 1 + 1) coefficients."""
    sensors = PROTOCELL_S if node == 0 else TENTACLE_S
    n = len(sensors)
    for r in regions:
        co = len(r.get("coefficients", []))
        if r.get("is_leaf") and co:
            s = round(math.sqrt(co + 1) - 1)  # co = s * (s + 2)
            if s * (s + 2) == co and 1 <= s <= len(sensors):
                n = s
                break
    return [*sensors[:n], MOTOR[0 if node == 0 else 1]]


def features(names: list[str]) -> int:
    """Coefficients per output of a leaf's model: one per SM input and the intercept."""
    return len(names) + 1


class Dumps:
    """Collects TreeRegion records into complete dumps, keyed by (board, node, dump_id)."""

    def __init__(self):
        self.parts: dict[tuple, dict[int, dict]] = {}
        self.complete: list[dict] = []

    def add(self, rec: dict) -> dict | None:
        m = rec["message"]
        count = int(m.get("region_count", 0))
        idx = int(m.get("region_index", 0))
        if not 1 <= count <= 31 or idx >= count:
            return None
        key = (rec["source"], int(m.get("node", 0)), int(m.get("dump_id", 0)), count)
        part = self.parts.setdefault(key, {})
        part[idx] = m
        if len(part) == count:
            del self.parts[key]
            dump = {
                "board": key[0],
                "node": key[1],
                "dump_id": key[2],
                "timestamp": rec["timestamp"],
                "regions": [part[i] for i in range(count)],
            }
            self.complete.append(dump)
            return dump
        return None


def request_tree(req: Requester, board: int, node: int, timeout: float, retries: int) -> dict:
    """Sends a TreeRequest through `req` and returns the first complete dump
    of that node addressed to the host; BoardTimeout otherwise."""
    for _ in range(retries + 1):
        dumps = Dumps()
        req.send(ids.Kind.TREE_REQUEST, board, pb.TreeRequest(node=node))
        deadline = time.monotonic() + timeout
        for _m, rec in req.receive(deadline):
            req.check_present(board)
            if rec["kind"] != "tree_region" or rec["source"] != board or rec["destination"] != req.host_id:
                continue
            if int(rec["message"].get("node", 0)) != node:
                continue
            # The first region extends the wait: a big tree is many transfers.
            deadline = max(deadline, time.monotonic() + 1.0)
            dump = dumps.add(rec)
            if dump is not None:
                return dump
    heard = sorted(req.heard_boards)
    if req.host_id in req.heard_boards:
        raise HostIdInUse(
            f"a board on this bus uses the host id {req.host_id} (its frames were heard); "
            "pick a --host-id no board uses"
        )
    raise BoardTimeout(
        f"board {board} sent no complete tree for node {node} after {retries + 1} "
        f"tries of {timeout:g} s (boards heard: {heard or 'none'})"
    )


def fetch_tree(opts, board: int, node: int, timeout: float, retries: int) -> dict:
    check_target(board, node)
    bus = open_bus(opts)
    try:
        return request_tree(Requester(bus, opts.host_id), board, node, timeout, retries)
    finally:
        bus.shutdown()


def tree_from_recording(path: Path, board: int, node: int) -> dict:
    from cbla.logging_ import iter_records

    dumps = Dumps()
    latest = None
    for rec in iter_records(path):
        if rec["kind"] == "tree_region" and rec["source"] == board and int(rec["message"].get("node", 0)) == node:
            d = dumps.add(rec)
            if d is not None:
                latest = d
    if latest is None:
        raise RecordingError(f"{path}: no complete tree dump of board {board} node {node}")
    return latest


def _label(r: dict, names: list[str]) -> str:
    rid = r.get("region_id", 0)
    base = (
        f"[bold]region {rid}[/bold]  exemplars {r.get('exemplar_count', 0)}  "
        f"mean error {float(r.get('mean_error', 0)):.4g}  action value {float(r.get('action_value', 0)):.4g}  "
        f"tau1 {float(r.get('tau1', 0)):.4g}"
    )
    if r.get("is_leaf"):
        co = r.get("coefficients", [])
        n = int(r.get("exemplar_count", 0))
        if n < features(names):
            # Fewer exemplars than model inputs: the ridge keeps the solve finite, not meaningful.
            return (
                base
                + f"  [green]leaf[/green] [yellow]under-determined ({n} exemplars < {features(names)} inputs)[/yellow]"
            )
        shown = ", ".join(f"{float(c):.3g}" for c in co[:9]) + (" …" if len(co) > 9 else "")
        return base + f"  [green]leaf[/green] model [{len(co)} coeffs: {shown}]"
    dim = int(r.get("split_dim", 0))
    var = names[dim] if 0 <= dim < len(names) else f"SM[{dim}]"
    # The engine sends SM[dim] < split_value left (the first child printed), the rest right.
    return base + f"  [cyan]split {var} (SM[{dim}]) < {float(r.get('split_value', 0)):.4g}[/cyan]"


def render(dump: dict) -> Tree:
    by_id = {int(r.get("region_id", 0)): r for r in dump["regions"]}
    root = next((r for r in dump["regions"] if int(r.get("parent", NONE)) == NONE), dump["regions"][0])
    node = int(dump["node"])
    names = sm_names(node, dump["regions"])
    top = Tree(
        f"board {dump['board']} {node_name(node)} (node {node})  dump {dump['dump_id']}  {len(by_id)} regions  "
        + escape(f"SM = [{', '.join(names)}]")
    )
    seen: set[int] = set()

    def add(parent: Tree, r: dict):
        rid = int(r.get("region_id", 0))
        if rid in seen:  # malformed dump: never loop
            parent.add(f"[red]region {rid} repeated[/red]")
            return
        seen.add(rid)
        branch = parent.add(_label(r, names))
        if not r.get("is_leaf"):
            for side in ("left", "right"):
                cid = int(r.get(side, NONE))
                if cid in by_id:
                    add(branch, by_id[cid])
                elif cid != NONE:
                    branch.add(f"[red]{side} child {cid} missing[/red]")

    add(top, root)
    return top


def dump_json(dump: dict) -> dict:
    """The dump as `--json` writes it: "none" links as null, the SM names, and
    under-determined leaves marked."""
    names = sm_names(int(dump["node"]), dump["regions"])
    regions = []
    for r in dump["regions"]:
        out = dict(r)
        for k in ("parent", "left", "right"):
            if int(out.get(k, NONE)) == NONE:
                out[k] = None
        if out.get("is_leaf"):
            out["under_determined"] = int(out.get("exemplar_count", 0)) < features(names)
            out.pop("split_dim", None)
            out.pop("split_value", None)
        else:
            dim = int(out.get("split_dim", 0))
            out["split_variable"] = names[dim] if 0 <= dim < len(names) else None
        regions.append(out)
    return {**dump, "inputs": names, "regions": regions}


def run_tree(
    opts, board: int, node: int, json_out: Path | None, from_log: Path | None, timeout: float, retries: int
) -> None:
    from cbla.outputs import check_distinct, replaced_atomically

    if json_out and from_log:
        check_distinct([("recording", from_log)], [("--json", json_out)])
    dump = tree_from_recording(from_log, board, node) if from_log else fetch_tree(opts, board, node, timeout, retries)
    Console().print(render(dump))
    if json_out:
        with replaced_atomically(json_out) as f:  # a planted link is replaced, never followed
            f.write(json.dumps(dump_json(dump), indent=1))
