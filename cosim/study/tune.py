"""``cosim tune``: the paper's own parameter search (a genetic algorithm, then particle swarm
optimisation) for any configuration, plant and protocol, on Dask, resumable.

The paper's Methods ("Parameter search"; the authors' notebook ``raC_pso_gene.ipynb``): a GA of
population 90, then PSO of population 45 (inertia 0.3, cognitive 0.5, social 0.2) started from the
GA's result, about 30 iterations each; fitness: the mean hand–target distance over the second half
of each of 12 training reaches of 40 s and of 4 rounds of center-out, noise off, averaged over
repeats. Here:

* **Space file** (TOML, :func:`load_space`): the configuration, optionally the plant, its port
  map and parameters, the ``[objective]`` and the ``[[parameter]]`` list, each a key with bounds
  (``M.beta``, ``S_A.eta[2]`` — any number of the configuration's TOML; ``plant.NAME`` — an FMU
  parameter; ``portmap.inputs.alpha.scale[0]``, ``portmap.afferents.II.offset[3]`` — an interface
  term), optionally searched on a log scale. Every error is one line naming file, key and value.
* **Algorithms** from pymoo (ask/tell): ``ga+pso`` (the paper's scheme, the default), ``ga``,
  ``pso``, ``cmaes``; populations scaled to ``--budget`` (:func:`plan_phases`).
* **Evaluations** are trials (``cosim.trial.run_trial`` of a ``TrialSpec``) on the sweep's Dask machinery
  (``cosim.study.sweep.task_client``: a local cluster by default, ``--scheduler`` for a real one),
  one client for the whole search so the workers keep their compiled kernels. A candidate that
  fails scores :data:`WORST_SCORE` with its reason recorded.
* **Journal** ``DIR/journal.jsonl``: a header line, then one line per evaluation, appended and
  fsynced as each arrives. ``--resume`` replays the search with the same seed: each candidate the
  algorithm asks for again is looked up in the journal (its parameters must match) instead of being
  run, so no finished evaluation is rerun and the resumed search ends with the uninterrupted
  search's best. A last line cut short by a kill is ignored with a one-line warning.
* **Outputs** in DIR: ``best.toml`` (a complete configuration; ``best_portmap.toml`` beside it when
  the space tunes interface terms), ``best.json``, ``convergence.png``, ``parameters.png``,
  ``report.md``.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import re
import sys
import time
import tomllib
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from brain.config import is_finite_number

from ..core.protocols import read_toml

WORST_SCORE = 10.0
"""Score (m) of a candidate that failed: far worse than any reach (the workspace is < 1 m)."""

ALGORITHMS = ("ga+pso", "ga", "pso", "cmaes")
PAPER_GA_POPULATION = 90
PAPER_PSO_POPULATION = 45
PAPER_GENERATIONS = 30
PSO_INERTIA, PSO_COGNITIVE, PSO_SOCIAL = 0.3, 0.5, 0.2
JOURNAL = "journal.jsonl"
JOURNAL_VERSION = 1


class SpaceError(ValueError):
    """A malformed space file or tune option (one line naming file, key and value)."""


class JournalError(ValueError):
    """A journal that does not belong to this search, or is damaged before its last line."""


@dataclass(frozen=True)
class Objective:
    """What a candidate is scored on (the paper's fitness by default)."""
    reaches: int = 12
    presentation_s: float = 40.0
    center_out_rounds: int = 4
    seeds: tuple[int, ...] = (1,)
    noise: bool = False


@dataclass(frozen=True)
class Parameter:
    """One searched number: ``key`` as written in the space file, ``low``/``high`` its bounds."""
    key: str
    low: float
    high: float
    log: bool = False

    def to_internal(self, value: float) -> float:
        return math.log(value) if self.log else value

    def from_internal(self, x: float) -> float:
        return float(math.exp(x)) if self.log else float(x)

    @property
    def bounds(self) -> tuple[float, float]:
        return (self.to_internal(self.low), self.to_internal(self.high))


@dataclass(frozen=True)
class Space:
    config: str
    parameters: tuple[Parameter, ...]
    objective: Objective = field(default_factory=Objective)
    plant: str | None = None
    port_map: str | None = None
    plant_param: tuple[tuple[str, object], ...] = ()
    path: str = ""
    text: str = ""


_TOP_KEYS = ("config", "plant", "port_map", "plant_param", "objective", "parameter")
_OBJECTIVE_KEYS = {"reaches": int, "presentation_s": float, "center_out_rounds": int, "seeds": list, "noise": bool}
_PARAMETER_KEYS = ("key", "low", "high", "log")
_KEY = re.compile(r"^(?P<section>[A-Za-z_][\w]*)\.(?P<name>[A-Za-z_][\w]*)(\[(?P<index>\d+)\])?$")
_PORTMAP_KEY = re.compile(r"^portmap\.(?P<section>inputs|afferents)\.(?P<name>\w+)\.(?P<field>scale|offset)"
                          r"\[(?P<index>\d)\]$")


def _error(path, key, value, what) -> SpaceError:
    return SpaceError(f"{path}: {key} = {value!r}: {what}")


def load_space(path) -> Space:
    """Read and validate a space file (see the module docstring); raises :class:`SpaceError`."""
    path = Path(path)
    text, data = read_toml(path, SpaceError, "space file")
    for key in data:
        if key not in _TOP_KEYS:
            raise _error(path, key, data[key], f"unknown key (the space file takes {', '.join(_TOP_KEYS)})")
    config = data.get("config", "spinal")
    if not isinstance(config, (str, int)) or isinstance(config, bool):
        raise _error(path, "config", config, "a configuration name, number or TOML path")
    config = str(config)
    if config.endswith(".toml") and not Path(config).is_absolute():    # paths are relative to the space file
        config = str((path.parent / config).resolve())
    from brain import ConfigError, load_config

    try:
        cfg = load_config(config)
    except ConfigError as error:
        raise _error(path, "config", config, f"not a configuration ({error})") from None
    strings = {}
    for key in ("plant", "port_map"):
        value = data.get(key)
        if value is not None and not isinstance(value, str):
            raise _error(path, key, value, "a file path")
        if value is not None and not Path(value).is_absolute():
            value = str((path.parent / value).resolve())
        strings[key] = value
    plant_param = data.get("plant_param", {})
    if not isinstance(plant_param, dict) or not all(is_finite_number(v) or isinstance(v, bool)
                                                    for v in plant_param.values()):
        raise _error(path, "plant_param", plant_param, "a table of FMU parameter names and numbers")
    objective = _load_objective(path, data.get("objective", {}))
    raw = data.get("parameter", [])
    if not isinstance(raw, list) or not raw:
        raise _error(path, "parameter", raw, "give at least one [[parameter]] table with key, low, high")
    parameters = []
    for i, entry in enumerate(raw):
        where = f"parameter[{i}]"
        if not isinstance(entry, dict):
            raise _error(path, where, entry, "each [[parameter]] is a table with key, low, high (log)")
        for key in entry:
            if key not in _PARAMETER_KEYS:
                raise _error(path, f"{where}.{key}", entry[key], f"unknown key ({', '.join(_PARAMETER_KEYS)})")
        key = entry.get("key")
        if not isinstance(key, str):
            raise _error(path, f"{where}.key", key, "missing or not a string (e.g. \"M.beta\")")
        low, high, log = entry.get("low"), entry.get("high"), entry.get("log", False)
        for name, value in (("low", low), ("high", high)):
            if not is_finite_number(value):
                raise _error(path, f"{where}.{name}", value, "a finite number is required")
        if not low < high:
            raise _error(path, f"{where}.high", high, f"must exceed low = {low}")
        if not isinstance(log, bool):
            raise _error(path, f"{where}.log", log, "true or false")
        if log and not low > 0:
            raise _error(path, f"{where}.low", low, "a log-scale parameter needs low > 0")
        _check_key(path, where, key, cfg)
        parameters.append(Parameter(key, float(low), float(high), log))
    keys = [p.key for p in parameters]
    if len(set(keys)) != len(keys):
        raise _error(path, "parameter", sorted({k for k in keys if keys.count(k) > 1}), "a key is searched twice")
    return Space(config=config, parameters=tuple(parameters), objective=objective, plant=strings["plant"],
                 port_map=strings["port_map"], plant_param=tuple(sorted(plant_param.items())), path=str(path),
                 text=text)


def _load_objective(path, table) -> Objective:
    if not isinstance(table, dict):
        raise _error(path, "objective", table, "a table")
    values = {}
    for key, value in table.items():
        kind = _OBJECTIVE_KEYS.get(key)
        where = f"objective.{key}"
        if kind is None:
            raise _error(path, where, value, f"unknown key ({', '.join(_OBJECTIVE_KEYS)})")
        if kind is int and not (isinstance(value, int) and not isinstance(value, bool) and 0 <= value < 2 ** 63):
            raise _error(path, where, value, "an integer >= 0 (within TOML's 64-bit range)")
        if kind is float and not (is_finite_number(value) and value > 0):
            raise _error(path, where, value, "a number > 0")
        if kind is bool and not isinstance(value, bool):
            raise _error(path, where, value, "true or false")
        if kind is list:
            if not (isinstance(value, list) and value
                    and all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in value)):
                raise _error(path, where, value, "a non-empty list of seeds (integers >= 0)")
            value = tuple(value)
        values[key] = float(value) if kind is float else value
    objective = Objective(**values)
    if objective.reaches == 0 and objective.center_out_rounds == 0:
        raise _error(path, "objective.reaches", 0, "nothing to score: give reaches or center_out_rounds")
    return objective


