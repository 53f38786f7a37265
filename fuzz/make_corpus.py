#!/usr/bin/env python3
"""Writes the seed corpus fuzz/corpus/ from the shared vectors (proto/vectors/).

Record format: see fuzz/fuzz_bus_rx.cpp. Run with the project venv:
    .venv/bin/python fuzz/make_corpus.py
"""

from __future__ import annotations

import itertools
import struct
from pathlib import Path

from cbla.bus import Frame
from cbla.bus.vectors import load_all

OUT = Path(__file__).resolve().parent / "corpus"
STEP = {0: 0x00, 1: 0x10, 50: 0x20, 150: 0x30}


def record(f: Frame, step_ms: int = 1, expire: bool = False) -> bytes:
    h = (len(f.data) & 0x0F) | STEP[step_ms] | 0x40 | (0x80 if expire else 0)
    return bytes([h]) + struct.pack("<I", f.id) + f.data


def seq(frames, step_ms=1) -> bytes:
    return b"".join(record(f, step_ms) for f in frames)


def flip_toggle(f: Frame) -> Frame:
    return Frame(f.id, f.data[:-1] + bytes([f.data[-1] ^ 0x20]))


def main() -> None:
    OUT.mkdir(exist_ok=True)
    for old in OUT.glob("seed_*"):
        old.unlink()
    vectors = load_all()
    seeds: dict[str, bytes] = {}
    for v in vectors:
        seeds[v.path.stem] = seq(v.frames)
        if len(v.frames) > 2:
            fs = list(v.frames)
            seeds[v.path.stem + "_lost"] = seq(fs[:1] + fs[2:])
            seeds[v.path.stem + "_dup"] = seq(fs[:2] + fs[1:])
            seeds[v.path.stem + "_toggle"] = seq(fs[:1] + [flip_toggle(fs[1])] + fs[2:])
            seeds[v.path.stem + "_late"] = seq(fs[:1]) + b"".join(record(f, 150) for f in fs[1:])
    multi = [v.frames for v in vectors if len(v.frames) > 1]
    interleaved = [f for group in itertools.zip_longest(*multi) for f in group if f is not None]
    seeds["interleaved_all"] = seq(interleaved)
    # Compact-id records: kind 8 (telemetry) from sources 1 and 2, a broken
    # start, an expire() call and an unknown kind.
    seeds["compact"] = (
        bytes([0x18, 0x08])
        + bytes(7)
        + bytes([0xA0])
        + bytes([0x18, 0x18])
        + bytes(7)
        + bytes([0x81])
        + bytes([0x98, 0x08])
        + bytes(7)
        + bytes([0x61])
        + bytes([0x02, 0x0F, 0xE0])
    )
    for name, data in sorted(seeds.items()):
        (OUT / f"seed_{name}").write_bytes(data)
    print(f"wrote {len(seeds)} seeds to {OUT}")


if __name__ == "__main__":
    main()
