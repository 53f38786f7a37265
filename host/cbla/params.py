"""Engine parameters: names, ids, types and ranges, as the boards have them.

The table is generated from proto/cbla.proto (tools/gen_wire_tables.py) into
cbla.bus.wire_tables, the same schema the engine's cbla/param_ids.h comes
from. The board range-checks every value itself and answers with a reason;
the host checks types only (a whole number where one is needed), so what a
board says about a value is what the user sees.
"""

from __future__ import annotations

import difflib
import math

from cbla.bus.wire_tables import PARAM_ROWS, ParamRow, ParamType
from cbla.numbers import decimal_float

# id -> name, in id order.
PARAMS: dict[int, str] = {row.id: row.name for row in PARAM_ROWS}
BY_NAME: dict[str, int] = {v: k for k, v in PARAMS.items()}
ROWS: dict[str, ParamRow] = {row.name: row for row in PARAM_ROWS}
# name -> the value's unit ("steps", "counts": the node's raw sensor units), from the schema.
UNITS: dict[str, str] = {row.name: row.unit for row in PARAM_ROWS}

# Integer/bool parameters: printed without a fraction. The wire carries every
# value as float (cbla::param_get).
INTEGER_PARAMS = {row.name for row in PARAM_ROWS if row.type is ParamType.INTEGER}
BOOL_PARAMS = {row.name for row in PARAM_ROWS if row.type is ParamType.BOOL}


class ParamError(ValueError):
    pass


def did_you_mean(word: str, choices) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f"did you mean '{close[0]}'? " if close else ""


def param_id(name: str) -> int:
    key = name.strip().lower().replace("-", "_")
    if key not in BY_NAME:
        hint = did_you_mean(key, [*BY_NAME, "telemetry_decimation"])
        raise ParamError(f"unknown parameter '{name}' ({hint}known: {', '.join(PARAMS.values())})")
    return BY_NAME[key]


def param_name(pid: int) -> str:
    return PARAMS.get(int(pid), f"param_{int(pid)}")


def parse_value(name: str, text) -> float:
    """Turns a CLI/TOML/JSON value into the float the wire carries."""
    if isinstance(text, bool):
        return 1.0 if text else 0.0
    if isinstance(text, (int, float)):
        v = float(text)
    else:
        s = str(text).strip().lower()
        if name in BOOL_PARAMS:
            if s in ("true", "on", "yes", "1"):
                return 1.0
            if s in ("false", "off", "no", "0"):
                return 0.0
            raise ParamError(f"value for {name} must be true or false, got '{text}'")
        try:
            v = decimal_float(s)
        except ValueError:
            raise ParamError(f"value for {name} is not a decimal number: '{text}'") from None
    if not math.isfinite(v):
        raise ParamError(f"value for {name} is not finite: '{text}'")
    if name in BOOL_PARAMS and v not in (0.0, 1.0):
        raise ParamError(f"value for {name} must be true or false, got '{text}'")
    if name in INTEGER_PARAMS and not v.is_integer():
        raise ParamError(f"value for {name} must be a whole number, got '{text}'")
    return v


def format_value(name: str, v: float) -> str:
    if name in BOOL_PARAMS:
        return "true" if v != 0.0 else "false"
    if name in INTEGER_PARAMS and float(v).is_integer():
        return str(int(v))
    return f"{v:.7g}"


def json_value(name: str, v: float):
    """A value as JSON shows it: true/false for booleans, whole numbers for integers."""
    if name in BOOL_PARAMS:
        return v != 0.0
    if name in INTEGER_PARAMS and float(v).is_integer():
        return int(v)
    return v
