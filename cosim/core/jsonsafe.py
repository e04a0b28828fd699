"""JSON-ready copies of result dicts, and reading them back: numpy scalars and arrays to Python numbers and lists, paths
to strings, non-finite floats to the strings "inf", "-inf", "nan" (JSON has no such numbers, and
a margin of "inf" — no crossover — is information, not a missing value)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np


def json_ready(obj, *, digits: int | None = None, non_finite_as_null: bool = False):
    """A copy of ``obj`` (dicts, lists, tuples, numbers, arrays, paths) that ``json.dumps`` takes.

    ``digits``: floats rounded to that many significant digits; ``non_finite_as_null``: non-finite
    floats become None instead of their strings (the per-trial analyses, where they mean "not
    computed")."""
    def convert(value):
        if isinstance(value, dict):
            return {str(k): convert(v) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [convert(v) for v in value]
        if isinstance(value, np.ndarray):
            return convert(value.tolist())
        if isinstance(value, np.generic):
            value = value.item()
        if isinstance(value, float):
            if not math.isfinite(value):
                return None if non_finite_as_null else str(value)
            return float(f"{value:.{digits}g}") if digits is not None else value
        if isinstance(value, Path):
            return str(value)
        return value

    return convert(obj)


def json_default(value):
    """``json.dumps``'s ``default`` for the numpy values and paths a metadata dict may hold (arrays
    become lists); anything else is refused with a ``TypeError`` naming it."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"{type(value).__name__} {value!r} is not JSON-serialisable")


def nested_get(d, *keys):
    """``d[k1][k2]...`` of a JSON-read result, or None where a level is missing or not a dict."""
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d
