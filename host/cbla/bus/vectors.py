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
frame lines of every file from its fields.
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from pathlib import Path

from google.protobuf.descriptor import FieldDescriptor

from .ids import DEFAULT_PRIORITY, make_id
from .messages import _is_repeated, encode, kind_of
from .proto import PROTO_DIR, pb
from .transfer import Frame, split_transfer

VECTOR_DIR = PROTO_DIR / "vectors"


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


def rewrite(v: Vector) -> str:
    """File text with payload/frame lines recomputed from the fields."""
    payload, frames = v.expected()
    kept = [ln for ln in v.path.read_text().splitlines()
            if not ln.startswith("payload") and not ln.startswith("frame")]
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
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
