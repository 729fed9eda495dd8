"""Strict JSON and the human-readable ``name  value  unit`` tables every command prints.

``--json`` output is exactly one JSON object with NaN and infinities written as
``null`` (never the non-standard ``NaN`` token) and numpy values made plain; the
tables state each value's unit from its key's suffix (``_m`` metres, ``_deg``
degrees, …).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import IO, Any


def json_ready(value: Any) -> Any:
    """``value`` with NaN/inf floats replaced by None and numpy scalars/arrays made plain, recursively."""
    if isinstance(value, Mapping):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    if hasattr(value, "tolist"):  # numpy scalar or array
        return json_ready(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def dumps_json(value: Any, indent: int | None = None) -> str:
    """Strict JSON text of ``value`` (NaN → null; never the non-standard ``NaN`` token)."""
    return json.dumps(json_ready(value), indent=indent, allow_nan=False)


_UNITS = (("_per_s", "1/s"), ("_mps", "m/s"), ("_deg", "deg"), ("_m", "m"), ("_s", "s"), ("_j", "J"))


def unit_of(key: str) -> str:
    """The unit a key's name states (``_m`` metres, ``_us_`` microseconds, …), or ``""``."""
    if "_us_" in key:
        return "µs"
    return next((unit for suffix, unit in _UNITS if key.endswith(suffix)), "")


def format_value(value: object) -> str:
    """A metric value for the human-readable tables."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return "n/a" if not math.isfinite(value) else f"{value:.4g}"
    if isinstance(value, list | tuple):
        return "(" + ", ".join(format_value(v) for v in value) + ")"
    return str(value)


def format_table(values: Mapping[str, object], first: Sequence[str] = ()) -> str:
    """``name  value  unit`` lines: the keys of ``first`` in that order, then the others."""
    keys = [k for k in first if k in values] + [k for k in values if k not in first]
    width = max((len(k) for k in keys), default=0)
    lines = []
    for key in keys:
        lines.append(f"{key:<{width}}  {format_value(values[key]):>10}  {unit_of(key)}".rstrip())
    return "\n".join(lines)


def emit(values: Mapping[str, object], as_json: bool, out: IO[str], first: Sequence[str] = ()) -> None:
    """Print ``values`` to ``out``: one JSON object, or the table with the keys of ``first`` first."""
    print(dumps_json(values) if as_json else format_table(values, first), file=out)