def _check_key(path, where, key, cfg) -> None:
    """``key`` names a number the candidate can set: of the configuration, the plant or the map."""
    if key.startswith("plant."):
        if not re.match(r"^plant\.[A-Za-z_]\w*$", key):
            raise _error(path, f"{where}.key", key, "write plant.NAME with an FMU parameter's name")
        return          # checked against the FMU when the search starts (check_parameters)
    if key.startswith("portmap."):
        m = _PORTMAP_KEY.match(key)
        if not m or int(m["index"]) > 5 or (m["section"], m["name"]) not in (
                ("inputs", "alpha"), ("afferents", "Ib"), ("afferents", "Ia"), ("afferents", "II")):
            raise _error(path, f"{where}.key", key, "write portmap.inputs.alpha.scale[i] or "
                         "portmap.afferents.{Ib,Ia,II}.{scale,offset}[i], i = 0..5")
        return
    m = _KEY.match(key)
    if not m:
        raise _error(path, f"{where}.key", key, "write SECTION.key or SECTION.key[i] (e.g. M.beta, S_A.eta[2])")
    table = cfg.values.get(m["section"])
    if not isinstance(table, dict) or m["name"] not in table:
        raise _error(path, f"{where}.key", key, f"the configuration {cfg.name} has no such key")
    value = table[m["name"]]
    if m["index"] is not None:
        index = int(m["index"])
        if not isinstance(value, (list, tuple)) or index >= len(value) or not is_finite_number(value[index]):
            raise _error(path, f"{where}.key", key, f"{m['section']}.{m['name']} is not a list of numbers that long")
    elif not is_finite_number(value):
        raise _error(path, f"{where}.key", key, f"{m['section']}.{m['name']} is not a number")


