"""``TrialSpec``: the one object that says what a trial is.

Everything that decides a trial's results — the configuration, the seed, the plant and its port
map and parameters, the protocol and its overrides, the stages, the loop gain, the ablations —
and what it records beside them (figures, the results files, clips, analyses) is one frozen
``TrialSpec``. The command line (``cosim run``), the Python API (``cosim.run``), the study runners
(``cosim sweep``, ``cosim paper``, ``cosim tune``) and ``cosim.linear.gain``'s calibration trials
each build one and hand it to the trial (``cosim.trial.run_trial``, which runs the core's
``cosim.core.simulation.simulate_trial``). The trial writes it into ``summary.json`` (key
``"spec"``) and into ``run.h5``'s metadata (``meta_json``, key ``"spec"``), so that
``cosim run --spec results/x/summary.json`` reruns it exactly (docs/architecture.md).

Only the standard library is imported here (``import cosim`` stays cheap); the checks of stage
and ablation names import their modules when a spec is made.
"""
from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

SPEC_VERSION = 1
"""Version of :meth:`TrialSpec.to_dict`'s layout (key ``"spec_version"``)."""

#: The fields that name files; :meth:`TrialSpec.to_dict` also stores each one resolved.
PATH_FIELDS = ("config", "plant", "port_map", "protocol")


class SpecError(ValueError):
    """A trial specification that is malformed; the message names the key and says why."""


def _scalar(value) -> bool:
    return (isinstance(value, (str, bool, int)) or
            (isinstance(value, float) and math.isfinite(value)))


def _frozen(value):
    """``value`` with its lists made tuples and its tables (name, value) pairs, recursively, so that a
    spec read back from JSON equals the one written."""
    if isinstance(value, Mapping):
        return tuple((k, _frozen(v)) for k, v in value.items())
    if isinstance(value, (list, tuple)):
        return tuple(_frozen(v) for v in value)
    return value


def _pairs(name: str, value, check_value) -> tuple[tuple[str, object], ...]:
    """A mapping (or pairs) of names to values as sorted ``(name, value)`` pairs."""
    if value is None:
        return ()
    if isinstance(value, Mapping):
        items = list(value.items())
    elif isinstance(value, (list, tuple)) and all(isinstance(p, (list, tuple)) and len(p) == 2 for p in value):
        items = [tuple(p) for p in value]
    else:
        raise SpecError(f"{name}: must be a table of names and values, got {value!r}")
    out = {}
    for key, item in items:
        if not isinstance(key, str) or not key:
            raise SpecError(f"{name}: names must be non-empty text, got {key!r}")
        out[key] = check_value(f"{name}.{key}", _frozen(item))
    return tuple(sorted(out.items()))


def _protocol_value(name: str, value):
    ok = _scalar(value) or (isinstance(value, tuple) and all(
        _scalar(v) or (isinstance(v, tuple) and all(_scalar(x) for x in v)) for v in value))
    if not ok:
        raise SpecError(f"{name}: must be a number, a boolean, text or a list of them, got {value!r}")
    return value


def _plant_value(name: str, value):
    if not _scalar(value):
        raise SpecError(f"{name}: must be a number, a boolean or text, got {value!r}")
    return value


