"""Port maps and plant validation: which FMU variables the master connects to the brain.

A port map (TOML, ``models/portmaps/*.toml``) names the FMU variables that are the brain's 6
motor inputs (α → muscle excitation), its 18 afferents (Ib, Ia, II per muscle) and, optionally,
the kinematics the metrics and figures record, the points for drawing the arm, the link lengths
that turn hand targets into joint angles, and the parameters that set the start pose. Every entry
may carry a scale and an offset. ``docs/plant_swap.md`` documents the format.

:func:`validate_plant` checks an FMU against a map before anything is instantiated and reports
every problem at once, each by name with a one-line hint; :class:`PlantValidationError` carries
the whole :class:`PlantReport`. Minor problems fmpy's modelDescription validation finds in a
third-party FMU are warnings, not refusals.
"""
from __future__ import annotations

import difflib
import tomllib
import warnings
import zipfile
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from brain.config import is_finite_number

from ..paths import MODELS_DIR

N_MUSCLES = 6
PORTMAP_DIR = MODELS_DIR / "portmaps"
DEFAULT_PORT_MAP = PORTMAP_DIR / "arm6.toml"
FORMAT_VERSION = 1


def _names(prefix: str) -> tuple[str, ...]:
    return tuple(f"{prefix}_{i}" for i in range(N_MUSCLES))


#: Motor inputs, in the order of the brain's α population.
INPUT_NAMES: tuple[str, ...] = _names("alpha")
#: Afferents in the order of the brain's A population: Ib_0..5, Ia_0..5, II_0..5.
AFFERENT_NAMES: tuple[str, ...] = _names("Ib") + _names("Ia") + _names("II")
#: Order of ``Plant.record`` (one flat float64 array per exchange, for the recorder).
RECORDED_OUTPUT_NAMES: tuple[str, ...] = (
    ("hand_x", "hand_y", "q_shoulder", "q_elbow", "qd_shoulder", "qd_elbow")
    + _names("length") + _names("velocity") + _names("tension")
)
#: Order of the points ``Plant.geometry`` reads (elbow, hand, muscle insertion points).
DRAWING_NAMES: tuple[str, ...] = (
    ("elbow_x", "elbow_y", "hand_x", "hand_y")
    + _names("prox_x") + _names("prox_y") + _names("dist_x") + _names("dist_y")
)

# section -> (key -> number of FMU variables: 1 = one name, N_MUSCLES = one per muscle), required keys
_SECTIONS: dict[str, tuple[dict[str, int], tuple[str, ...]]] = {
    "inputs": ({"alpha": N_MUSCLES}, ("alpha",)),
    "afferents": ({"Ib": N_MUSCLES, "Ia": N_MUSCLES, "II": N_MUSCLES}, ("Ib", "Ia", "II")),
    "kinematics": ({"hand_x": 1, "hand_y": 1, "q_shoulder": 1, "q_elbow": 1, "qd_shoulder": 1,
                    "qd_elbow": 1, "length": N_MUSCLES, "velocity": N_MUSCLES, "tension": N_MUSCLES}, ()),
    "drawing": ({"elbow_x": 1, "elbow_y": 1, "prox_x": N_MUSCLES, "prox_y": N_MUSCLES,
                 "dist_x": N_MUSCLES, "dist_y": N_MUSCLES}, ()),
    "geometry": ({"link_lengths": 2, "start_pose": 2}, ()),
}
_TOP_LEVEL_KEYS = ("format", "description")
# tables that are not signal sections: FMU parameters the map sets, and what `cosim calibrate` chose
_PARAMETERS = "parameters"
_CALIBRATION = "calibration"
_CALIBRATION_KEYS = ("version", "fmu_sha256", "plant_parameters", "key", "motor_factor", "balance_factors", "seconds")
_ENTRY_KEYS = ("variable", "variables", "scale", "offset")


class PlantError(Exception):
    """The plant FMU, its port map, or a call into the FMU failed; the message names the variable
    or quotes the FMU's own log."""


class PlantWarning(UserWarning):
    """A minor problem of a plant FMU or port map: the plant is used anyway."""


@dataclass(frozen=True)
class Problem:
    """One finding of :func:`validate_plant`: ``where`` names the map key or FMU part."""

    severity: str  # "error" or "warning"
    where: str
    message: str
    hint: str = ""

    def __str__(self) -> str:
        text = f"{self.severity}: {self.where}: {self.message}"
        return f"{text}\n    hint: {self.hint}" if self.hint else text


