"""Shared test vectors (proto/vectors/*.vec), read by the pytest suite and
the C++ suite test/native/test_bus_vectors.

One vector per file, one statement per line, `#` starts a comment:

    message StepTelemetry      proto message name
    source 12                  CAN id fields; priority defaults to the kind's
    destination 0
    transfer_id 7
    field <name> <values...>   one line per non-default field:
                               ints/enums as numbers, floats as decimals that
                               are exact in binary32, bools true/false,
                               strings in double quotes (no escapes),
                               repeated scalars space-separated,
                               repeated ParamValue as id:value pairs
    payload <hex>              the encoded message ("-" when empty)
    frame <id hex> <data hex>  each CAN frame in sending order

`python -m cbla.bus.vectors [--write]` checks (or rewrites) the payload and
frame lines of every file from its fields, and that every rx vector parses.

Receive-side vectors (proto/vectors/rx/*.rxvec, `parse_rx`) state what a
reassembler must make of a sequence of frames: the transfers it delivers and
every counter's value. Their format is specified in proto/README.md.
"""

from __future__ import annotations

import argparse
import re
import sys
from dataclasses import dataclass, field, fields
from pathlib import Path

from google.protobuf.descriptor import FieldDescriptor

from .ids import DEFAULT_PRIORITY, Kind, make_id
from .messages import MESSAGE_CLASSES, _is_repeated, encode, kind_of
from .proto import PROTO_DIR, pb
from .transfer import DEFAULT_TRANSFER_TIMEOUT_MS, Frame, RxCounters, split_transfer

VECTOR_DIR = PROTO_DIR / "vectors"
RX_VECTOR_DIR = VECTOR_DIR / "rx"


@dataclass
class Vector:
    path: Path
    message: str = ""
    source: int = 0
    destination: int = 0
    priority: int | None = None
    transfer_id: int = 0
    fields: list[tuple[str, list[str]]] = field(default_factory=list)
    payload: bytes | None = None
    frames: list[Frame] = field(default_factory=list)

    def build(self):
        """The protobuf message the field lines describe."""
        cls = getattr(pb, self.message)
        msg = cls()
        for name, values in self.fields:
            fd = cls.DESCRIPTOR.fields_by_name.get(name)
            if fd is None:
                raise ValueError(f"{self.path.name}: {self.message} has no field {name!r}")
            repeated = _is_repeated(fd)
            if fd.type == FieldDescriptor.TYPE_MESSAGE:
                target = getattr(msg, name)
                for pair in values:
                    pid, val = pair.split(":")
                    target.add(id=int(pid), value=float(val))
            elif repeated:
                getattr(msg, name).extend(_scalar(fd, v) for v in values)
            else:
                if len(values) != 1:
                    raise ValueError(f"{self.path.name}: field {name} takes one value")
                setattr(msg, name, _scalar(fd, values[0]))
        return msg

    def can_id(self, msg) -> int:
        kind = kind_of(msg)
        prio = DEFAULT_PRIORITY[kind] if self.priority is None else self.priority
        return make_id(kind, self.source, self.destination, prio)

    def expected(self) -> tuple[bytes, list[Frame]]:
        """Payload and frames computed from the fields."""
        msg = self.build()
        payload = encode(msg)
        return payload, split_transfer(self.can_id(msg), self.transfer_id, payload)


def _scalar(fd: FieldDescriptor, text: str):
    if fd.type in (FieldDescriptor.TYPE_FLOAT, FieldDescriptor.TYPE_DOUBLE):
        return float(text)
    if fd.type == FieldDescriptor.TYPE_BOOL:
        if text not in ("true", "false"):
            raise ValueError(f"bool must be true/false, not {text!r}")
        return text == "true"
    if fd.type == FieldDescriptor.TYPE_STRING:
        return text
    return int(text, 0)


def _strip_comment(line: str) -> str:
    """Drops a `#` comment that is not inside double quotes."""
    quoted = False
    for i, ch in enumerate(line):
        if ch == '"':
            quoted = not quoted
        elif ch == "#" and not quoted:
            return line[:i]
    return line


def _split_values(rest: str) -> list[str]:
    rest = rest.strip()
    if rest.startswith('"'):
        end = rest.rfind('"')
        if end <= 0:
            raise ValueError(f"unterminated string: {rest}")
        return [rest[1:end]]
    return rest.split()


