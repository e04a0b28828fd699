"""Experiment protocols: what the brain is asked (S_P targets, noise), what the plant is told
(masses) and for how long.

The protocol is data (``models/protocols/*.toml``); this module validates it and expands it into
a schedule of presentations, stage by stage, all in one continuous simulation:

* ``training`` (notes §3.8): random joint-space targets, each held ``presentation_s``;
* ``center_out`` (paper "Center-out reaching 1"): center and a peripheral target alternate every
  ``hold_s``, each of the ``targets`` peripheral targets ``repetitions`` times in random order;
* ``drift`` (paper "Center-out reaching 2", PD drift): further center-out reaches to a new set of
  ``drift.targets`` targets on the same circle, ``drift.repetitions`` times each, noise off;
* ``light`` and ``heavy`` (paper "The effect of changing the mass"): the plant parameters of
  ``mass_change.light`` (then ``.heavy``) are set at the stage's first presentation, then the
  center-out reaches again.

``training`` and ``center_out`` always come first (they are what ``cosim run`` does); the other
stages are optional and keep the order of ``STAGES``. The ``direction_fields`` section holds the
isolated-cord experiment's grid and stimulus (``cosim.study.direction_fields``).
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from brain.config import is_finite_number

from ..paths import MODELS_DIR
from .plant import forward_kinematics

DEFAULT_PROTOCOL = MODELS_DIR / "protocols" / "paper.toml"

STAGES = ("training", "center_out", "drift", "light", "heavy")
"""Every stage a schedule can hold, in the order they run."""
DEFAULT_STAGES = ("training", "center_out")
"""What ``cosim run`` does."""
PAPER_STAGES = ("training", "center_out", "drift")
"""One (configuration, seed) trial of ``cosim paper``."""
MASS_STAGES = ("training", "center_out", "light", "heavy")
"""The mass-change trial of ``cosim paper`` (one per configuration)."""


COMPRESSIONS = ("none", "gzip", "lzf")
"""``[record] compression``: the HDF5 filter of run.h5's data sets (with shuffle)."""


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
    drift_targets: int = 10
    drift_repetitions: int = 4
    drift_hold_s: float = 5.0
    drift_noise: bool = False
    mass_light: tuple[tuple[str, float], ...] = (("m_upper", 0.8), ("m_fore", 0.8))
    mass_heavy: tuple[tuple[str, float], ...] = (("m_upper", 1.2), ("m_fore", 1.2))
    fields_shoulder_range: tuple[float, float] = (-0.1, 0.8)
    fields_elbow_range: tuple[float, float] = (0.2, 2.3)
    fields_grid_points: int = 5
    fields_duration_s: float = 2.0
    fields_e_amp: float = 5.0
    fields_i_amp: float = 2.0
    fields_stimulus_delay_s: float = 0.01
    fields_bootstrap_iterations: int = 400
    fields_bootstrap_level: float = 0.01
    sample_every: int = 1
    weights_every_s: float = 0.5
    flush_every_s: float = 20.0
    checkpoint_every_wall_s: float = 2.0
    compression: str = "gzip"
    compression_level: int = 1
    source: str = field(default="", compare=False)

    @property
    def duration_s(self) -> float:
        """Simulated time of the default schedule (training and center-out)."""
        return self.stages_duration_s(DEFAULT_STAGES)

    def stage_duration_s(self, stage: str) -> float:
        """Simulated time of one stage (center and target presentations both counted)."""
        if stage == "training":
            return self.training_targets * self.training_presentation_s
        if stage in ("center_out", "light", "heavy"):
            return 2 * self.center_out_targets * self.center_out_repetitions * self.center_out_hold_s
        if stage == "drift":
            return 2 * self.drift_targets * self.drift_repetitions * self.drift_hold_s
        raise ProtocolError(f"unknown stage {stage!r} (known: {', '.join(STAGES)})")

    def stages_duration_s(self, stages) -> float:
        """Simulated time of a schedule made of ``stages``."""
        return sum(self.stage_duration_s(stage) for stage in check_stages(stages))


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
    ("drift", "targets"): ("drift_targets", int, lambda v: v >= 3, "an integer >= 3"),
    ("drift", "repetitions"): ("drift_repetitions", int, lambda v: v >= 1, "an integer >= 1"),
    ("drift", "hold_s"): ("drift_hold_s", float, lambda v: v > 0, "> 0"),
    ("drift", "noise"): ("drift_noise", bool, None, "true or false"),
    ("mass_change", "light"): ("mass_light", "parameters", None,
                               "a table of FMU parameter names and values > 0"),
    ("mass_change", "heavy"): ("mass_heavy", "parameters", None,
                               "a table of FMU parameter names and values > 0"),
    ("direction_fields", "shoulder_range"): ("fields_shoulder_range", "range", None,
                                             "[low, high] with low < high"),
    ("direction_fields", "elbow_range"): ("fields_elbow_range", "range", None,
                                          "[low, high] with low < high"),
    ("direction_fields", "grid_points"): ("fields_grid_points", int, lambda v: v >= 2,
                                          "an integer >= 2"),
    ("direction_fields", "duration_s"): ("fields_duration_s", float, lambda v: v > 0, "> 0"),
    ("direction_fields", "e_amp"): ("fields_e_amp", float, lambda v: v >= 0, ">= 0"),
    ("direction_fields", "i_amp"): ("fields_i_amp", float, lambda v: v >= 0, ">= 0"),
    ("direction_fields", "stimulus_delay_s"): ("fields_stimulus_delay_s", float, lambda v: v > 0,
                                               "> 0"),
    ("direction_fields", "bootstrap_iterations"): ("fields_bootstrap_iterations", int,
                                                   lambda v: v >= 1, "an integer >= 1"),
    ("direction_fields", "bootstrap_level"): ("fields_bootstrap_level", float,
                                              lambda v: 0 < v < 1, "in (0, 1)"),
    ("record", "sample_every"): ("sample_every", int, lambda v: v >= 1, "an integer >= 1"),
    ("record", "weights_every_s"): ("weights_every_s", float, lambda v: v > 0, "> 0"),
    ("record", "flush_every_s"): ("flush_every_s", float, lambda v: v > 0, "> 0"),
    ("record", "checkpoint_every_wall_s"): ("checkpoint_every_wall_s", float, lambda v: v >= 0,
                                            ">= 0 (0: at every flush)"),
    ("record", "compression"): ("compression", str, lambda v: v in COMPRESSIONS,
                                " or ".join(repr(c) for c in COMPRESSIONS)),
    ("record", "compression_level"): ("compression_level", int, lambda v: 0 <= v <= 9,
                                      "an integer from 0 to 9 (gzip's level)"),
}


