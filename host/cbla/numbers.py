"""Strict number parsing for command-line and file values: decimal only (no
hex, no underscores, no surrounding blanks, no inf/nan), whole numbers for
integers. Python's int()/float() accept all of those; a typo must not pass."""

from __future__ import annotations

import math
import re

_INTEGER = re.compile(r"[0-9]+")
_DECIMAL = re.compile(r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?")


def decimal_int(text: str) -> int:
    """A non-negative decimal integer; ValueError for anything else."""
    if not isinstance(text, str) or not _INTEGER.fullmatch(text):
        raise ValueError(f"not a decimal integer: {text!r}")
    return int(text)


def decimal_float(text: str) -> float:
    """A finite decimal number; ValueError for anything else."""
    if not isinstance(text, str) or not _DECIMAL.fullmatch(text):
        raise ValueError(f"not a decimal number: {text!r}")
    v = float(text)
    if not math.isfinite(v):
        raise ValueError(f"out of range: {text!r}")
    return v