class PlantValidationError(PlantError):
    """The FMU or its port map cannot be used; ``report`` holds every problem found."""

    def __init__(self, report: PlantReport):
        self.report = report
        errors = report.errors
        super().__init__(f"{report.fmu_path} with port map {report.port_map_source}: "
                         f"{len(errors)} problem{'s' if len(errors) != 1 else ''}\n"
                         + "\n".join(str(p) for p in errors))

    def one_line(self) -> str:
        """The message in one line (the CLI's form): every problem, ``;``-separated."""
        report = self.report
        problems = "; ".join(f"{p.where}: {p.message}" + (f" (hint: {p.hint})" if p.hint else "")
                             for p in report.errors)
        return (f"{report.fmu_path} with port map {report.port_map_source}: {problems} "
                f"(`cosim validate-plant {report.fmu_path} --port-map {report.port_map_source}` "
                "lists every finding)")


@dataclass(frozen=True)
class Signal:
    """One master signal (e.g. ``Ia_3``) mapped to an FMU variable.

    Inputs: FMU value = scale * brain value + offset. Outputs: master value = scale * FMU value +
    offset. ``variable`` may be a number for a constant (link lengths only).
    """

    name: str
    variable: str | float
    scale: float = 1.0
    offset: float = 0.0
    where: str = ""

    @property
    def is_identity(self) -> bool:
        return self.scale == 1.0 and self.offset == 0.0

    @property
    def is_constant(self) -> bool:
        return not isinstance(self.variable, str)


@dataclass(frozen=True)
class PortMap:
    """A parsed port map. ``inputs`` and ``afferents`` are complete, in :data:`INPUT_NAMES` and
    :data:`AFFERENT_NAMES` order; the optional groups hold only the mapped signals."""

    source: str
    description: str
    inputs: tuple[Signal, ...]
    afferents: tuple[Signal, ...]
    kinematics: tuple[Signal, ...] = ()
    drawing: tuple[Signal, ...] = ()
    link_lengths: tuple[Signal, Signal] | None = None
    start_pose: tuple[Signal, Signal] | None = None
    #: ``[parameters]``: FMU parameters set before initialisation, under the caller's (name, value)
    parameters: tuple[tuple[str, float | bool | int], ...] = ()
    #: ``[calibration]``: what ``cosim calibrate`` wrote (``cosim.core.calibration``); empty if none
    calibration: tuple[tuple[str, object], ...] = ()

    def signals(self) -> Iterable[tuple[str, Signal]]:
        """Every mapped signal with its role (section name)."""
        for role in ("inputs", "afferents", "kinematics", "drawing"):
            for signal in getattr(self, role):
                yield role, signal
        for role in ("link_lengths", "start_pose"):
            for signal in getattr(self, role) or ():
                yield role, signal


# --- loading --------------------------------------------------------------------------------------
def _close(word: str, choices: Iterable[str]) -> str:
    match = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f"did you mean {match[0]!r}?" if match else ""


def _parse_entry(section: str, key: str, raw, count: int, problems: list[Problem],
                 allow_numbers: bool = False) -> list[tuple[str | float, float, float]] | None:
    """``raw`` (a name, a list of names, or a table with variable(s)/scale/offset) ->
    ``count`` (variable, scale, offset) triples, or None after recording its problems."""
    where = f"{section}.{key}"
    plural = count > 1
    shape = (f"a list of {count} variable names" if plural else "a variable name")
    scale, offset = 1.0, 0.0
    if isinstance(raw, dict):
        unknown = [k for k in raw if k not in _ENTRY_KEYS]
        for k in unknown:
            problems.append(Problem("error", f"{where}.{k}", "unknown key",
                                    _close(k, _ENTRY_KEYS) or f"an entry table takes {', '.join(_ENTRY_KEYS)}"))
        name_key = "variables" if plural else "variable"
        if name_key not in raw:
            problems.append(Problem("error", where, f"the table has no {name_key!r}",
                                    f"write {key} = {{ {name_key} = ..., scale = 1.0, offset = 0.0 }}"))
            return None
        scale, offset = raw.get("scale", 1.0), raw.get("offset", 0.0)
        raw = raw[name_key]
        if unknown:
            return None
    names = raw if plural else [raw]
    if plural and not isinstance(raw, list):
        problems.append(Problem("error", where, f"expected {shape}, got {raw!r}",
                                f"list the {count} FMU variables in the brain's muscle order"))
        return None
    if len(names) != count:
        problems.append(Problem("error", where, f"expected {count} variable names, got {len(names)}",
                                "one FMU variable per muscle, in the brain's muscle order (docs/plant_swap.md)"))
        return None
    bad = [n for n in names if not (isinstance(n, str) and n) and not (allow_numbers and is_finite_number(n))]
    if bad:
        what = "FMU variable names or numbers" if allow_numbers else "FMU variable names (strings)"
        problems.append(Problem("error", where, f"{bad[0]!r} is not a variable name", f"entries must be {what}"))
        return None
    out = []
    for label, value in (("scale", scale), ("offset", offset)):
        values = value if isinstance(value, list) else [value] * count
        if len(values) != count or not all(is_finite_number(v) for v in values):
            problems.append(Problem("error", f"{where}.{label}", f"{value!r} is not a finite number or a list of "
                                    f"{count} of them", f"{label} is one number, or one per variable"))
            return None
        if label == "scale" and any(v == 0 for v in values):
            problems.append(Problem("error", f"{where}.scale", "a scale of 0 disconnects the signal",
                                    "use a non-zero scale (negative flips the sign)"))
            return None
        out.append([float(v) for v in values])
    return [(n if isinstance(n, str) else float(n), s, o) for n, s, o in zip(names, *out)]