def parse(path: Path) -> Vector:
    v = Vector(path=Path(path))
    for lineno, raw in enumerate(Path(path).read_text().splitlines(), 1):
        line = _strip_comment(raw).strip()
        if not line:
            continue
        word, _, rest = line.partition(" ")
        try:
            if word == "message":
                v.message = rest.strip()
            elif word in ("source", "destination", "priority", "transfer_id"):
                setattr(v, word, int(rest, 0))
            elif word == "field":
                name, _, values = rest.strip().partition(" ")
                v.fields.append((name, _split_values(values)))
            elif word == "payload":
                v.payload = b"" if rest.strip() == "-" else bytes.fromhex(rest.strip())
            elif word == "frame":
                fid, data = rest.split()
                v.frames.append(Frame(int(fid, 16), bytes.fromhex(data)))
            else:
                raise ValueError(f"unknown statement {word!r}")
        except ValueError as e:
            raise ValueError(f"{path}:{lineno}: {e}") from None
    if not v.message:
        raise ValueError(f"{path}: no message line")
    return v


def load_all(directory: Path = VECTOR_DIR) -> list[Vector]:
    return [parse(p) for p in sorted(Path(directory).glob("*.vec"))]


# ------------------------------------------------------- receive-side vectors

# decode_errors and range_errors are counted by decode_transfer(), above the
# reassembler, so receive-side vectors leave them out.
RX_COUNTERS = tuple(f.name for f in fields(RxCounters) if f.name not in ("decode_errors", "range_errors"))
RX_MAX_SLOTS = 16  # the C++ runner's slot array
U32_MAX = 0xFFFFFFFF  # timestamps are the caller's 32-bit milliseconds
RX_MAX_FRAME_DATA = 64  # lengths no classic CAN controller produces can still be stated
KIND_NAMES = {MESSAGE_CLASSES[k].DESCRIPTOR.name: k for k in Kind}
_NUMBER = re.compile(r"0x[0-9a-fA-F]{1,8}|[0-9]{1,10}")
_HEX = re.compile(r"(?:[0-9a-fA-F]{2})*")


@dataclass(frozen=True)
class RxExpected:
    """A transfer the frame just before must complete."""

    kind: Kind
    source: int
    destination: int
    transfer_id: int
    timestamp_ms: int
    payload: bytes


@dataclass
class RxStep:
    """One `frame`, `expire` or `counters` statement, in file order."""

    line: int
    op: str
    t_ms: int = 0
    frame: Frame | None = None
    delivers: RxExpected | None = None
    counters: dict[str, int] | None = None


@dataclass
class RxVector:
    path: Path
    slots: int = 4
    timeout_ms: int = DEFAULT_TRANSFER_TIMEOUT_MS
    local: int = 0
    promiscuous: bool = False
    steps: list[RxStep] = field(default_factory=list)


def _number(text: str, lo: int, hi: int, what: str) -> int:
    """Decimal or 0x-hex, nothing else (no sign, no underscores), in lo..hi."""
    if not _NUMBER.fullmatch(text):
        raise ValueError(f"{what}: {text!r} is not a number")
    value = int(text, 16) if text.startswith("0x") else int(text)
    if not lo <= value <= hi:
        raise ValueError(f"{what}: {value} outside {lo}..{hi}")
    return value


def _hex_bytes(text: str, limit: int, what: str) -> bytes:
    if text == "-":
        return b""
    if not _HEX.fullmatch(text) or len(text) // 2 > limit:
        raise ValueError(f"{what}: {text!r} is not hex of at most {limit} bytes")
    return bytes.fromhex(text)


def _args(rest: list[str], n: int, word: str) -> list[str]:
    if len(rest) != n:
        raise ValueError(f"{word} takes {n} values, got {len(rest)}")
    return rest


def _counters(rest: list[str]) -> dict[str, int]:
    out: dict[str, int] = {}
    for item in rest:
        name, sep, value = item.partition("=")
        if not sep or name not in RX_COUNTERS:
            raise ValueError(f"counters: {item!r} is not <counter>=<n> (counters: {' '.join(RX_COUNTERS)})")
        if name in out:
            raise ValueError(f"counters: {name} twice")
        out[name] = _number(value, 0, 0xFFFFFFFF, name)
    missing = [n for n in RX_COUNTERS if n not in out]
    if missing:
        raise ValueError(f"counters: every counter must be stated, missing {' '.join(missing)}")
    return out


