"""Engine parameter names and ids, mirrored from the firmware.

Names follow ``kTable`` in firmware/lib/cbla/src/params.cpp and ids follow
``cbla::ParamId`` in firmware/lib/cbla/include/cbla/params.h (equal to the
``ParamId`` enum of proto/cbla.proto). host/tests/test_cli_params.py parses
both C++ files so this table cannot drift from the engine's.
"""
from __future__ import annotations

import math

from cbla.numbers import decimal_float

# id -> name, in the engine's table order.
PARAMS: dict[int, str] = {
    1: "split_threshold",
    2: "split_threshold_growth",
    3: "split_error_threshold",
    4: "split_quality_threshold",
    5: "split_lock_steps",
    6: "kga_window",
    7: "kga_delay",
    8: "value_smoothing",
    9: "epsilon_max",
    10: "epsilon_min",
    11: "epsilon_value_low",
    12: "epsilon_value_high",
    13: "idle_enabled",
    14: "idle_window",
    15: "idle_enter_threshold",
    16: "idle_exit_threshold",
    17: "idle_exit_change_threshold",
    18: "idle_min_active_steps",
    19: "idle_action_probability",
    20: "ridge",
}
BY_NAME: dict[str, int] = {v: k for k, v in PARAMS.items()}

# Integer/bool parameters: printed without a fraction. The wire carries every
# value as float (cbla::param_get), the board checks wholeness itself.
INTEGER_PARAMS = {"split_lock_steps", "kga_window", "kga_delay", "idle_window", "idle_min_active_steps"}
BOOL_PARAMS = {"idle_enabled"}


class ParamError(ValueError):
    pass


def param_id(name: str) -> int:
    key = name.strip().lower().replace("-", "_")
    if key not in BY_NAME:
        raise ParamError(f"unknown parameter '{name}' (known: {', '.join(PARAMS.values())})")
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
        if name in BOOL_PARAMS and s in ("true", "on", "yes"):
            return 1.0
        if name in BOOL_PARAMS and s in ("false", "off", "no"):
            return 0.0
        try:
            v = decimal_float(s)
        except ValueError:
            raise ParamError(f"value for {name} is not a decimal number: '{text}'") from None
    if not math.isfinite(v):
        raise ParamError(f"value for {name} is not finite: '{text}'")
    if name in INTEGER_PARAMS and not v.is_integer():
        raise ParamError(f"value for {name} must be a whole number, got '{text}'")
    return v


def format_value(name: str, v: float) -> str:
    if name in BOOL_PARAMS:
        return "true" if v != 0.0 else "false"
    if name in INTEGER_PARAMS and float(v).is_integer():
        return str(int(v))
    return f"{v:.7g}"