def _signal_names(section: str, key: str, count: int) -> list[str]:
    if section == "geometry":
        return [f"{key}[{i}]" for i in range(count)]
    return [f"{key}_{i}" for i in range(count)] if count > 1 else [key]


def parse_port_map(data: dict, source: str = "<port map>") -> tuple[PortMap | None, list[Problem]]:
    """A port map from its TOML table, or None, and every structural problem found."""
    problems: list[Problem] = []
    known = [*_SECTIONS, _PARAMETERS, _CALIBRATION, *_TOP_LEVEL_KEYS]
    for key in data:
        if key not in known:
            problems.append(Problem("error", key, "unknown section or key",
                                    _close(key, known) or f"sections: {', '.join(known[:-2])}"))
    parameters = _parse_parameters(data.get(_PARAMETERS, {}), problems)
    calibration = _parse_calibration(data.get(_CALIBRATION, {}), problems)
    version = data.get("format", FORMAT_VERSION)
    if version != FORMAT_VERSION:
        problems.append(Problem("error", "format", f"port-map format {version!r} is not supported",
                                f"this version reads format = {FORMAT_VERSION}"))
    description = data.get("description", "")
    if not isinstance(description, str):
        problems.append(Problem("error", "description", "must be a string", "write description = \"...\""))
        description = ""
    groups: dict[str, list[Signal]] = {}
    for section, (keys, required) in _SECTIONS.items():
        table = data.get(section, {})
        signals: list[Signal] = []
        groups[section] = signals
        if not isinstance(table, dict):
            problems.append(Problem("error", section, "must be a table", f"write [{section}] on its own line"))
            continue
        for key in required:
            if key not in table:
                count = keys[key]
                problems.append(Problem("error", f"{section}.{key}", "missing (required)",
                                        f"map the {count} FMU variables of {key} ("
                                        + ", ".join(_signal_names(section, key, count)) + ")"))
        for key, raw in table.items():
            if key not in keys:
                problems.append(Problem("error", f"{section}.{key}", "unknown key",
                                        _close(key, keys) or f"[{section}] takes {', '.join(keys)}"))
                continue
            entries = _parse_entry(section, key, raw, keys[key], problems,
                                   allow_numbers=(section, key) == ("geometry", "link_lengths"))
            if entries is None:
                continue
            for i, (name, (variable, scale, offset)) in enumerate(zip(_signal_names(section, key, keys[key]),
                                                                      entries)):
                where = f"{section}.{key}" + (f"[{i}]" if keys[key] > 1 else "")
                signals.append(Signal(name, variable, scale, offset, where))
    for signal in groups["geometry"]:
        if signal.is_constant and signal.name.startswith("link_lengths") \
                and not signal.scale * signal.variable + signal.offset > 0:
            problems.append(Problem("error", signal.where, f"link length {signal.variable} is not positive",
                                    "give the segment length in metres"))
    if any(p.severity == "error" for p in problems):
        return None, problems

    def ordered(section: str, order: tuple[str, ...]) -> tuple[Signal, ...]:
        by_name = {s.name: s for s in groups[section]}
        return tuple(by_name[n] for n in order if n in by_name)

    geometry = {s.name: s for s in groups["geometry"]}

    def pair(key: str):
        return (geometry[f"{key}[0]"], geometry[f"{key}[1]"]) if f"{key}[0]" in geometry else None

    port_map = PortMap(
        source=source, description=description,
        inputs=ordered("inputs", INPUT_NAMES), afferents=ordered("afferents", AFFERENT_NAMES),
        kinematics=ordered("kinematics", RECORDED_OUTPUT_NAMES),
        drawing=ordered("drawing", tuple(n for n in DRAWING_NAMES if not n.startswith("hand"))),
        link_lengths=pair("link_lengths"), start_pose=pair("start_pose"),
        parameters=parameters, calibration=calibration)
    return port_map, problems