def _coerce(where: str, value, kind, check, hint):
    if kind is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
        if ok and not -2 ** 63 <= value < 2 ** 63:     # TOML's integers are 64-bit; tomllib reads any size
            ok, hint = False, f"{hint}, within TOML's 64-bit range"
    elif kind is float:
        ok = is_finite_number(value)
        value = float(value) if ok else value
    elif kind is bool:
        ok = isinstance(value, bool)
    elif kind is str:
        ok = isinstance(value, str)
    elif kind == "parameters":  # FMU parameter name -> positive finite number
        items = list(value.items()) if isinstance(value, dict) else (
            list(value) if isinstance(value, (list, tuple)) else None)
        ok = bool(items) and all(
            isinstance(pair, (list, tuple)) and len(pair) == 2 and isinstance(pair[0], str)
            and pair[0] and is_finite_number(pair[1]) and pair[1] > 0 for pair in items)
        if ok:
            value = tuple((str(name), float(v)) for name, v in items)
    else:  # "range" or "point": two finite numbers
        ok = (isinstance(value, (list, tuple)) and len(value) == 2
              and all(is_finite_number(x) for x in value))
        if ok:
            value = (float(value[0]), float(value[1]))
            if kind == "range":
                ok = value[0] < value[1]
    if ok and check is not None:
        ok = check(value)
    if not ok:
        raise ProtocolError(f"{where}: invalid value {value!r} (expected {hint})")
    return value