# --- a candidate ---------------------------------------------------------------------------------------
def candidate_config(space: Space, values: dict):
    """The configuration of a candidate: ``space.config`` with its configuration keys set
    (``brain.config.with_overrides``; a list entry replaces the whole list) and its ``plant.*`` keys
    as a ``[plant]`` table; returns ``(BrainConfig, plant parameters)``."""
    from brain import load_config
    from brain.config import parse_config, with_overrides

    cfg = load_config(space.config)
    overrides: dict[str, object] = {}
    plant = dict(space.plant_param)
    for key, value in values.items():
        if key.startswith("plant."):
            plant[key[len("plant."):]] = value
            continue
        if key.startswith("portmap."):
            continue
        m = _KEY.match(key)
        name = f"{m['section']}__{m['name']}"
        if m["index"] is None:
            overrides[name] = value
        else:
            current = list(overrides.get(name, cfg.values[m["section"]][m["name"]]))
            current[int(m["index"])] = value
            overrides[name] = current
    if overrides:
        cfg = with_overrides(cfg, **overrides)
    if plant:
        if "plant" in tomllib.loads(cfg.source_text):      # the file has a [plant] table: set its keys
            cfg = with_overrides(cfg, **{f"plant__{k}": v for k, v in plant.items()})
        else:                                                # else append one
            text = (cfg.source_text.rstrip("\n") + "\n\n[plant]   # plant parameters (cosim tune)\n"
                    + "".join(f"{k} = {json.dumps(v)}\n" for k, v in plant.items()))
            cfg = replace(parse_config(text, cfg.path), base=cfg.base, base_path=cfg.base_path,
                          overrides=cfg.overrides)
    return cfg, plant