def with_alpha_scale(port_map: PortMap, factors) -> PortMap:
    """``port_map`` with each motor input's scale multiplied by its factor (FMU value = scale *
    factor * α + offset): a configuration's ``[motor] alpha_scale`` on any plant."""
    inputs = tuple(Signal(s.name, s.variable, s.scale * float(f), s.offset, s.where)
                   for s, f in zip(port_map.inputs, factors))
    return PortMap(**{**port_map.__dict__, "inputs": inputs})


def config_port_map(cfg, port_map=None, fmu_path=None):
    """The port map a configuration drives the plant through: ``port_map`` itself, or, when the
    configuration has a ``[motor] alpha_scale`` other than ones (configuration 4), the loaded map
    with it composed onto the inputs (:func:`with_alpha_scale`)."""
    factors = cfg.values.get("motor", {}).get("alpha_scale")
    if not factors or all(f == 1.0 for f in factors):
        return port_map
    if fmu_path is not None:
        from plant_fmu.build import resolve_fmu_path

        fmu_path = resolve_fmu_path(fmu_path)
    return with_alpha_scale(load_port_map(port_map, fmu_path), factors)


def _parse_parameters(table, problems: list[Problem]) -> tuple[tuple[str, float | bool | int], ...]:
    """``[parameters]``: FMU parameter names with numbers or booleans (checked against the FMU when
    a plant is opened, ``cosim.core.plant_parameters``)."""
    if not isinstance(table, dict):
        problems.append(Problem("error", _PARAMETERS, "must be a table", "write [parameters] on its own line"))
        return ()
    out = []
    for name, value in table.items():
        if isinstance(value, bool) or is_finite_number(value):
            out.append((name, value))
        else:
            problems.append(Problem("error", f"{_PARAMETERS}.{name}", f"{value!r} is not a finite number or a boolean",
                                    "give the FMU parameter's value, e.g. m_fore = 1.2"))
    return tuple(out)