def parse_rx(path: Path) -> RxVector:
    """Reads one .rxvec file; raises ValueError naming the file and line."""
    v = RxVector(path=Path(path))
    seen: set[str] = set()
    for lineno, raw in enumerate(Path(path).read_text().splitlines(), 1):
        words = _strip_comment(raw).split()
        if not words:
            continue
        word, rest = words[0], words[1:]
        try:
            if word in ("slots", "timeout_ms", "local", "promiscuous"):
                if v.steps:
                    raise ValueError(f"{word} must come before the first frame")
                if word in seen:
                    raise ValueError(f"{word} twice")
                seen.add(word)
                if word == "promiscuous":
                    _args(rest, 0, word)
                    v.promiscuous = True
                else:
                    (text,) = _args(rest, 1, word)
                    hi = {"slots": RX_MAX_SLOTS, "timeout_ms": U32_MAX, "local": 127}[word]
                    setattr(v, word, _number(text, 0 if word == "local" else 1, hi, word))
            elif word == "frame":
                t, fid, data = _args(rest, 3, word)
                if not re.fullmatch(r"[0-9a-fA-F]{1,8}", fid):
                    raise ValueError(f"frame id {fid!r} is not hex of at most 8 digits")
                v.steps.append(
                    RxStep(
                        lineno,
                        word,
                        _number(t, 0, U32_MAX, "t_ms"),
                        frame=Frame(int(fid, 16), _hex_bytes(data, RX_MAX_FRAME_DATA, "frame data")),
                    )
                )
            elif word == "transfer":
                if not v.steps or v.steps[-1].op != "frame" or v.steps[-1].delivers is not None:
                    raise ValueError("transfer must follow the frame that completes it")
                kind, src, dst, tid, t, payload = _args(rest, 6, word)
                if kind not in KIND_NAMES:
                    raise ValueError(f"unknown kind {kind!r} (one of {' '.join(KIND_NAMES)})")
                v.steps[-1].delivers = RxExpected(
                    KIND_NAMES[kind],
                    _number(src, 1, 127, "source"),
                    _number(dst, 0, 127, "destination"),
                    _number(tid, 0, 31, "transfer id"),
                    _number(t, 0, U32_MAX, "t_ms"),
                    _hex_bytes(payload, 384, "payload"),
                )
            elif word == "expire":
                (t,) = _args(rest, 1, word)
                v.steps.append(RxStep(lineno, word, _number(t, 0, U32_MAX, "t_ms")))
            elif word == "counters":
                v.steps.append(RxStep(lineno, word, counters=_counters(rest)))
            else:
                raise ValueError(f"unknown statement {word!r}")
        except ValueError as e:
            raise ValueError(f"{path}:{lineno}: {e}") from None
    if not any(s.op == "frame" for s in v.steps):
        raise ValueError(f"{path}: no frame")
    if v.steps[-1].op != "counters":
        raise ValueError(f"{path}: must end with a counters line (the final value of every counter)")
    return v


def rx_vector_paths(directory: Path = RX_VECTOR_DIR) -> list[Path]:
    return sorted(Path(directory).glob("*.rxvec"))


def rewrite(v: Vector) -> str:
    """File text with payload/frame lines recomputed from the fields."""
    payload, frames = v.expected()
    kept = [ln for ln in v.path.read_text().splitlines() if not ln.startswith("payload") and not ln.startswith("frame")]
    while kept and not kept[-1].strip():
        kept.pop()
    kept.append(f"payload {payload.hex() if payload else '-'}")
    kept += [f"frame {f.id:08x} {f.data.hex()}" for f in frames]
    return "\n".join(kept) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="rewrite payload/frame lines from the fields")
    ap.add_argument("--dir", type=Path, default=VECTOR_DIR)
    args = ap.parse_args(argv)
    bad = 0
    for v in load_all(args.dir):
        text = rewrite(v)
        if args.write:
            v.path.write_text(text)
            print(f"wrote {v.path.name}")
        elif text != v.path.read_text():
            print(f"{v.path.name}: payload/frames differ from the fields", file=sys.stderr)
            bad += 1
    for path in rx_vector_paths(args.dir / "rx"):
        try:
            parse_rx(path)
        except ValueError as e:  # the rx vectors' expectations are hand-written: only their form is checked here
            print(e, file=sys.stderr)
            bad += 1
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