def candidate_port_map(base, values: dict):
    """``base`` (a PortMap) with the candidate's ``portmap.*`` keys set; ``base`` itself if none."""
    from ..core.portmap import PortMap, Signal

    changes = [(k, v) for k, v in values.items() if k.startswith("portmap.")]
    if not changes:
        return base
    groups = {"inputs": list(base.inputs), "afferents": list(base.afferents)}
    for key, value in changes:
        m = _PORTMAP_KEY.match(key)
        name = f"{m['name']}_{m['index']}"
        group = groups[m["section"]]
        i = next(j for j, s in enumerate(group) if s.name == name)
        s = group[i]
        group[i] = Signal(s.name, s.variable, value if m["field"] == "scale" else s.scale,
                          value if m["field"] == "offset" else s.offset, s.where)
    return PortMap(**{**base.__dict__, "inputs": tuple(groups["inputs"]), "afferents": tuple(groups["afferents"])})


def objective_overrides(objective: Objective) -> dict:
    """The protocol fields of an objective's trials (over the default protocol), unpacked: the run
    file is read once for the score and removed."""
    return {"training_targets": objective.reaches, "training_presentation_s": objective.presentation_s,
            "center_out_repetitions": objective.center_out_rounds, "compression": "none"}


def objective_protocol(objective: Objective):
    """The protocol of an objective's trials (:func:`objective_overrides`)."""
    from ..core.protocols import load_protocol

    return load_protocol(**objective_overrides(objective))


def second_half_error(run) -> float:
    """The paper's fitness of one trial: the mean, over every presentation (training reaches and
    center-out phases), of the hand–target distance averaged over the presentation's second half."""
    from ..core.metrics import hand_target_distance, presentation_rows

    distance = hand_target_distance(run)
    means = []
    for rows in presentation_rows(run):
        n = rows.stop - rows.start
        if n > 1:
            half = distance[rows.start + n // 2:rows.stop]
            means.append(float(np.mean(half)))
    if not means or not np.all(np.isfinite(means)):
        raise ValueError("the trial produced no finite hand-target distance")
    return float(np.mean(means))


def evaluate(space: Space, values: dict, folder: str, plant_path, port_map) -> dict:
    """One candidate in a worker: a trial per objective seed (noise off unless the objective
    says otherwise), scored by :func:`second_half_error`; their mean is the score. Any failure is
    the worst score with its reason.

    The candidate's configuration and port map are written into ``folder`` (``candidate.toml``,
    ``candidate_portmap.toml``) and each trial is a ``TrialSpec`` naming them, so that every
    evaluation is rerun exactly by ``cosim run --spec <folder>/seed<N>/summary.json``."""
    from ..core.record import load_run
    from ..core.trial_spec import TrialSpec
    from ..trial import run_trial

    started = time.perf_counter()
    try:
        cfg, _ = candidate_config(space, values)       # its plant parameters are its [plant] table
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "candidate.toml").write_text(cfg.source_text)
        map_file = None
        if port_map is not None:
            from ..core.calibration import calibration_table
            from ..core.portmap import port_map_toml

            pm = candidate_port_map(port_map, values)
            map_file = folder / "candidate_portmap.toml"
            map_file.write_text(port_map_toml(pm, calibration=calibration_table(pm)))
        objective = space.objective
        scores = []
        for seed in objective.seeds:
            out = folder / f"seed{seed}"
            spec = TrialSpec(config=str(folder / "candidate.toml"), seed=seed, plant=plant_path,
                             port_map=None if map_file is None else str(map_file),
                             protocol_overrides=objective_overrides(objective), figures=False, progress=False,
                             ablate=() if objective.noise else ("noise",), calibrate=False)
            run_trial(spec, out, helper_threads=False, overwrite=True)
            scores.append(second_half_error(load_run(out / "run.h5")))
            (out / "run.h5").unlink(missing_ok=True)
        score, error = float(np.mean(scores)), None
        if not math.isfinite(score):
            score, error = WORST_SCORE, "non-finite score"
    except Exception as exc:  # noqa: BLE001 - a failed candidate is scored, not fatal
        score, scores, error = WORST_SCORE, [], f"{type(exc).__name__}: {' '.join(str(exc).split())}"[:500]
    return {"score": score, "seed_scores": scores, "error": error, "wall_s": time.perf_counter() - started}