def read_toml(path: Path, error: type[Exception], what: str) -> tuple[str, dict]:
    """The text of the TOML file ``path`` and its tables; ``error`` (one line naming the file)
    when it cannot be read, is not UTF-8 or is not TOML. The protocol and tune-space loaders'."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise error(f"cannot read the {what} {path}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text (byte {exc.start})") from None
    try:
        return text, tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None


def load_protocol(path: str | Path | None = None, **overrides) -> Protocol:
    """Read and validate a protocol TOML file, then apply keyword overrides (Protocol fields).

    Unknown sections or keys, wrong types and out-of-range values raise ProtocolError naming the
    file, the key and the value.
    """
    path = Path(path) if path is not None else DEFAULT_PROTOCOL
    text, data = read_toml(path, ProtocolError, "protocol file")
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
    """One S_P target held for ``duration_s``.

    ``phase`` is 'train', 'center' or 'target' (what the results file records); ``stage`` is
    the part of the protocol it belongs to (one of ``STAGES``: 'training', 'center_out', 'drift',
    'light', 'heavy'). ``noise``: exploration noise on during this presentation.
    ``plant_parameters``: FMU parameters set when it starts (the mass change), as (name, value)
    pairs; empty for most presentations.
    """

    index: int
    phase: str
    duration_s: float
    target_xy: tuple[float, float]
    target_id: int
    stage: str = "training"
    noise: bool = True
    plant_parameters: tuple[tuple[str, float], ...] = ()


def circle_targets(center, radius: float, n: int) -> list[tuple[float, float]]:
    """``n`` targets on the circle of ``radius`` around ``center``, target k at 2 pi k / n."""
    cx, cy = center
    return [(cx + radius * math.cos(2 * math.pi * k / n), cy + radius * math.sin(2 * math.pi * k / n))
            for k in range(n)]


def center_out_targets(protocol: Protocol) -> list[tuple[float, float]]:
    """Peripheral targets on the circle of ``radius`` around ``center``, starting at 0 rad."""
    return circle_targets(protocol.center, protocol.center_out_radius, protocol.center_out_targets)


def drift_targets(protocol: Protocol) -> list[tuple[float, float]]:
    """The PD-drift stage's ``drift.targets`` targets, on the center-out circle from 0 rad."""
    return circle_targets(protocol.center, protocol.center_out_radius, protocol.drift_targets)


def check_stages(stages) -> tuple[str, ...]:
    """Validate a stage list: 'training' and 'center_out' first, then any of 'drift', 'light',
    'heavy' in that order, each at most once."""
    stages = tuple(stages)
    unknown = [s for s in stages if s not in STAGES]
    if unknown:
        raise ProtocolError(f"unknown stage(s) {unknown} (known: {', '.join(STAGES)})")
    if stages[:2] != DEFAULT_STAGES or len(set(stages)) != len(stages) or \
            list(stages) != sorted(stages, key=STAGES.index):
        raise ProtocolError(f"stages {list(stages)} must start with 'training', 'center_out' and "
                            f"keep the order {', '.join(STAGES)} without repeats")
    return stages


def build_schedule(protocol: Protocol, rng: np.random.Generator,
                   link_lengths: tuple[float, float] = (0.3, 0.3),
                   stages=DEFAULT_STAGES) -> list[Presentation]:
    """Expand a protocol into its presentations, stage by stage (notes §3.8).

    Training targets: joint angles uniform in ``shoulder_range`` x ``elbow_range``, hand position
    by forward kinematics (target_id = -1). Center-out, and each later stage: a random
    permutation of ``targets * repetitions`` reaches, each preceded by a center presentation
    (target_id of the center = -2). The draws are made stage after stage from ``rng``, so
    adding stages leaves the training and center-out schedule unchanged.
    """
    stages = check_stages(stages)
    schedule: list[Presentation] = []
    for _ in range(protocol.training_targets):
        q1 = rng.uniform(*protocol.shoulder_range)
        q2 = rng.uniform(*protocol.elbow_range)
        schedule.append(Presentation(len(schedule), "train", protocol.training_presentation_s,
                                     forward_kinematics(q1, q2, *link_lengths), -1,
                                     stage="training", noise=True))
    for stage in stages[1:]:
        if stage == "drift":
            peripheral, repetitions, hold, noise = (drift_targets(protocol),
                                                    protocol.drift_repetitions,
                                                    protocol.drift_hold_s, protocol.drift_noise)
        else:
            peripheral, repetitions, hold, noise = (center_out_targets(protocol),
                                                    protocol.center_out_repetitions,
                                                    protocol.center_out_hold_s,
                                                    protocol.center_out_noise)
        changes = {"light": protocol.mass_light, "heavy": protocol.mass_heavy}.get(stage, ())
        order = rng.permutation(len(peripheral) * repetitions)
        for k in order % len(peripheral):
            schedule.append(Presentation(len(schedule), "center", hold, tuple(protocol.center), -2,
                                         stage=stage, noise=noise, plant_parameters=changes))
            changes = ()
            schedule.append(Presentation(len(schedule), "target", hold, peripheral[int(k)], int(k),
                                         stage=stage, noise=noise))
    return schedule
