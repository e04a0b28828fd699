"""Experiment protocols: what the brain is asked (S_P targets, noise) and for how long.

The protocol is data (``models/protocols/*.toml``); this module validates it and expands it into
a schedule of presentations. Training (notes §3.8): random joint-space targets, each held
``presentation_s``; center-out (paper "Center-out reaching 1"): center and a peripheral target
alternate every ``hold_s``, each of the ``targets`` peripheral targets ``repetitions`` times in
random order.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .paths import MODELS_DIR
from .plant import forward_kinematics

DEFAULT_PROTOCOL = MODELS_DIR / "protocols" / "paper.toml"


class ProtocolError(ValueError):
    """A protocol file or override is malformed; the message names the file, key and value."""


@dataclass(frozen=True)
class Protocol:
    """Validated protocol parameters (see ``models/protocols/paper.toml`` for their meaning)."""

    training_targets: int = 16
    training_presentation_s: float = 40.0
    shoulder_range: tuple[float, float] = (-0.09, 0.81)
    elbow_range: tuple[float, float] = (0.42, 2.52)
    center: tuple[float, float] = (0.3, 0.3)
    center_out_radius: float = 0.1
    center_out_targets: int = 8
    center_out_repetitions: int = 6
    center_out_hold_s: float = 5.0
    center_out_noise: bool = False
    sample_every: int = 1
    flush_every_s: float = 20.0
    source: str = field(default="", compare=False)

    @property
    def duration_s(self) -> float:
        """Total simulated time of the schedule."""
        return (self.training_targets * self.training_presentation_s
                + 2 * self.center_out_targets * self.center_out_repetitions * self.center_out_hold_s)


# (section, key) -> (Protocol field, type, check, description of the valid range)
_SCHEMA = {
    ("training", "targets"): ("training_targets", int, lambda v: v >= 0, "an integer >= 0"),
    ("training", "presentation_s"): ("training_presentation_s", float, lambda v: v > 0, "> 0"),
    ("training", "shoulder_range"): ("shoulder_range", "range", None, "[low, high] with low < high"),
    ("training", "elbow_range"): ("elbow_range", "range", None, "[low, high] with low < high"),
    ("center_out", "center"): ("center", "point", None, "[x, y]"),
    ("center_out", "radius"): ("center_out_radius", float, lambda v: 0 < v < 0.6, "in (0, 0.6) m"),
    ("center_out", "targets"): ("center_out_targets", int, lambda v: v >= 1, "an integer >= 1"),
    ("center_out", "repetitions"): ("center_out_repetitions", int, lambda v: v >= 0, "an integer >= 0"),
    ("center_out", "hold_s"): ("center_out_hold_s", float, lambda v: v > 0, "> 0"),
    ("center_out", "noise"): ("center_out_noise", bool, None, "true or false"),
    ("record", "sample_every"): ("sample_every", int, lambda v: v >= 1, "an integer >= 1"),
    ("record", "flush_every_s"): ("flush_every_s", float, lambda v: v > 0, "> 0"),
}


def _coerce(where: str, value, kind, check, hint):
    if kind is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif kind is float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        value = float(value) if ok else value
    elif kind is bool:
        ok = isinstance(value, bool)
    else:  # "range" or "point": two finite numbers
        ok = (isinstance(value, (list, tuple)) and len(value) == 2
              and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                      for x in value))
        if ok:
            value = (float(value[0]), float(value[1]))
            if kind == "range":
                ok = value[0] < value[1]
    if ok and check is not None:
        ok = check(value)
    if not ok:
        raise ProtocolError(f"{where}: invalid value {value!r} (expected {hint})")
    return value


def load_protocol(path: str | Path | None = None, **overrides) -> Protocol:
    """Read and validate a protocol TOML file, then apply keyword overrides (Protocol fields).

    Unknown sections or keys, wrong types and out-of-range values raise ProtocolError naming the
    file, the key and the value.
    """
    path = Path(path) if path is not None else DEFAULT_PROTOCOL
    try:
        text = path.read_text()
    except OSError as exc:
        raise ProtocolError(f"cannot read protocol file {path}: {exc.strerror}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProtocolError(f"{path}: not valid TOML: {exc}") from None
    values = {}
    for section, table in data.items():
        if not isinstance(table, dict):
            raise ProtocolError(f"{path}: top-level key '{section}' must be a table [{section}]")
        for key, value in table.items():
            spec = _SCHEMA.get((section, key))
            if spec is None:
                known = sorted(f"{s}.{k}" for s, k in _SCHEMA)
                raise ProtocolError(f"{path}: unknown key '{section}.{key}' (known: {', '.join(known)})")
            name, kind, check, hint = spec
            values[name] = _coerce(f"{path}: key '{section}.{key}'", value, kind, check, hint)
    protocol = Protocol(source=text, **values)
    if overrides:
        checked = {}
        by_field = {spec[0]: spec for spec in _SCHEMA.values()}
        for name, value in overrides.items():
            if name not in by_field:
                raise ProtocolError(f"unknown protocol override '{name}'")
            _, kind, check, hint = by_field[name]
            checked[name] = _coerce(f"protocol override '{name}'", value, kind, check, hint)
        protocol = replace(protocol, **checked)
    return protocol


@dataclass(frozen=True)
class Presentation:
    """One S_P target held for ``duration_s``: phase is 'train', 'center' or 'target'."""

    index: int
    phase: str
    duration_s: float
    target_xy: tuple[float, float]
    target_id: int


def center_out_targets(protocol: Protocol) -> list[tuple[float, float]]:
    """Peripheral targets on the circle of ``radius`` around ``center``, starting at 0 rad."""
    cx, cy = protocol.center
    n = protocol.center_out_targets
    return [(cx + protocol.center_out_radius * math.cos(2 * math.pi * k / n),
             cy + protocol.center_out_radius * math.sin(2 * math.pi * k / n)) for k in range(n)]


def build_schedule(protocol: Protocol, rng: np.random.Generator,
                   link_lengths: tuple[float, float] = (0.3, 0.3)) -> list[Presentation]:
    """Expand a protocol into its presentations: training, then center-out (notes §3.8).

    Training targets: joint angles uniform in ``shoulder_range`` x ``elbow_range``, hand position
    by forward kinematics (target_id = -1). Center-out: a random permutation of
    ``targets * repetitions`` reaches, each preceded by a center presentation (target_id of the
    center = -2).
    """
    schedule: list[Presentation] = []
    for _ in range(protocol.training_targets):
        q1 = rng.uniform(*protocol.shoulder_range)
        q2 = rng.uniform(*protocol.elbow_range)
        schedule.append(Presentation(len(schedule), "train", protocol.training_presentation_s,
                                     forward_kinematics(q1, q2, *link_lengths), -1))
    peripheral = center_out_targets(protocol)
    order = rng.permutation(protocol.center_out_targets * protocol.center_out_repetitions)
    for k in order % protocol.center_out_targets:
        schedule.append(Presentation(len(schedule), "center", protocol.center_out_hold_s,
                                     tuple(protocol.center), -2))
        schedule.append(Presentation(len(schedule), "target", protocol.center_out_hold_s,
                                     peripheral[int(k)], int(k)))
    return schedule
