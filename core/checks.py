"""Checks of single input fields (JSON files, command-line values): type and range, or FieldError.

Each message names the field; callers put the file in front. A bool is never a
number here, and 3.7 is never silently the integer 3.
"""
from __future__ import annotations

import math

from .errors import ChoreoError

# the ranges every input of the engine shares
BEATS_PER_BAR = (1, 16)
BPM = (20.0, 400.0)
TEMPO_FACTOR = (0.25, 4.0)


class FieldError(ChoreoError):
    """One field of an input that has the wrong type or is out of range."""


def integer(value, field: str, lo: int | None = None, hi: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or isinstance(value, float) and not value.is_integer():
        raise FieldError(f"field '{field}' must be an integer, not {value!r}")
    return int(_within(int(value), field, lo, hi))


def number(value, field: str, lo: float | None = None, hi: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise FieldError(f"field '{field}' must be a finite number, not {value!r}")
    return float(_within(float(value), field, lo, hi))


def _within(value, field: str, lo, hi):
    if lo is not None and value < lo or hi is not None and value > hi:
        raise FieldError(f"field '{field}' is {value}, outside {lo}..{hi}")
    return value


def string_map(value, field: str) -> dict[str, str]:
    """An object whose values are strings (numbers are accepted and become strings)."""
    if not isinstance(value, dict):
        raise FieldError(f"field '{field}' must be an object, not {type(value).__name__}")
    out = {}
    for k, v in value.items():
        if isinstance(v, bool) or not isinstance(v, (str, int, float)):
            raise FieldError(f"field '{field}.{k}' must be a string, not {v!r}")
        out[str(k)] = str(v)
    return out


def string_list(value, field: str) -> list[str]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise FieldError(f"field '{field}' must be a list of strings")
    return list(value)