# --- the journal ---------------------------------------------------------------------------------------
class Journal:
    """``DIR/journal.jsonl``: the header, then one JSON line per evaluation, each fsynced."""

    def __init__(self, path: Path, header: dict, *, resume: bool, warn=None):
        self.path = Path(path)
        self.entries: dict[str, dict] = {}
        if resume and self.path.is_file():
            self._read(header, warn)
        else:
            self._write(header, mode="w")

    def _read(self, header: dict, warn) -> None:
        data = self.path.read_bytes()
        lines = data.split(b"\n")
        complete = data.endswith(b"\n")
        records = []
        for number, line in enumerate(lines, 1):
            if not line.strip():
                continue
            try:
                records.append(json.loads(line))
            except ValueError:
                last = number == len(lines) or (number == len(lines) - 1 and not lines[-1])
                if last and not complete:
                    if warn:
                        warn(f"{self.path}: line {number} was cut short (a kill while writing); ignored, "
                             "its candidate runs again")
                    with open(self.path, "r+b") as handle:     # drop it, so appends start on a new line
                        handle.truncate(len(data) - len(line))
                    break
                raise JournalError(f"{self.path}: line {number} is damaged; move the file away to start "
                                   "the search anew, or restore it") from None
        if not records or records[0].get("type") != "header":
            raise JournalError(f"{self.path}: no header line; not a cosim tune journal")
        if records[0]["search"] != header["search"]:
            raise JournalError(f"{self.path}: written by another search (space, seed, algorithm or budget "
                               "differ); use another --out or the same arguments")
        if not complete and data and lines[-1] and self.path.stat().st_size == len(data):
            with open(self.path, "ab") as handle:     # the last line was whole but unterminated
                handle.write(b"\n")
        for record in records[1:]:
            self.entries[record["key"]] = record

    def _write(self, record: dict, mode: str = "a") -> None:
        with open(self.path, mode) as handle:
            handle.write(json.dumps(record, allow_nan=False) + "\n")
            handle.flush()
            os.fsync(handle.fileno())

    def append(self, record: dict) -> None:
        self._write(record)
        self.entries[record["key"]] = record


# --- the search ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Phase:
    algorithm: str          # "ga", "pso" or "cmaes"
    population: int
    generations: int


def plan_phases(algorithm: str, budget: int) -> list[Phase]:
    """Populations and generations within ``budget`` evaluations: the paper's populations (GA 90,
    PSO 45) and about 30 generations, both scaled by sqrt(budget / paper's budget); at least 4
    individuals and 2 generations per phase."""
    if algorithm not in ALGORITHMS:
        raise SpaceError(f"--algorithm {algorithm!r}: choose one of {', '.join(ALGORITHMS)}")
    names = algorithm.split("+")
    paper = {"ga": PAPER_GA_POPULATION, "pso": PAPER_PSO_POPULATION, "cmaes": PAPER_PSO_POPULATION}
    total = sum(paper[n] for n in names) * PAPER_GENERATIONS
    factor = math.sqrt(min(1.0, budget / total))
    populations = [max(4, round(paper[n] * factor)) for n in names]
    generations = budget // sum(populations)
    if generations < 2:
        raise SpaceError(f"--budget {budget}: too small for {algorithm} (at least {2 * sum(populations)} evaluations)")
    return [Phase(n, p, generations) for n, p in zip(names, populations)]


def _problem(space: Space):
    """A pymoo problem over the space's internal coordinates (log for log parameters)."""
    from pymoo.core.problem import Problem

    bounds = np.array([p.bounds for p in space.parameters])
    return Problem(n_var=len(space.parameters), n_obj=1, xl=bounds[:, 0], xu=bounds[:, 1])


def _algorithm(phase: Phase, space: Space, start: np.ndarray | None):
    from pymoo.algorithms.soo.nonconvex.cmaes import CMAES
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.algorithms.soo.nonconvex.pso import PSO

    if phase.algorithm == "ga":
        return GA(pop_size=phase.population, eliminate_duplicates=True)
    if phase.algorithm == "pso":
        kwargs = {} if start is None else {"sampling": start}
        return PSO(pop_size=phase.population, w=PSO_INERTIA, c1=PSO_COGNITIVE, c2=PSO_SOCIAL, adaptive=False,
                   **kwargs)
    bounds = np.array([p.bounds for p in space.parameters])
    x0 = bounds.mean(axis=1) if start is None else start[0]
    return CMAES(x0=x0, sigma=0.25, popsize=phase.population, normalize=True)


@dataclass
class TuneResult:
    best: dict
    evaluations: list
    generations: list
    out_dir: Path
    wall_s: float
    ran: int = 0
    reused: int = 0


def _values(space: Space, x) -> dict:
    return {p.key: p.from_internal(float(v)) for p, v in zip(space.parameters, x)}