@dataclass(frozen=True)
class TrialSpec:
    """What one trial is: its configuration, seed, plant, protocol, gain and ablations, and what it
    records. Frozen and typed; ``to_dict`` / ``from_dict`` give a JSON form of it.

    Everything random in the trial (initial weights, heterogeneity, noise, targets) derives from
    ``seed``: the same spec gives a bit-identical ``run.h5``.

    Fields (the ``cosim run`` options in brackets):

    * ``config``: a configuration name (``spinal``, ``cortical``, ``static``, ``synergistic``,
      ``mixed``), its number 1-5, ``NAME@as-run`` or the path of a TOML file [``--config``].
    * ``seed``: the seed, an integer >= 0 [``--seed``].
    * ``plant``: the plant FMU; None: ``models/arm6.fmu``, built if stale [``--plant``].
    * ``port_map``: the plant's port map TOML; None: ``models/portmaps/<FMU name>.toml``, else
      arm6's [``--port-map``].
    * ``plant_params``: FMU parameters (name -> value, numbers or text as the command line gives
      them), checked against the FMU and joined to the map's ``[parameters]`` [``--plant-param``].
    * ``protocol``: the protocol TOML; None: ``models/protocols/paper.toml`` [``--protocol``].
    * ``protocol_overrides``: ``Protocol`` fields set over the file (``training_targets``,
      ``training_presentation_s``, ``center_out_repetitions``, ``center_out_hold_s``, ...)
      [``--train-targets``, ``--presentation-s``, ``--center-out-reps``, ``--hold-s``].
    * ``stages``: the protocol's stages, ``("training", "center_out")`` then any of ``drift``,
      ``light``, ``heavy`` (``cosim paper``'s trials).
    * ``gain``: the slope multiplier k of M and S_A (``Network.set_gain(k, k)``), 1 = the
      configuration's own slopes [``--gain``]; ``gain_choice``: how k was chosen when it was
      (``--gain auto``: ``cosim.linear.gain.GainChoice.as_dict``), None for a k given as it is.
    * ``ablate``: elements of the model removed (``act``, ``noise``, ``dh``, ``ic``, ``ia_ib``,
      ``agonist_antagonist``) [``--ablate``].
    * ``analyse``: the per-trial analyses into ``analysis.json`` (``cosim paper``).
    * ``figures``: Figs. 2-4 as PNG [``--no-figures`` of ``cosim sweep``]; ``keep_run_files``:
      keep ``run.h5`` (and the stage files) after the summary [``--no-run-files``]; ``animate``:
      two clips of the arm [``--animate``]; ``progress``: a progress bar and one-line reports on
      stderr (off unless asked; ``cosim run`` asks unless ``--no-progress``).
    * ``plant_timeout``: seconds a call of a supervised plant may take; None: 10 s or 100x its
      slowest call [``--plant-timeout``]. ``calibrate``: a plant other than arm6 runs through its
      calibrated map (``cosim.core.calibration``) [``--no-calibrate``].

    >>> spec = TrialSpec(config="static", seed=3, protocol_overrides={"training_targets": 2})
    >>> spec.protocol_overrides
    (('training_targets', 2),)
    >>> TrialSpec.from_dict(spec.to_dict()) == spec
    True
    """

    config: str = "spinal"
    seed: int = 1
    plant: str | None = None
    port_map: str | None = None
    plant_params: tuple[tuple[str, object], ...] = ()
    protocol: str | None = None
    protocol_overrides: tuple[tuple[str, object], ...] = ()
    stages: tuple[str, ...] = ("training", "center_out")
    gain: float = 1.0
    gain_choice: dict | None = field(default=None, hash=False)
    ablate: tuple[str, ...] = ()
    analyse: bool = False
    figures: bool = True
    keep_run_files: bool = True
    animate: bool = False
    progress: bool = False
    plant_timeout: float | None = None
    calibrate: bool = True

    def __post_init__(self):
        def put(name, value):
            object.__setattr__(self, name, value)

        if isinstance(self.config, Path):
            put("config", str(self.config))
        if isinstance(self.config, int) and not isinstance(self.config, bool):
            put("config", str(self.config))
        if not isinstance(self.config, str) or not self.config:
            raise SpecError(f"config: must be a configuration name, number or TOML path, got {self.config!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise SpecError(f"seed: must be an integer >= 0, got {self.seed!r}")
        for name in ("plant", "port_map", "protocol"):
            value = getattr(self, name)
            if isinstance(value, Path):
                put(name, str(value))
            elif value is not None and (not isinstance(value, str) or not value):
                raise SpecError(f"{name}: must be a file path or null, got {value!r}")
        put("plant_params", _pairs("plant_params", self.plant_params, _plant_value))
        put("protocol_overrides", _pairs("protocol_overrides", self.protocol_overrides, _protocol_value))
        from .protocols import Protocol, ProtocolError, check_stages

        known = {f.name for f in fields(Protocol)} - {"source"}
        unknown = [name for name, _ in self.protocol_overrides if name not in known]
        if unknown:
            raise SpecError(f"protocol_overrides: unknown protocol field(s) {unknown} "
                            f"(known: {', '.join(sorted(known))})")
        if isinstance(self.stages, str) or not isinstance(self.stages, (list, tuple)):
            raise SpecError(f"stages: must be a list of stage names, got {self.stages!r}")
        try:
            put("stages", check_stages(self.stages))
        except ProtocolError as error:
            raise SpecError(f"stages: {error}") from None
        if isinstance(self.gain, bool) or not isinstance(self.gain, (int, float)) or not (
                math.isfinite(self.gain) and self.gain > 0):
            raise SpecError(f"gain: must be a finite number > 0, got {self.gain!r}")
        put("gain", float(self.gain))
        if self.gain_choice is not None:
            if not isinstance(self.gain_choice, Mapping):
                raise SpecError(f"gain_choice: must be a table or null, got {self.gain_choice!r}")
            from .checkpoint import json_ready

            put("gain_choice", json_ready(dict(self.gain_choice)))
        if isinstance(self.ablate, str) or not isinstance(self.ablate, (list, tuple, set, frozenset)):
            raise SpecError(f"ablate: must be a list of ablation names, got {self.ablate!r}")
        from brain.spec import ABLATIONS

        wrong = sorted(str(a) for a in self.ablate if a not in ABLATIONS)
        if wrong:
            raise SpecError(f"ablate: unknown ablation(s) {wrong}; allowed: {', '.join(sorted(ABLATIONS))}")
        put("ablate", tuple(sorted(set(self.ablate))))
        for name in ("analyse", "figures", "keep_run_files", "animate", "progress", "calibrate"):
            if not isinstance(getattr(self, name), bool):
                raise SpecError(f"{name}: must be true or false, got {getattr(self, name)!r}")
        timeout = self.plant_timeout
        if timeout is not None:
            if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not (
                    math.isfinite(timeout) and timeout > 0):
                raise SpecError(f"plant_timeout: must be a number of seconds > 0 or null, got {timeout!r}")
            put("plant_timeout", float(timeout))

    # --- views ----------------------------------------------------------------------------------
    @property
    def plant_parameters(self) -> dict:
        """``plant_params`` as a dict."""
        return dict(self.plant_params)

    def load_protocol(self):
        """The protocol this trial runs: the file (default paper.toml) with the overrides (the trial
        itself records unpacked where its results files are not kept, ``cosim.core.simulation``)."""
        from .protocols import load_protocol

        return load_protocol(self.protocol, **dict(self.protocol_overrides))

    def resolved_paths(self) -> dict[str, str]:
        """Each file the spec names, as an absolute path: what a name or a default (None) stands for
        here and now (the configuration's TOML, the default FMU, map and protocol)."""
        from brain.config import resolve_config_path
        from plant_fmu.build import DEFAULT_FMU_PATH

        from .portmap import default_port_map_path
        from .protocols import DEFAULT_PROTOCOL

        plant = Path(self.plant) if self.plant is not None else DEFAULT_FMU_PATH
        port_map = Path(self.port_map) if self.port_map is not None else default_port_map_path(plant)
        protocol = Path(self.protocol) if self.protocol is not None else DEFAULT_PROTOCOL
        return {"config": str(resolve_config_path(self.config).absolute()), "plant": str(plant.absolute()),
                "port_map": str(port_map.absolute()), "protocol": str(protocol.absolute())}

    # --- JSON -----------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """The spec as JSON-ready data: every field as given (pairs as tables, tuples as lists),
        ``"spec_version"``, and ``"resolved"``: each file the spec names as an absolute path
        (:meth:`resolved_paths`). :meth:`from_dict` reads it back; ``paths="resolved"`` there is
        what ``cosim run --spec`` uses."""
        out: dict = {"spec_version": SPEC_VERSION}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("plant_params", "protocol_overrides"):
                value = {k: _jsonable(v) for k, v in value}
            elif isinstance(value, tuple):
                value = list(value)
            out[f.name] = value
        try:
            out["resolved"] = self.resolved_paths()
        except Exception as error:  # noqa: BLE001 - a name that no longer resolves: say so, keep the rest
            out["resolved"] = {"error": " ".join(str(error).split())}
        return out

    @classmethod
    def from_dict(cls, data, *, paths: str = "given", source: str | None = None) -> TrialSpec:
        """The spec of :meth:`to_dict`'s ``data``. Unknown keys and values of the wrong type are
        refused with a one-line :class:`SpecError` naming the key (and ``source``, the file it came
        from); keys left out take their defaults.

        ``paths``: ``"given"`` (default) keeps each path as it was given, so that
        ``TrialSpec.from_dict(spec.to_dict()) == spec``; ``"resolved"`` replaces each path that was
        given (not a name, not a default) by its absolute form from ``data["resolved"]``, so that the
        spec reruns from any working directory — what ``cosim run --spec`` does. A configuration
        given by name and a default (null) file stay as they are: the rerun finds them the way the
        first run did (the default FMU is built if stale)."""
        where = f"{source}: " if source else ""
        if paths not in ("given", "resolved"):
            raise ValueError(f"paths must be 'given' or 'resolved', got {paths!r}")
        if not isinstance(data, Mapping):
            raise SpecError(f"{where}a trial spec must be a JSON object, got {type(data).__name__}")
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names - {"spec_version", "resolved"})
        if unknown:
            raise SpecError(f"{where}unknown spec key(s) {unknown} (known: {', '.join(sorted(names))})")
        version = data.get("spec_version", SPEC_VERSION)
        if version != SPEC_VERSION:
            raise SpecError(f"{where}spec_version {version!r} is not {SPEC_VERSION}, the one this cosim reads")
        values = {name: data[name] for name in names if name in data}
        if paths == "resolved":
            resolved = data.get("resolved")
            if not isinstance(resolved, Mapping) or "error" in resolved:
                raise SpecError(f"{where}spec key 'resolved': no resolved paths to rerun from "
                                f"({resolved.get('error') if isinstance(resolved, Mapping) else resolved!r})")
            for name in PATH_FIELDS:
                given = values.get(name)
                if given is None or (name == "config" and not str(given).endswith(".toml")):
                    continue
                if not isinstance(resolved.get(name), str):
                    raise SpecError(f"{where}spec key 'resolved.{name}': must be a path, got {resolved.get(name)!r}")
                values[name] = resolved[name]
        try:
            return cls(**values)
        except SpecError as error:
            key, _, why = str(error).partition(": ")
            raise SpecError(f"{where}spec key '{key}': {why}") from None

    @classmethod
    def from_file(cls, path, *, paths: str = "given") -> TrialSpec:
        """The spec in a JSON file: a ``summary.json`` (its ``"spec"``), a results folder (its
        summary.json) or a file holding the spec alone. One-line errors for a missing, unreadable
        or damaged file."""
        path = Path(path)
        if path.is_dir():
            path = path / "summary.json"
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise SpecError(f"{path}: no such file (a results folder's summary.json holds its spec)") from None
        except (OSError, UnicodeDecodeError) as error:
            raise SpecError(f"cannot read {path}: {getattr(error, 'strerror', None) or error}") from None
        try:
            data = json.loads(text)
        except ValueError as error:
            raise SpecError(f"{path}: not JSON ({error})") from None
        if isinstance(data, Mapping) and "spec" in data:
            data = data["spec"]
        elif isinstance(data, Mapping) and "center_out_error_cm" in data:
            raise SpecError(f"{path}: a summary without a spec (written before cosim recorded one); "
                            "rerun it with its options instead")
        return cls.from_dict(data, paths=paths, source=str(path))

    def replace(self, **changes) -> TrialSpec:
        """A copy with ``changes`` (checked like a new spec)."""
        return replace(self, **changes)


def _jsonable(value):
    return [_jsonable(v) for v in value] if isinstance(value, tuple) else value


def protocol_fields(protocol) -> dict:
    """Every field of an in-memory ``Protocol`` as ``protocol_overrides``, so that a spec runs that
    exact protocol (over the default file, whose text the metadata then records): for a caller
    that holds a Protocol, not its file (``cosim.linear.gain``'s calibration trials)."""
    from dataclasses import asdict

    return {name: value for name, value in asdict(protocol).items() if name != "source"}
