"""How a report writes its values: strict JSON (:func:`json_ready`), CSV cells
(:func:`csv_value`) and the short forms of the tables (intervals, verdicts, the noise floor)."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np



def json_ready(v: Any) -> Any:
    """JSON-ready copy: numpy scalars and arrays to Python, paths to str, non-finite
    floats to 'inf' / '-inf' / 'nan'."""
    if isinstance(v, Mapping):
        return {str(k): json_ready(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [json_ready(x) for x in (v.tolist() if isinstance(v, np.ndarray) else v)]
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        f = float(v)
        if math.isnan(f):
            return "nan"
        if math.isinf(f):
            return "inf" if f > 0 else "-inf"
        return f
    if isinstance(v, os.PathLike):
        return Path(v).as_posix()
    return v


def _as_float(v) -> float | None:
    if v is None:
        return None
    if isinstance(v, Mapping):
        return _as_float(v.get("value"))
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def csv_value(v) -> str:
    """A CSV cell: empty for None, floats as ``repr`` (every digit), else :func:`json_ready`'s text."""
    if v is None:
        return ""
    p = json_ready(v)
    return repr(p) if isinstance(p, float) else str(p)


def _short(x) -> str:
    f = _as_float(x)
    return format_value(x) if f is None or not math.isfinite(f) else f"{f:.3g}"


def format_value(v) -> str:
    """A number, 4 significant digits; an estimate below the noise as its upper bound."""
    if isinstance(v, Mapping) and v.get("below_noise"):
        return f"< {_short(v.get('high'))}, below the noise"
    f = _as_float(v)
    if f is None:
        return "–" if v is None else str(v)
    if math.isnan(f):
        return "nan"
    if math.isinf(f):
        return "∞" if f > 0 else "-∞"
    return f"{f:.4g}"


def format_interval(e: Mapping) -> str:
    """``[low, high]`` of an interval dict, 3 significant digits."""
    return f"[{_short(e.get('low'))}, {_short(e.get('high'))}]"


#: How a verdict other than "resolved" is marked beside a value.
VERDICT_MARKS = {"indistinguishable": "≈ truth", "unresolved": "unresolved"}


def verdict_mark(v) -> str:
    return VERDICT_MARKS.get(v.get("verdict"), "") if isinstance(v, Mapping) else ""


def within_noise(value, floor, better: str) -> bool:
    """A value not above the floor: a number at or below it, or an interval whose upper
    end is at or below the floor's (for ``better == 'higher'``: the other way round)."""
    if isinstance(value, Mapping) and isinstance(floor, Mapping):
        v, f = (_as_float(value.get("high")), _as_float(floor.get("high"))) if better == "lower" else \
               (_as_float(value.get("low")), _as_float(floor.get("low")))
    else:
        v, f = _as_float(value), _as_float(floor)
    if v is None or f is None or not (math.isfinite(v) and math.isfinite(f)):
        return False
    return v >= f if better == "higher" else v <= f


def indistinguishable_text(statistics: Mapping) -> str:
    """The stated threshold of "indistinguishable from the truth", in words."""
    return (statistics.get("indistinguishable") or {}).get("text", "a stated fraction of the signal")