def run_tune(space: Space, out_dir, *, budget: int = 200, algorithm: str = "ga+pso", seed: int = 1,
             workers: int = 2, scheduler: str | None = None, resume: bool = False, progress: bool = True,
             overwrite: bool = False) -> TuneResult:
    """Run the search (module docstring); write the journal as it goes and the outputs at the end.
    The folder is locked for this process while it runs (``cosim.core.folder_lock``)."""
    from ..core.folder_lock import FolderLock
    from ..core.stopping import stop_requests

    # SIGTERM / SIGINT between generations too: the journal is whole after every line
    with FolderLock(out_dir, what="tune folder"), stop_requests("raise"):
        return _run_tune(space, Path(out_dir), budget=budget, algorithm=algorithm, seed=seed,
                         workers=workers, scheduler=scheduler, resume=resume, progress=progress,
                         overwrite=overwrite)


def _run_tune(space: Space, out_dir: Path, *, budget, algorithm, seed, workers, scheduler, resume,
              progress, overwrite) -> TuneResult:
    from plant_fmu.build import resolve_fmu_path

    from ..core.calibration import auto_calibrated
    from ..core.portmap import load_port_map
    from .sweep import Task, ensure_plant, run_tasks, task_client

    started = time.perf_counter()
    out_dir = Path(out_dir)
    phases = plan_phases(algorithm, budget)
    journal_path = out_dir / JOURNAL
    if journal_path.exists() and not resume and not overwrite:
        raise FileExistsError(f"{out_dir} holds a search ({JOURNAL}); continue it with --resume or use another --out")
    out_dir.mkdir(parents=True, exist_ok=True)
    plant = ensure_plant(space.plant)
    fmu = resolve_fmu_path(plant)
    if any(p.key.startswith("plant.") for p in space.parameters) or space.plant_param:
        from fmpy import read_model_description

        from ..core.plant_parameters import check_parameters

        description = read_model_description(str(fmu))
        check_parameters(dict(space.plant_param), description, fmu, where=f"{space.path}: plant_param: ")
        check_parameters({p.key[6:]: p.low for p in space.parameters if p.key.startswith("plant.")}, description,
                         fmu, where=f"{space.path}: parameter: ")
    port_map = auto_calibrated(plant, space.port_map, dict(space.plant_param), objective_protocol(space.objective))
    base_map = load_port_map(port_map, fmu)
    search_id = hashlib.sha256(json.dumps({"space": space.text, "seed": seed, "algorithm": algorithm,
                                           "budget": budget, "version": JOURNAL_VERSION}).encode()).hexdigest()
    header = {"type": "header", "search": search_id, "space_file": space.path, "seed": seed,
              "algorithm": algorithm, "budget": budget, "phases": [asdict(p) for p in phases],
              "parameters": [asdict(p) for p in space.parameters]}
    say = (lambda line: print(line, file=sys.stderr)) if progress else None
    journal = Journal(journal_path, header, resume=resume, warn=lambda line: print(line, file=sys.stderr))
    if resume and journal.entries:
        print(f"cosim tune: resuming {out_dir}: {len(journal.entries)} evaluations in the journal", file=sys.stderr)
    evaluations: list[dict] = []
    generations: list[dict] = []
    counts = {"ran": 0, "reused": 0}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=sum(p.population * p.generations for p in phases), desc="tune", unit="eval",
                   dynamic_ncols=True)
    with task_client(scheduler, workers) as client:
        start = None
        problem = _problem(space)
        for phase_index, phase in enumerate(phases):
            algo = _algorithm(phase, space, start)
            algo.setup(problem, seed=seed + 1000 * phase_index, termination=("n_gen", phase.generations),
                       verbose=False)
            generation = 0
            while algo.has_next():
                pop = algo.ask()
                X = np.atleast_2d(pop.get("X"))
                keys = [f"{phase_index}{phase.algorithm}-g{generation:03d}-{i:03d}" for i in range(len(X))]
                scores = np.full(len(X), np.nan)
                tasks = []
                for i, (key, x) in enumerate(zip(keys, X)):
                    record = journal.entries.get(key)
                    if record is not None:
                        if not np.allclose(record["x"], x, rtol=0, atol=1e-12):
                            raise JournalError(f"{journal_path}: evaluation {key} has other parameters than this "
                                               "search asks for; the journal is not this search's")
                        scores[i] = record["score"]
                        counts["reused"] += 1
                        evaluations.append(record)
                        if bar is not None:
                            bar.update(1)
                    else:
                        tasks.append(Task(key, evaluate, (space, _values(space, x), str(out_dir / "evals" / key),
                                                          plant, base_map)))
                index = {key: i for i, key in enumerate(keys)}

                def record_result(task, result, error, index=index, X=X, phase=phase, generation=generation,
                                  scores=scores):
                    i = index[task.key]
                    result = result or {"score": WORST_SCORE, "seed_scores": [], "error": error, "wall_s": 0.0}
                    entry = {"key": task.key, "phase": phase.algorithm, "generation": generation, "index": i,
                             "x": [float(v) for v in X[i]], "values": _values(space, X[i]),
                             "score": float(result["score"]), "seed_scores": result["seed_scores"],
                             "error": result["error"], "wall_s": result["wall_s"]}
                    journal.append(entry)
                    evaluations.append(entry)
                    scores[i] = entry["score"]
                    counts["ran"] += 1
                    if bar is not None:
                        low = min(e["score"] for e in evaluations)
                        bar.set_postfix_str(f"best {100 * low:.2f} cm", refresh=False)
                        bar.update(1)

                if tasks:
                    run_tasks(tasks, client=client, progress=False, report=False, on_result=record_result)
                pop.set("F", scores.reshape(-1, 1))
                algo.tell(infills=pop)
                generations.append({"phase": phase.algorithm, "generation": generation,
                                    "best": float(np.min([e["score"] for e in evaluations])),
                                    "scores": scores.tolist(), "x": X.tolist()})
                generation += 1
            final = algo.pop if getattr(algo, "pop", None) is not None else algo.opt
            ordered = final[np.argsort(final.get("F")[:, 0])]
            if phase_index + 1 < len(phases):
                next_size = phases[phase_index + 1].population
                start = np.atleast_2d(ordered.get("X"))[:next_size]
    if bar is not None:
        bar.close()
    ok = [e for e in evaluations if e["error"] is None] or evaluations
    best = min(ok, key=lambda e: e["score"])
    result = TuneResult(best=best, evaluations=evaluations, generations=generations, out_dir=out_dir,
                        wall_s=time.perf_counter() - started, ran=counts["ran"], reused=counts["reused"])
    rerun = write_outputs(space, result, base_map, header)
    if say:
        say(f"cosim tune: best score {100 * best['score']:.2f} cm after {len(evaluations)} evaluations "
            f"({counts['ran']} run now, {counts['reused']} from the journal) -> {out_dir / 'best.toml'}; "
            f"in full: {rerun}")
    return result