def _parse_calibration(table, problems: list[Problem]) -> tuple[tuple[str, object], ...]:
    """``[calibration]``, written by ``cosim calibrate``: the FMU and parameters it was computed for,
    and what it chose (``motor_factor``, ``balance_factors``) in how many ``seconds``."""
    if not isinstance(table, dict):
        problems.append(Problem("error", _CALIBRATION, "must be a table", "written by `cosim calibrate`"))
        return ()
    for key in table:
        if key not in _CALIBRATION_KEYS:
            hint = _close(key, _CALIBRATION_KEYS) or f"[calibration] takes {', '.join(_CALIBRATION_KEYS)}"
            problems.append(Problem("error", f"{_CALIBRATION}.{key}", "unknown key", hint))
    if table and not isinstance(table.get("fmu_sha256"), str):
        problems.append(Problem("error", f"{_CALIBRATION}.fmu_sha256", "missing or not a string",
                                "rerun `cosim calibrate`, which writes it"))
    # the types `cosim calibrate` writes (the map must stay hashable: no arrays, no nested tables)
    for key, ok, what in (("version", lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer"),
                          ("key", lambda v: isinstance(v, str), "a string"),
                          ("plant_parameters", lambda v: isinstance(v, dict) and all(
                              isinstance(x, bool) or is_finite_number(x) for x in v.values()),
                           "a table of FMU parameter names and numbers or booleans"),
                          ("motor_factor", lambda v: is_finite_number(v) and v > 0, "a positive number"),
                          ("balance_factors", lambda v: isinstance(v, list) and len(v) == N_MUSCLES and all(
                              is_finite_number(x) and x > 0 for x in v), f"a list of {N_MUSCLES} positive numbers"),
                          ("seconds", lambda v: is_finite_number(v) and v >= 0, "a number of seconds")):
        if key in table and not ok(table[key]):
            problems.append(Problem("error", f"{_CALIBRATION}.{key}", f"{table[key]!r} is not {what}",
                                    "rerun `cosim calibrate`, which writes it"))
    if any(p.where.startswith(f"{_CALIBRATION}.") for p in problems):
        return ()
    # hashable (a PortMap is): a nested table becomes its sorted (key, value) pairs, a list a tuple
    return tuple(sorted((k, tuple(sorted(v.items())) if isinstance(v, dict) else tuple(v) if isinstance(v, list)
                         else v) for k, v in table.items()))


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(float(value)) if isinstance(value, float) else str(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"cannot write {value!r} to TOML")


def port_map_toml(port_map: PortMap, *, header: str = "", calibration: dict | None = None) -> str:
    """A complete port-map file for ``port_map`` (every signal with its scale and offset, the
    parameters) and ``calibration`` as its ``[calibration]`` table; ``header`` becomes the
    comment block at the top. :func:`parse_port_map` of the text gives ``port_map`` back."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    lines += [f"format = {FORMAT_VERSION}", f"description = {_toml_value(port_map.description)}"]
    by_section: dict[str, list[Signal]] = {}
    for role, signal in port_map.signals():
        section = "geometry" if role in ("link_lengths", "start_pose") else role
        by_section.setdefault(section, []).append(signal)
    for section, (keys, _required) in _SECTIONS.items():
        signals = {s.name: s for s in by_section.get(section, [])}
        if not signals:
            continue
        lines += ["", f"[{section}]"]
        for key, count in keys.items():
            names = _signal_names(section, key, count)
            group = [signals[n] for n in names if n in signals]
            if len(group) != len(names):
                continue
            variables = [s.variable for s in group]
            entry = {("variables" if count > 1 else "variable"): variables if count > 1 else variables[0]}
            scales, offsets = [s.scale for s in group], [s.offset for s in group]
            if any(v != 1.0 for v in scales):
                entry["scale"] = scales if count > 1 else scales[0]
            if any(v != 0.0 for v in offsets):
                entry["offset"] = offsets if count > 1 else offsets[0]
            value = entry if len(entry) > 1 else entry[next(iter(entry))]
            lines.append(f"{key} = {_toml_value(value)}")
    if port_map.parameters:
        lines += ["", f"[{_PARAMETERS}]"] + [f"{k} = {_toml_value(v)}" for k, v in port_map.parameters]
    if calibration:
        lines += ["", f"[{_CALIBRATION}]"] + [f"{k} = {_toml_value(v)}" for k, v in calibration.items()]
    return "\n".join(lines) + "\n"


_LOADED: dict[tuple[str, int], tuple[PortMap | None, list[Problem]]] = {}


def _read_port_map(path: Path) -> tuple[PortMap | None, list[Problem]]:
    source = str(path)
    if not path.is_file():
        return None, [Problem("error", source, "no such port-map file",
                              f"write one (docs/plant_swap.md) or use the default {DEFAULT_PORT_MAP}")]
    key = (str(path.resolve()), path.stat().st_mtime_ns)
    if key not in _LOADED:
        try:
            data = tomllib.loads(path.read_text())
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
            _LOADED[key] = (None, [Problem("error", source, f"not valid TOML: {error}",
                                           "fix the syntax at the position given")])
        else:
            _LOADED[key] = parse_port_map(data, source)
    return _LOADED[key]


def default_port_map_path(fmu_path: str | Path | None = None) -> Path:
    """``models/portmaps/<FMU file stem>.toml`` when it exists, else the arm6 map."""
    if fmu_path is not None:
        candidate = PORTMAP_DIR / f"{Path(fmu_path).stem}.toml"
        if candidate.is_file():
            return candidate
    return DEFAULT_PORT_MAP


def _resolve_port_map(port_map, fmu_path) -> tuple[PortMap | None, list[Problem], str]:
    if isinstance(port_map, PortMap):
        return port_map, [], port_map.source
    path = Path(port_map) if port_map is not None else default_port_map_path(fmu_path)
    parsed, problems = _read_port_map(path)
    return parsed, list(problems), str(path)


def load_port_map(port_map: str | Path | PortMap | None = None, fmu_path: str | Path | None = None) -> PortMap:
    """Read and check a port-map file (None: the default for ``fmu_path``); raises
    :class:`PlantValidationError` listing every structural problem."""
    parsed, problems, source = _resolve_port_map(port_map, fmu_path)
    if parsed is None:
        raise PlantValidationError(PlantReport(str(fmu_path or "(no FMU)"), source, problems=tuple(problems)))
    return parsed


# --- capabilities ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class PlantCapabilities:
    """What an FMU's ``<CoSimulation>`` element says it can do, and what the master does without it.

    ``can_get_and_set_state`` (fmi2Get/SetFMUstate): ``Plant.get_state``/``set_state``; without it
    ``cosim linear`` must use its fallback (re-simulating to the operating point for every
    perturbation instead of restoring a saved state). ``can_serialize_state``:
    ``Plant.serialize_state``. ``variable_step_size``: without it every exchange must use the same
    step (the master's 10 ms always does; features that change the step are unavailable).
    """

    can_get_and_set_state: bool
    can_serialize_state: bool
    variable_step_size: bool
    one_instance_per_process: bool = False

    @classmethod
    def from_description(cls, description) -> PlantCapabilities:
        cs = description.coSimulation
        return cls(can_get_and_set_state=bool(cs.canGetAndSetFMUstate),
                   can_serialize_state=bool(cs.canGetAndSetFMUstate and cs.canSerializeFMUstate),
                   variable_step_size=bool(cs.canHandleVariableCommunicationStepSize),
                   one_instance_per_process=bool(cs.canBeInstantiatedOnlyOncePerProcess))

    def limitations(self) -> list[str]:
        """One line per missing capability: which feature it affects and what happens instead."""
        out = []
        if not self.can_get_and_set_state:
            out.append("no FMU state save (canGetAndSetFMUstate=false): `cosim linear` uses its fallback "
                       "(re-simulation to the operating point); Plant.get_state/set_state are refused")
        if not self.can_serialize_state:
            out.append("no state serialisation (canSerializeFMUstate=false): Plant.serialize_state and "
                       "deserialize_state are refused")
        if not self.variable_step_size:
            out.append("fixed communication step (canHandleVariableCommunicationStepSize=false): every "
                       "exchange must use the first exchange's step (the master's 10 ms does)")
        if self.one_instance_per_process:
            out.append("one instance per process (canBeInstantiatedOnlyOncePerProcess=true): S_P targets "
                       "(rest_afferents) need the main plant closed, so `cosim run` cannot use it")
        return out


# --- validation -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class PlantReport:
    """Result of :func:`validate_plant`."""

    fmu_path: str
    port_map_source: str
    model_name: str = ""
    fmi_version: str = ""
    problems: tuple[Problem, ...] = ()
    capabilities: PlantCapabilities | None = None
    port_map: PortMap | None = field(default=None, repr=False)

    @property
    def errors(self) -> list[Problem]:
        return [p for p in self.problems if p.severity == "error"]

    @property
    def warnings(self) -> list[Problem]:
        return [p for p in self.problems if p.severity == "warning"]

    @property
    def ok(self) -> bool:
        return not self.errors

    def format(self) -> str:
        """The report as text for the terminal."""
        lines = [f"plant {self.fmu_path}" + (f" (model {self.model_name!r}, FMI {self.fmi_version})"
                                              if self.model_name else ""),
                 f"port map {self.port_map_source}"]
        lines += [str(p) for p in self.errors + self.warnings]
        if self.capabilities is not None:
            limits = self.capabilities.limitations()
            lines.append("capabilities: " + ("all the master uses" if not limits else "limited"))
            lines += [f"  - {line}" for line in limits]
        n_err, n_warn = len(self.errors), len(self.warnings)
        verdict = "usable" if self.ok else "NOT usable"
        lines.append(f"{n_err} error{'s' * (n_err != 1)}, {n_warn} warning{'s' * (n_warn != 1)}: "
                     f"the plant is {verdict} with this port map")
        return "\n".join(lines)


_CAUSALITY = {  # role -> accepted causalities, what to say when another is found
    "inputs": (("input",), "inputs must be FMU inputs (causality=\"input\")"),
    "afferents": (("output",), "afferents must be FMU outputs (causality=\"output\")"),
    "kinematics": (("output", "local"), "recorded signals must be outputs (or locals)"),
    "drawing": (("output", "local"), "drawing points must be outputs (or locals)"),
    "link_lengths": (("parameter", "calculatedParameter", "output", "local"),
                     "link lengths are parameters read after initialisation, or numbers"),
    "start_pose": (("parameter",), "the start pose is set through parameters (causality=\"parameter\")"),
}


def _binary_path(description) -> str:
    return f"binaries/linux64/{description.coSimulation.modelIdentifier}.so"


def check_plant(description, fmu_files: Iterable[str], port_map: PortMap | None) -> list[Problem]:
    """Problems of an FMU (its parsed modelDescription and the files in its zip) and, unless
    ``port_map`` is None, of the map's variables in it."""
    problems: list[Problem] = []
    if description.fmiVersion != "2.0":  # the other checks would only echo this one
        return [Problem("error", "modelDescription.xml", f"FMI version {description.fmiVersion}",
                        "the master imports FMI 2.0 Co-Simulation FMUs; export the model as FMI 2.0")]
    if description.coSimulation is None:
        problems.append(Problem("error", "modelDescription.xml", "no <CoSimulation> element (Model Exchange only)",
                                "export a Co-Simulation FMU (with its solver inside)"))
        return problems
    files = set(fmu_files)
    binary = _binary_path(description)
    if binary not in files:
        has_sources = any(f.startswith("sources/") for f in files)
        problems.append(Problem("error", binary, "no binary for this platform (linux64)",
                                "compile the FMU's sources/ for linux64" if has_sources
                                else "export the FMU for linux64 (x86_64)"))
    if description.coSimulation.needsExecutionTool:
        problems.append(Problem("warning", "modelDescription.xml", "needsExecutionTool=true",
                                "the tool that exported the FMU must be installed and licensed here"))
    if port_map is not None:
        problems += _check_mapped_variables(description, port_map)
    return problems


def _suggest(name: str, candidates: list[str]) -> str:
    """A likely intended variable: one whose name contains ``name`` (``spindle_Ia_2`` for
    ``Ia_2``), else the closest spelling."""
    containing = [c for c in candidates if name.lower() in c.lower()]
    if len(containing) == 1:
        return f"did you mean {containing[0]!r}?"
    return _close(name, candidates)


def _check_mapped_variables(description, port_map: PortMap) -> list[Problem]:
    problems: list[Problem] = []
    variables = {v.name: v for v in description.modelVariables}
    mapped = {s.variable for _, s in port_map.signals()}
    first_use: dict[tuple[str, str], str] = {}  # (role, FMU variable) -> where it was mapped first
    for role, signal in port_map.signals():
        if signal.is_constant:
            continue
        name = signal.variable
        where = f"{signal.where} = {name!r}"
        variable = variables.get(name)
        if variable is None:
            # suggest only unmapped variables of the causality the role needs
            candidates = [n for n, v in variables.items() if v.causality in _CAUSALITY[role][0] and n not in mapped]
            hint = (_suggest(name, candidates)
                    or (f"unmapped FMU variables that fit: {', '.join(candidates)}" if 0 < len(candidates) <= 6
                        else "`cosim validate-plant FMU --variables` lists the FMU's variables"))
            problems.append(Problem("error", where, "the FMU has no variable of that name", hint))
            continue
        if variable.type != "Real":
            problems.append(Problem("error", where, f"is {variable.type}, not Real",
                                    "the master exchanges Real (float64) signals only"))
        accepted, why = _CAUSALITY[role]
        if variable.causality not in accepted:
            problems.append(Problem("error", where, f"has causality {variable.causality!r}", why))
        if role == "start_pose" and variable.variability not in ("fixed", "tunable"):
            problems.append(Problem("error", where, f"has variability {variable.variability!r}",
                                    "start-pose parameters must be fixed or tunable"))
        earlier = first_use.setdefault((role, name), signal.where)
        if earlier != signal.where and role == "inputs":
            problems.append(Problem("error", where, f"also mapped as {earlier}",
                                    "each muscle needs its own FMU input"))
        elif earlier != signal.where and role == "afferents":
            problems.append(Problem("warning", where, f"also mapped as {earlier}",
                                    "two afferents read the same FMU output: check the muscle order"))

    mapped_inputs = {s.variable for s in port_map.inputs}
    for v in description.modelVariables:
        if v.causality == "input" and v.name not in mapped_inputs:
            problems.append(Problem("warning", f"FMU input {v.name!r}", "not mapped: it keeps its start value",
                                    "map it in [inputs] if the brain should drive it"))
    kinematics = {s.name for s in port_map.kinematics}
    missing = [n for n in RECORDED_OUTPUT_NAMES if n not in kinematics]
    if missing:
        needs = " (hand_x/hand_y are needed for reach errors, `learned` and the figures)" if (
            "hand_x" in missing or "hand_y" in missing) else ""
        problems.append(Problem("warning", "kinematics", f"not mapped: {', '.join(missing)}; recorded as NaN{needs}",
                                "map them in [kinematics] if the FMU has them"))
    if port_map.link_lengths is None:
        problems.append(Problem("warning", "geometry.link_lengths",
                                "not given: hand targets cannot be turned into joint angles",
                                "give the FMU's segment-length parameters, or numbers in metres"))
    if port_map.start_pose is None:
        problems.append(Problem("warning", "geometry.start_pose",
                                "not given: the plant starts in its own initial pose and rest_afferents "
                                "cannot place it on a target",
                                "name the parameters that set the initial joint angles"))
    return problems


def _read_description(fmu_path: Path) -> tuple[object | None, list[str], list[Problem]]:
    """(modelDescription or None, files in the zip, problems): fmpy's schema and structure checks
    become warnings; an unreadable file is an error."""
    from fmpy import read_model_description
    from fmpy.model_description import ValidationError

    where = str(fmu_path)
    if not fmu_path.is_file():
        return None, [], [Problem("error", where, "no such file", "give the path of an .fmu file")]
    try:
        with zipfile.ZipFile(fmu_path) as zf:
            files = zf.namelist()
    except (zipfile.BadZipFile, OSError) as error:
        return None, [], [Problem("error", where, f"not an FMU (zip) archive: {error}",
                                  "an .fmu file is a zip archive with modelDescription.xml")]
    if "modelDescription.xml" not in files:
        return None, files, [Problem("error", where, "no modelDescription.xml in the archive",
                                     "an .fmu file is a zip archive with modelDescription.xml at its root")]
    problems = []
    try:
        description = read_model_description(str(fmu_path), validate=True, validate_variable_names=True,
                                              validate_model_structure=True)
    except ValidationError as error:
        problems += [Problem("warning", "modelDescription.xml", str(p).strip(),
                             "a minor inconsistency of the exporting tool; the master does not rely on it")
                     for p in error.problems]
        description = None
    except Exception as error:  # noqa: BLE001 - fmpy raises plain Exceptions for structural issues
        problems.append(Problem("warning", "modelDescription.xml", f"fmpy's validation failed: {error}",
                                "a minor inconsistency of the exporting tool; the master does not rely on it"))
        description = None
    if description is None:
        try:
            description = read_model_description(str(fmu_path), validate=False)
        except Exception as error:  # noqa: BLE001
            problems.append(Problem("error", "modelDescription.xml", f"cannot be read: {error}",
                                    "the FMU's modelDescription.xml is malformed; re-export the FMU"))
    return description, files, problems


_REPORTS: dict[tuple, PlantReport] = {}


def validate_plant(fmu_path: str | Path, port_map: str | Path | PortMap | None = None, *,
                   raise_on_error: bool = True) -> PlantReport:
    """Check ``fmu_path`` with ``port_map`` (None: :func:`default_port_map_path`) without loading
    its binary: FMI 2.0 Co-Simulation, a linux64 binary, every mapped variable present, Real, and
    of the right causality (inputs are inputs, afferents are outputs), the map well formed.

    Returns the :class:`PlantReport`; with errors raises :class:`PlantValidationError` (carrying
    the report) unless ``raise_on_error`` is false. Results are cached per FMU file version and map.
    """
    fmu_path = Path(fmu_path)
    parsed, map_problems, source = _resolve_port_map(port_map, fmu_path)
    try:
        key = (str(fmu_path.resolve()), fmu_path.stat().st_mtime_ns, source, parsed)
    except OSError:
        key = None
    report = _REPORTS.get(key) if key is not None else None
    if report is None:
        description, files, problems = _read_description(fmu_path)
        problems = map_problems + problems
        capabilities = None
        model_name = fmi_version = ""
        if description is not None:
            model_name, fmi_version = description.modelName, description.fmiVersion
            problems += check_plant(description, files, parsed)
            if description.coSimulation is not None:
                capabilities = PlantCapabilities.from_description(description)
        report = PlantReport(str(fmu_path), source, model_name, fmi_version, tuple(problems), capabilities,
                             parsed)
        if key is not None:
            _REPORTS[key] = report
    if raise_on_error and not report.ok:
        raise PlantValidationError(report)
    return report


def warn_about(report: PlantReport) -> None:
    """Emit each warning of ``report`` as a :class:`PlantWarning`."""
    for problem in report.warnings:
        warnings.warn(f"{report.fmu_path}: {problem}", PlantWarning, stacklevel=3)


# --- command line ---------------------------------------------------------------------------------
def add_validate_arguments(parser) -> None:
    """Arguments of ``cosim validate-plant``: FMU [--port-map TOML] [--variables]."""
    parser.add_argument("fmu", help="the plant FMU (.fmu)")
    parser.add_argument("--port-map", default=None,
                        help="port map TOML (default: models/portmaps/<FMU name>.toml, else arm6.toml)")
    parser.add_argument("--variables", action="store_true",
                        help="also list the FMU's inputs, outputs and parameters (for writing a map)")


def format_variables(fmu_path: str | Path) -> str:
    """The FMU's variables grouped by causality, one per line: name, type, unit, description."""
    from fmpy import read_model_description

    description = read_model_description(str(fmu_path), validate=False)
    lines = []
    for causality in ("input", "output", "parameter", "calculatedParameter", "local"):
        group = [v for v in description.modelVariables if v.causality == causality]
        if group:
            lines.append(f"{causality} ({len(group)}):")
            lines += [f"  {v.name:28s} {v.type:8s} {v.unit or '':10s} {v.description or ''}".rstrip()
                      for v in group]
    return "\n".join(lines)


def main_validate(args) -> int:
    """``cosim validate-plant FMU [--port-map TOML] [--variables]``: print the report; exit status
    0 when the plant is usable, 2 when not (no traceback)."""
    import sys

    report = validate_plant(args.fmu, args.port_map, raise_on_error=False)
    if getattr(args, "variables", False) and report.model_name:  # the modelDescription was readable
        print(format_variables(args.fmu))
    print(report.format())
    if not report.ok:
        print(f"cosim validate-plant: {len(report.errors)} error(s)", file=sys.stderr)
        return 2
    return 0
