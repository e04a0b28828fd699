"""JSON-ready copies of result dicts, and reading them back: numpy scalars and arrays to Python numbers and lists, paths
to strings, non-finite floats to the strings "inf", "-inf", "nan" (JSON has no such numbers, and
a margin of "inf" — no crossover — is information, not a missing value)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np


def json_ready(obj):
    """A copy of ``obj`` (dicts, lists, tuples, numbers, arrays, paths) that ``json.dumps`` takes."""
    if isinstance(obj, dict):
        return {str(k): json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_ready(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_ready(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    if isinstance(obj, Path):
        return str(obj)
    return obj


def nested_get(d, *keys):
    """``d[k1][k2]...`` of a JSON-read result, or None where a level is missing or not a dict."""
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d