def rerun_command(space: Space, out: Path, tuned_map: bool) -> str:
    """The ``cosim run`` of the best candidate in full: its configuration, the space's plant and the
    map it ran through (``best_portmap.toml`` where interface terms were searched), and ``--gain 1``:
    candidates are scored at the configuration's own slopes (the slopes may be what is searched),
    while a plant other than arm6 defaults to ``--gain auto``, which would move them."""
    from shlex import quote

    parts = ["cosim run", f"--config {quote(str(out / 'best.toml'))}"]
    if space.plant is not None:
        parts.append(f"--plant {quote(str(space.plant))}")
    if tuned_map:
        parts.append(f"--port-map {quote(str(out / 'best_portmap.toml'))}")
    elif space.port_map is not None:
        parts.append(f"--port-map {quote(str(space.port_map))}")
    return " ".join(parts + ["--gain 1"])


def write_outputs(space: Space, result: TuneResult, base_map, header: dict) -> str:
    """best.toml (and best_portmap.toml), best.json, convergence.png, parameters.png, report.md;
    returns the command that reruns the best candidate in full (:func:`rerun_command`)."""
    from ..core.calibration import _write_atomic, calibration_table
    from ..core.portmap import port_map_toml

    out = result.out_dir
    best = result.best
    cfg, plant = candidate_config(space, best["values"])
    tuned_map = candidate_port_map(base_map, best["values"])
    rerun = rerun_command(space, out, tuned_map is not base_map)
    note = (f"# Best candidate of `cosim tune {space.path}` (score {100 * best['score']:.3f} cm, evaluation "
            f"{best['key']}); {rerun} reruns it in full\n")
    _write_atomic(out / "best.toml", note + cfg.source_text)
    if tuned_map is not base_map:
        _write_atomic(out / "best_portmap.toml", port_map_toml(tuned_map, header=note.strip("# \n"),
                                                               calibration=calibration_table(base_map)))
    summary = {"score_m": best["score"], "score_cm": 100 * best["score"], "parameters": best["values"],
               "evaluation": best["key"], "evaluations": len(result.evaluations), "run_now": result.ran,
               "from_journal": result.reused, "failed": sum(e["error"] is not None for e in result.evaluations),
               "wall_s": result.wall_s, "plant_parameters": plant, "search": header,
               "objective": asdict(space.objective)}
    _write_atomic(out / "best.json", json.dumps(summary, indent=2) + "\n")
    _figures(space, result)
    lines = [f"# cosim tune: {space.path}", "",
             f"Configuration `{space.config}`, plant `{space.plant or 'models/arm6.fmu'}`, algorithm "
             f"{header['algorithm']} (phases: " + ", ".join(f"{p['algorithm']} {p['population']} x "
                                                           f"{p['generations']}" for p in header["phases"])
             + f"), seed {header['seed']}, budget {header['budget']}.", "",
             f"Objective: {space.objective.reaches} reaches of {space.objective.presentation_s:g} s and "
             f"{space.objective.center_out_rounds} center-out rounds, seeds {list(space.objective.seeds)}, noise "
             f"{'on' if space.objective.noise else 'off'}; score = mean hand-target distance over each "
             "presentation's second half.", "",
             f"**Best: {100 * best['score']:.3f} cm** ({best['key']}), {len(result.evaluations)} evaluations "
             f"({summary['failed']} failed), {result.wall_s:.0f} s. In full: `{rerun}`.", "",
             "| parameter | low | high | best |", "|---|---|---|---|"]
    lines += [f"| {p.key} | {p.low:g} | {p.high:g} | {best['values'][p.key]:.6g} |" for p in space.parameters]
    lines += ["", "| phase | generation | best so far (cm) | generation's median (cm) |", "|---|---|---|---|"]
    lines += [f"| {g['phase']} | {g['generation']} | {100 * g['best']:.3f} | {100 * np.median(g['scores']):.3f} |"
              for g in result.generations]
    lines += ["", "![convergence](convergence.png)", "", "![parameters](parameters.png)", ""]
    _write_atomic(out / "report.md", "\n".join(lines))
    return rerun


