"""`cbla tree`: fetch a region tree dump (TreeRequest -> TreeRegion transfers)
or read the latest complete dump from a recording, print it as a rich Tree."""

from __future__ import annotations

import json
import time
from pathlib import Path

from rich.console import Console
from rich.tree import Tree

from cbla.bus import ids
from cbla.bus.proto import pb
from cbla.config import check_target
from cbla.errors import BoardTimeout, HostIdInUse, RecordingError
from cbla.requester import Requester
from cbla.transport import open_bus

NONE = 255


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


def _label(r: dict) -> str:
    rid = r.get("region_id", 0)
    base = (
        f"[bold]region {rid}[/bold]  exemplars {r.get('exemplar_count', 0)}  "
        f"mean error {float(r.get('mean_error', 0)):.4g}  action value {float(r.get('action_value', 0)):.4g}  "
        f"tau1 {float(r.get('tau1', 0)):.4g}"
    )
    if r.get("is_leaf"):
        co = r.get("coefficients", [])
        shown = ", ".join(f"{float(c):.3g}" for c in co[:9]) + (" …" if len(co) > 9 else "")
        return base + f"  [green]leaf[/green] model [{len(co)} coeffs: {shown}]"
    return base + f"  [cyan]split SM[{r.get('split_dim', 0)}] <= {float(r.get('split_value', 0)):.4g}[/cyan]"


def render(dump: dict) -> Tree:
    by_id = {int(r.get("region_id", 0)): r for r in dump["regions"]}
    root = next((r for r in dump["regions"] if int(r.get("parent", NONE)) == NONE), dump["regions"][0])
    top = Tree(f"board {dump['board']} node {dump['node']}  dump {dump['dump_id']}  {len(by_id)} regions")
    seen: set[int] = set()

    def add(parent: Tree, r: dict):
        rid = int(r.get("region_id", 0))
        if rid in seen:  # malformed dump: never loop
            parent.add(f"[red]region {rid} repeated[/red]")
            return
        seen.add(rid)
        branch = parent.add(_label(r))
        if not r.get("is_leaf"):
            for side in ("left", "right"):
                cid = int(r.get(side, NONE))
                if cid in by_id:
                    add(branch, by_id[cid])
                elif cid != NONE:
                    branch.add(f"[red]{side} child {cid} missing[/red]")

    add(top, root)
    return top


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
            f.write(json.dumps(dump, indent=1))