def _figures(space: Space, result: TuneResult) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import ScalarFormatter

    gens = result.generations
    step = np.arange(len(gens))
    fig, ax = plt.subplots(figsize=(7, 4))
    scores = [100 * np.asarray(g["scores"]) for g in gens]
    ax.fill_between(step, [np.percentile(s, 10) for s in scores], [np.percentile(s, 90) for s in scores],
                    alpha=0.3, label="population 10-90 %")
    ax.plot(step, [np.median(s) for s in scores], label="population median")
    ax.plot(step, [100 * g["best"] for g in gens], "k", lw=2, label="best so far")
    for i in range(1, len(gens)):
        if gens[i]["phase"] != gens[i - 1]["phase"]:
            ax.axvline(i - 0.5, color="grey", ls=":")
    ax.set_xlabel("generation (all phases)")
    ax.set_ylabel("score: mean hand-target distance (cm)")
    ax.set_yscale("log")
    ax.yaxis.set_major_formatter(ScalarFormatter())
    ax.legend()
    ax.set_title("cosim tune: convergence")
    fig.tight_layout()
    fig.savefig(result.out_dir / "convergence.png", dpi=110)
    plt.close(fig)
    n = len(space.parameters)
    fig, axes = plt.subplots(n, 1, figsize=(7, 2.2 * n), squeeze=False)
    for j, (p, ax) in enumerate(zip(space.parameters, axes[:, 0])):
        for i, g in enumerate(gens):
            values = [p.from_internal(x[j]) for x in g["x"]]
            ax.plot([i] * len(values), values, ".", color="C0", alpha=0.4)
        ax.plot(step, [result.best["values"][p.key]] * len(step), "k--", lw=1, label="best")
        ax.axhline(p.low, color="r", lw=0.8)
        ax.axhline(p.high, color="r", lw=0.8)
        if p.log:
            ax.set_yscale("log")
            ax.yaxis.set_major_formatter(ScalarFormatter())
        ax.set_ylabel(p.key)
    axes[-1, 0].set_xlabel("generation (all phases); red: bounds")
    fig.tight_layout()
    fig.savefig(result.out_dir / "parameters.png", dpi=110)
    plt.close(fig)
