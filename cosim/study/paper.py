"""``cosim paper``: the whole study of the paper as independent Dask tasks, then ``report.md``.

Tasks (all through :func:`cosim.study.sweep.run_tasks`, so a rerun skips what has finished):

* ``trials/<config>_seed<N>/``: every (configuration, seed) trial, stages training, center-out
  and PD drift (``PAPER_STAGES``), analysed in the worker (``analysis.json``,
  ``cosim.study.trial_analysis``); the first seed's folder keeps the figures of Figs. 2–4.
* ``mass/<config>_seed<first>/``: once per configuration, training, center-out, then the light
  and heavy arm (``MASS_STAGES``), analysed likewise.
* ``fields/<config>/<condition>.json``: once per configuration, every condition of the
  isolated-cord direction fields (``cosim.study.direction_fields``), then ``analysis.json`` (γ and its
  bootstrap, computed here once all conditions are in).
* ``ablations/<config>_no-<element>_seed<N>/``: each applicable element removed (Appendix "The
  model fails when elements are removed"), ``--ablation-seeds`` seeds, training and center-out;
  the intact reference is the main trials of the same seeds.

Each task writes ``task.json`` (or its condition file) last: its presence marks it finished.
The ``*.h5`` results files are deleted once analysed unless ``keep_run_files``.
Then :func:`write_report` puts our numbers beside the paper's (``report.md``) and draws the
figures of Figs. 5–9 into ``figures/`` (``cosim.study.paper_figures``).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from functools import cached_property
from pathlib import Path

from ..cli_options import PROTOCOL_OPTIONS, add_plant_protocol_options, at_least_one, count, protocol_overrides
from ..core.jsonsafe import nested_get
from ..core.protocols import DEFAULT_STAGES, MASS_STAGES, PAPER_STAGES, Protocol
from ..core.trial_spec import TrialSpec
from .configs import CONFIG_NUMBERS, config_number, config_source, study_config  # noqa: F401 - part of this module's API
from .sweep import Task, TaskRun, ensure_plant, gain_label, parse_seeds, run_tasks, seed_table, trial_dir

DEFAULT_OUT = Path("results") / "paper"
VARIANTS = ("text", "as-run")
"""``--variant``: "text" runs the configurations as given (the paper's text, project decision 2);
"as-run" adds, right after each configuration that has one, its ``NAME@as-run`` variant (what the
authors' batch actually ran, ``models/configs/as_run/``), so the report shows both rows."""


def with_variant(configs, variant: str = "text") -> tuple[str, ...]:
    """``configs`` for ``--variant``: each followed by its ``@as-run`` variant where one exists
    (``("static", "mixed")`` -> ``("static", "static@as-run", "mixed", "mixed@as-run")``)."""
    from brain.config import config_variants

    if variant not in VARIANTS:
        raise ValueError(f"unknown --variant {variant!r}; use one of {', '.join(VARIANTS)}")
    out: list[str] = []
    for config in configs:
        extra = f"{config}@{variant}"
        for name in (config, extra if extra in config_variants(variant) else None):
            if name is not None and name not in out:
                out.append(name)
    return tuple(out)
ABLATIONS = ("dh", "ic", "act", "noise", "ia_ib", "agonist_antagonist")
ABLATION_LABELS = {"dh": "no differential Hebbian learning", "ic": "no input-correlation learning",
                   "act": "no ACT", "noise": "no noise", "ia_ib": "no Ia/Ib (II instead)",
                   "agonist_antagonist": "no agonist-antagonist links"}
SHORT_PROTOCOL = dict(training_targets=2, training_presentation_s=2.0, center_out_repetitions=1,
                      center_out_hold_s=1.0, drift_repetitions=1, drift_hold_s=1.0,
                      fields_grid_points=3, fields_duration_s=0.3, fields_bootstrap_iterations=50)
"""``--short``: a protocol of ~40 simulated s per trial for smoke tests and CI (not the paper's)."""


# --- the paper's numbers ------------------------------------------------------------------------

@dataclass(frozen=True)
class PaperRow:
    """One measurement of the paper's Appendix table "Comparison of the 5 configurations" (or the
    Results text): per configuration number, (mean, sd) — sd None where the paper gives a single
    value. ``ours``: how our value is read from a trial (see ``_ours``); ``per_unit`` rows pool
    the units of every trial (the paper's sd is over the units of one trial)."""
    key: str
    label: str
    paper: dict
    ours: str
    note: str = ""
    sd_scale: float = 1.0


PAPER_ROWS = (
    PaperRow("failed_reaches", "Failed reaches before the first success",
             {1: (1.8, 2), 2: (1.2, .9), 3: (0, 0), 4: (1.6, 1.3), 5: (4, 2.5)}, "failed_reaches"),
    PaperRow("center_out_error", "Center-out error (cm)",
             {1: (3.3, .01), 2: (2.9, .001), 3: (2.9, .0003), 4: (3, .008), 5: (2.8, .0007)},
             "center_out_error", sd_scale=100.0,
             note="the printed sd looks like metres next to a mean in cm ([RD]'s batch for config "
                  "1 has error_r 0.033 ± 0.010 m, notes §5); the band uses sd × 100"),
    PaperRow("n_tuned", "M units tuned to direction",
             {1: (11.8, .4), 2: (12, 0), 3: (12, 0), 4: (12, 0), 5: (12, 0)}, "n_tuned"),
    PaperRow("r2", "R² for predicted PD (original's definition)",
             {1: (.74, .18), 2: (.88, .14), 3: (.86, .01), 4: (.89, .06), 5: (.82, .03)},
             "r2_original"),
    PaperRow("main_axis", "PD distribution main axis (deg, original's definition)",
             {1: (59, 7), 2: (52, 2), 3: (54, .5), 4: (60, 3), 5: (58, 1)}, "main_axis_original"),
    PaperRow("pd_drift", "PD drift angle (deg, M units)",
             {1: (3.3, 2.4), 2: (4.9, 2.1), 3: (.3, .2), 4: (1.8, 1.3), 5: (7, 6)}, "pd_drift",
             note="paper: the 12 units of one trial; ours: the units of every trial pooled"),
    PaperRow("muscle_pd_drift", "Muscle PD drift angle (deg, tension A units)",
             {1: (3.8, 2.1), 2: (6.4, 2.9), 3: (.2, .2), 4: (11.4, 15.2), 5: (27.7, 34.5)},
             "muscle_pd_drift", note="paper: the 6 muscles of one trial; ours: pooled"),
    PaperRow("drift_error", "Center-out error, 10 targets (cm)",
             {1: (3, None), 2: (3.6, None), 3: (2.9, None), 4: (2.6, None), 5: (4.5, None)},
             "drift_error"),
    PaperRow("jpca", "Variance in first jPCA plane (original's eigenvalue share, 0.2 s window)",
             {1: (.42, .04), 2: (.42, .04), 3: (.46, .03), 4: (.45, .04), 5: (.47, .07)},
             "jpca_share_original"),
    PaperRow("light_error", "Center-out error, light arm (cm)",
             {1: (2.5, None), 2: (3.2, None), 3: (3, None), 4: (6.1, None), 5: (2.9, None)},
             "light_error"),
    PaperRow("heavy_error", "Center-out error, heavy arm (cm)",
             {1: (2.4, None), 2: (3.3, None), 3: (2.9, None), 4: (5.6, None), 5: (3.2, None)},
             "heavy_error"),
)

OURS_ONLY_ROWS = (
    ("r2_paper", "R² for predicted PD (paper's definition)"),
    ("main_axis_paper", "PD main axis (deg, paper's definition)"),
    ("jpca_variance_paper", "jPCA: variance fraction in the first plane (paper's definition, 50 ms window)"),
    ("jpca_variance_original_window", "jPCA: variance fraction (0.2 s window)"),
    ("jpca_share_paper_window", "jPCA: original's eigenvalue share (50 ms window)"),
    ("jpca_frequency", "jPCA: rotation frequency of the first plane (Hz, 50 ms window)"),
    ("alpha_pd_drift", "α PD drift angle (deg)"),
    ("error_last4", "Mean error of the last 4 training presentations (cm)"),
    ("final_1s_error", "Center-out error, last 1 s of each reach (cm)"),
)

# Results "Spinal stimulation ..." and Appendix "Variations": gamma_global and the shuffled mean.
PAPER_FIELDS = {1: {"gamma_global_deg": 13.5, "shuffled_mean_deg": 37.6},
                4: {"gamma_global_deg": 19.8, "shuffled_mean_deg": 72.3}}

# Appendix "The model fails when elements are removed" (5 trials each, one-sided t-test).
PAPER_ABLATIONS = {
    ("dh", 1): "last-4 error 22 ± 10 cm, p = 0.028; no trial learned",
    ("dh", 2): "last-4 error 22 ± 4 cm, p < 0.001; no trial learned",
    ("dh", 4): "last-4 error 24 ± 9 cm, p < 0.001; no trial learned",
    ("dh", 5): "last-4 error 22 ± 5 cm, p < 0.001; no trial learned",
    ("ic", 1): "A→C and A→M frozen: center-out error maybe slightly higher",
    ("ic", 2): "center-out error about doubled, p < 0.001",
    ("ic", 4): "center-out error about doubled, p < 0.001",
    ("ic", 5): "seemingly unaffected",
    ("act", 1): "learns; failed reaches about 3 times, p < 0.001",
    ("act", 2): "learns; seemingly unaffected",
    ("act", 4): "learns; center-out error about doubled (p < 0.001), failed reaches up (p = .016)",
    ("act", 5): "learns; seemingly unaffected",
    ("noise", 1): "learns normally; failed reaches 2.5 → 6.4, p = 0.001",
    ("noise", 2): "learned in 1 trial of 5; center-out error 15 ± 8 cm, p < 0.001",
    ("noise", 4): "no trial learned; center-out error 17 ± 11 cm, p < 0.001",
    ("noise", 5): "no trial learned; center-out error 9 ± 3 cm, p < 0.001",
    ("ia_ib", 1): "prevents reaching (except one trial)",
    ("ia_ib", 2): "prevents reaching",
    ("ia_ib", 3): "prevents reaching",
    ("ia_ib", 4): "prevents reaching",
    ("ia_ib", 5): "learns; last-4 and center-out errors higher, p < 0.001",
    ("agonist_antagonist", 1): "prevented reaching in 5 trials",
    ("agonist_antagonist", 2): "prevented reaching in 0 trials; center-out error not higher",
    ("agonist_antagonist", 3): "prevented reaching in 0 trials; center-out error not higher",
    ("agonist_antagonist", 4): "prevented reaching in 3 trials; center-out error higher",
    ("agonist_antagonist", 5): "prevented reaching in 2 trials; center-out error higher",
}
# the Appendix's numbers with an sd, for the ±2σ check: (ablation, config, metric) -> (mean, sd)
PAPER_ABLATION_VALUES = {
    ("dh", 1, "error_last4_cm"): (22, 10), ("dh", 2, "error_last4_cm"): (22, 4),
    ("dh", 4, "error_last4_cm"): (24, 9), ("dh", 5, "error_last4_cm"): (22, 5),
    ("noise", 2, "center_out_error_cm"): (15, 8), ("noise", 4, "center_out_error_cm"): (17, 11),
    ("noise", 5, "center_out_error_cm"): (9, 3),
}


# --- the plan -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class PaperPlan:
    """What ``cosim paper`` runs (see the module docstring). ``trial``: what every trial of the
    study shares (plant, port map, plant parameters, protocol and its overrides, calibration,
    whether the results files are kept), a ``TrialSpec`` whose configuration, seed, stages,
    ablations and gain each task sets."""
    configs: tuple[str, ...]
    seeds: tuple[int, ...]
    out_dir: Path = DEFAULT_OUT
    trial: TrialSpec = field(default_factory=lambda: TrialSpec(keep_run_files=False, progress=False))
    ablation_seeds: tuple[int, ...] = (1, 2, 3, 4, 5)
    ablations: tuple[str, ...] = ABLATIONS
    mass: bool = True
    fields: bool = True
    short: bool = False
    gain: str = "1"                  # "1" (the configurations' own slopes), a multiplier, or "auto"
    margin_deg: float | None = None  # --gain-margin-target for "auto"

    @cached_property
    def protocol(self) -> Protocol:
        """The study's protocol (``trial.load_protocol``)."""
        return self.trial.load_protocol()

    @property
    def mass_seed(self) -> int:
        return self.seeds[0]


def applicable_ablations(config) -> tuple[str, ...]:
    """The ablations that remove something from ``config``: ``dh``/``ic`` where it has such
    plastic synapses, ``noise`` where a population is noisy, ``act`` where ACT triggers
    adaptation; ``ia_ib`` and ``agonist_antagonist`` always."""
    from brain import load_config
    from brain.spec import DH, IC, build_spec

    spec = build_spec(load_config(config_source(config)))
    rules = {p.rule for p in spec.projections}
    found = []
    if DH in rules:
        found.append("dh")
    if IC in rules:
        found.append("ic")
    if any(p.adapt_amp > 0 for p in spec.populations):
        found.append("act")
    if any(p.noise_sigma > 0 for p in spec.populations):
        found.append("noise")
    return tuple(a for a in ABLATIONS if a in found or a in ("ia_ib", "agonist_antagonist"))


def _plan_gains(plan: PaperPlan, plant, maps: dict, progress: bool = True) -> dict:
    """(multiplier, how it was chosen) per configuration: once per configuration, reused by
    its trials, mass-change trials and ablations (so an ablation changes only what it removes)."""
    from ..linear.gain import choose_gain, parse_gain, stderr_report

    gain = parse_gain(plan.gain)
    if gain != "auto":
        return {config: (gain, None) for config in plan.configs}
    gains = {}
    for config in plan.configs:
        choice = choose_gain(config_source(config), plant_path=plant, port_map=maps[config], protocol=plan.protocol,
                             margin_deg=plan.margin_deg, report=stderr_report(progress))
        gains[config] = (choice.multiplier, choice.as_dict())
    return gains


def _folders(plan: PaperPlan) -> dict:
    out = Path(plan.out_dir)
    return {"trials": out / "trials", "mass": out / "mass", "fields": out / "fields",
            "ablations": out / "ablations", "figures": out / "figures"}


def trial_task(spec: TrialSpec, folder: str) -> dict:
    """One trial in a worker: ``cosim.trial.run_trial`` of ``spec`` (analysed when ``spec.analyse``;
    its ``*.h5`` files removed unless ``spec.keep_run_files``), then ``task.json`` (the done file)
    with the summary's main numbers."""
    from ..trial import run_trial

    summary = run_trial(spec, folder, helper_threads=False)
    keys = ("config", "seed", "ablate", "learned", "error_last4_m", "failed_reaches",
            "first_success", "center_out_error_cm", "center_out_target_final_1s_error_cm",
            "simulated_s", "wall_s")
    done = {k: summary.get(k) for k in keys}
    done["stages"] = list(spec.stages)
    done["gain"] = summary["gain"]["multiplier"]
    done["stage_errors_cm"] = {s: v.get("center_out_error_cm")
                               for s, v in summary.get("stages", {}).items()}
    from .trial_analysis import write_analysis

    write_analysis(done, Path(folder) / "task.json")
    return done


def plan_tasks(plan: PaperPlan, progress: bool = True) -> list[Task]:
    """Every task of the plan, the long ones first (Dask starts them in this order)."""
    from brain import load_config
    from brain.spec import spinal_sites

    from ..core.trial_setup import spec_port_map
    from .direction_fields import condition_name, condition_task, field_conditions

    dirs = _folders(plan)
    fields = asdict(plan.protocol)
    trial = plan.trial.replace(progress=False)      # the bar is the study's, not each trial's
    plant = ensure_plant(trial.plant)
    # the direction fields and the gain choice use each configuration's resolved map; the trials
    # resolve theirs from the spec (the calibration cached here)
    say = (lambda line: print(line, file=sys.stderr)) if progress else None
    maps = {}
    for config in plan.configs:
        resolved = spec_port_map(trial.replace(config=config_source(config)), plan.protocol, report=say)
        maps[config] = str(resolved) if resolved is not None else None
    gains = _plan_gains(plan, plant, maps, progress)
    label = gain_label(plan.gain)

    def spec(config, seed, stages, ablate, analyse, figures):
        multiplier, choice = gains[config]
        return trial.replace(config=config_source(config), seed=seed, stages=stages, ablate=ablate,
                             analyse=analyse, figures=figures, gain=multiplier, gain_choice=choice)

    tasks: list[Task] = []
    if plan.mass:
        for config in plan.configs:
            folder = trial_dir(dirs["mass"], config, plan.mass_seed, gain=label)
            tasks.append(Task(f"mass-{folder.name}", trial_task,
                              (spec(config, plan.mass_seed, MASS_STAGES, (), True, False), str(folder)),
                              folder / "task.json", folder))
    intact = sorted(set(plan.seeds) | (set(plan.ablation_seeds) if plan.ablations else set()))
    for config in plan.configs:
        for seed in intact:
            folder = trial_dir(dirs["trials"], config, seed, gain=label)
            tasks.append(Task(f"trial-{folder.name}", trial_task,
                              (spec(config, seed, PAPER_STAGES, (), True, seed == plan.seeds[0]), str(folder)),
                              folder / "task.json", folder))
    for config in plan.configs:
        for ablation in (a for a in applicable_ablations(config) if a in plan.ablations):
            for seed in plan.ablation_seeds:
                folder = trial_dir(dirs["ablations"], config, seed, (ablation,), gain=label)
                tasks.append(Task(f"ablation-{folder.name}", trial_task,
                                  (spec(config, seed, DEFAULT_STAGES, (ablation,), False, False), str(folder)),
                                  folder / "task.json", folder))
    if plan.fields:
        for config in plan.configs:
            _, _, n_sites = spinal_sites(load_config(config_source(config)))
            for sites in field_conditions(n_sites):
                out_file = dirs["fields"] / config / f"{condition_name(sites)}.json"
                tasks.append(Task(f"field-{config}-{condition_name(sites)}", condition_task,
                                  (config_source(config), sites, str(out_file), fields, plant, maps[config],
                                   plan.seeds[0]), out_file, None))
    return tasks


def _describe(task: Task, result: dict) -> str:
    if task.key.startswith("field-"):
        return f"{task.key}: |D| {result.get('mean_displacement_cm', float('nan')):.2f} cm"
    co = result.get("center_out_error_cm")
    return f"{task.key}: center-out {float('nan') if co is None else co:.2f} cm"


@dataclass
class PaperOutcome:
    report: Path
    tasks: TaskRun
    wall_s: float
    outside: list = field(default_factory=list)


def run_paper(plan: PaperPlan, *, scheduler: str | None = None, workers: int = 2,
              progress: bool = True, run: bool = True) -> PaperOutcome:
    """Run (or, with ``run=False``, only collect) every task of ``plan``, analyse the direction
    fields, write ``report.md`` and the figures; return what happened."""
    from .direction_fields import analyse_fields

    start = time.perf_counter()
    out = Path(plan.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tasks = plan_tasks(plan, progress)
    if run:
        outcome = run_tasks(tasks, scheduler=scheduler, workers=workers, progress=progress,
                            desc="paper", describe=_describe)
    else:
        outcome = run_tasks([t for t in tasks if Path(t.done_file).is_file()], progress=False)
    field_errors = {}
    if plan.fields:
        for config in plan.configs:
            folder = _folders(plan)["fields"] / config
            if not all(outcome.results.get(t.key) is not None for t in tasks
                       if t.key.startswith(f"field-{config}-")):
                continue
            try:
                analyse_fields(folder, config, plan.protocol, seed=plan.seeds[0])
            except (ValueError, FileNotFoundError) as why:
                field_errors[config] = str(why)
    wall = time.perf_counter() - start
    report, outside = write_report(plan, outcome, wall_s=wall, field_errors=field_errors)
    return PaperOutcome(report=report, tasks=outcome, wall_s=wall, outside=outside)


# --- collecting results -------------------------------------------------------------------------

def _read_json(path: Path):
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def _ours(kind: str, trial: dict, mass: dict | None):
    """Our value(s) of one measurement from one trial's task and analysis (None: not available);
    lists for the per-unit measurements."""
    task, analysis = trial.get("task") or {}, trial.get("analysis") or {}
    co, drift = analysis.get("center_out", {}), analysis.get("drift", {})
    def cm(v):
        return None if v is None else 100 * v

    table = {
        "failed_reaches": lambda: task.get("failed_reaches"),
        "center_out_error": lambda: task.get("center_out_error_cm"),
        "n_tuned": lambda: nested_get(co, "tuning", "n_tuned"),
        "r2_original": lambda: nested_get(co, "tuning", "r2_original"),
        "r2_paper": lambda: nested_get(co, "tuning", "r2_paper"),
        "main_axis_original": lambda: nested_get(co, "tuning", "main_axis_original_deg"),
        "main_axis_paper": lambda: nested_get(co, "tuning", "main_axis_paper_deg"),
        "pd_drift": lambda: drift.get("m_drift_deg"),
        "muscle_pd_drift": lambda: drift.get("tension_drift_deg"),
        "alpha_pd_drift": lambda: drift.get("alpha_drift_deg"),
        "drift_error": lambda: drift.get("error_cm"),
        "jpca_share_original": lambda: nested_get(co, "jpca", "original", "eigenvalue_share_original"),
        "jpca_share_paper_window": lambda: nested_get(co, "jpca", "paper", "eigenvalue_share_original"),
        "jpca_variance_paper": lambda: nested_get(co, "jpca", "paper", "variance_fraction"),
        "jpca_variance_original_window": lambda: nested_get(co, "jpca", "original", "variance_fraction"),
        "jpca_frequency": lambda: nested_get(co, "jpca", "paper", "rotation_frequency_hz"),
        "error_last4": lambda: cm(task.get("error_last4_m")),
        "final_1s_error": lambda: task.get("center_out_target_final_1s_error_cm"),
        "light_error": lambda: nested_get(mass, "analysis", "light", "error_cm") if mass else None,
        "heavy_error": lambda: nested_get(mass, "analysis", "heavy", "error_cm") if mass else None,
    }
    return table[kind]()


def collect(plan: PaperPlan) -> dict:
    """Everything finished on disk: {'trials': {config: [trial...]}, 'mass': {config: trial},
    'fields': {config: analysis}, 'ablations': {(config, ablation): [task...]}}; a trial is
    {'seed', 'task', 'analysis', 'folder'}."""
    dirs = _folders(plan)
    label = gain_label(plan.gain)

    def trial(folder: Path, seed: int):
        task = _read_json(folder / "task.json")
        if task is None:
            return None
        return {"seed": seed, "task": task, "analysis": _read_json(folder / "analysis.json"),
                "folder": folder}

    data = {"trials": {}, "intact": {}, "mass": {}, "fields": {}, "ablations": {}}
    for config in plan.configs:
        found = [trial(trial_dir(dirs["trials"], config, s, gain=label), s) for s in plan.seeds]
        data["trials"][config] = [t for t in found if t is not None]
        found = [trial(trial_dir(dirs["trials"], config, s, gain=label), s) for s in plan.ablation_seeds]
        data["intact"][config] = [t for t in found if t is not None]
        data["mass"][config] = trial(trial_dir(dirs["mass"], config, plan.mass_seed, gain=label),
                                     plan.mass_seed)
        data["fields"][config] = _read_json(dirs["fields"] / config / "analysis.json")
        for ablation in applicable_ablations(config):
            if ablation not in plan.ablations:
                continue
            found = [trial(trial_dir(dirs["ablations"], config, s, (ablation,), gain=label), s)
                     for s in plan.ablation_seeds]
            data["ablations"][(config, ablation)] = [t for t in found if t is not None]
    return data


def _values(kind, trials, mass=None) -> list[float]:
    values = []
    for t in trials:
        v = _ours(kind, t, mass)
        if v is None:
            continue
        values.extend(float(x) for x in (v if isinstance(v, list) else [v]) if x is not None)
    return values


# --- the report ---------------------------------------------------------------------------------

def _fmt(x, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    if x == 0:
        return "0"
    return f"{x:.{digits}g}"


def _mean_sd(values) -> tuple[float, float] | None:
    from ..analysis.stats import mean_sd

    if not values:
        return None
    m = mean_sd(values)
    return m.mean, m.sd


def comparison_rows(plan: PaperPlan, data: dict) -> list[dict]:
    """One row per (measurement, configuration): paper mean/sd, ours mean/sd/n, inside ±2σ."""
    from ..analysis.stats import inside_paper_band

    rows = []
    for spec in PAPER_ROWS:
        for config in plan.configs:
            number = config_number(config)
            if number not in spec.paper:
                continue
            paper_mean, paper_sd = spec.paper[number]
            if spec.ours in ("light_error", "heavy_error"):
                mass = data["mass"].get(config)
                values = _values(spec.ours, [mass] if mass else [], mass)
            else:
                values = _values(spec.ours, data["trials"][config])
            ours = _mean_sd(values)
            inside = None
            if ours is not None and paper_sd is not None:
                inside = inside_paper_band(ours[0], paper_mean, paper_sd * spec.sd_scale)
            rows.append({"key": spec.key, "label": spec.label, "config": config, "number": number,
                         "paper_mean": paper_mean, "paper_sd": paper_sd, "ours": ours,
                         "n": len(values), "inside": inside, "note": spec.note,
                         "sd_scale": spec.sd_scale})
    return rows


def _paper_cell(row) -> str:
    if row["paper_sd"] is None:
        return _fmt(row["paper_mean"])
    return f"{_fmt(row['paper_mean'])} ± {_fmt(row['paper_sd'])}"


def _ours_cell(ours) -> str:
    return "–" if ours is None else f"{_fmt(ours[0])} ± {_fmt(ours[1], 2)}"


def _inside_cell(inside) -> str:
    return {True: "yes", False: "**no**", None: "n/a"}[inside]


def write_report(plan: PaperPlan, outcome: TaskRun, *, wall_s: float, field_errors=None):
    """``report.md`` and ``figures/``; returns (report path, rows outside the paper's ±2σ)."""
    from ..analysis.stats import inside_paper_band, one_sided_t_test
    from .paper_figures import make_paper_figures

    out = Path(plan.out_dir)
    data = collect(plan)
    rows = comparison_rows(plan, data)
    outside = [r for r in rows if r["inside"] is False and r["sd_scale"] == 1.0]
    figures = make_paper_figures(plan, data, _folders(plan)["figures"])
    task_wall = sum(float(r.get("wall_s") or 0.0) for r in outcome.results.values()
                    if isinstance(r, dict))
    p = plan.protocol
    which = "**shortened** (not the paper's)" if plan.short else "the paper's"
    ran_wall = sum(float(outcome.results[k].get("wall_s") or 0) for k in outcome.ran
                   if isinstance(outcome.results.get(k), dict))
    lines = [
        "# Reproduction report: Verduzco-Flores & De Schutter (2022)", "",
        f"Configurations {', '.join(f'{config_number(c)} {c}' for c in plan.configs)}; "
        f"seeds {_seed_text(plan.seeds)}; ablation seeds {_seed_text(plan.ablation_seeds)}; "
        f"protocol: {which} ({p.training_targets} × {p.training_presentation_s:g} s training, "
        f"{p.center_out_targets} × {p.center_out_repetitions} center-out reaches of "
        f"{p.center_out_hold_s:g} s, drift {p.drift_targets} × {p.drift_repetitions}).", "",
        f"This call, up to this report: {wall_s:.0f} s wall; tasks run now {len(outcome.ran)}, "
        f"skipped as finished {len(outcome.skipped)}, failed {len(outcome.failed)}; the tasks run now took "
        f"{ran_wall:.0f} s of worker time (all finished tasks: {task_wall:.0f} s).", "",
        "Slope multiplier k of M and S_A (`--gain " + str(plan.gain) + "`): " + _gain_text(outcome)
        + ".", "",
        *_variant_note(plan.configs),
        "Like-with-like: the paper's numbers came from the original code, so the rows compare "
        "them with our `original` variants (docs/analysis.md); the paper's own definitions are "
        "in the second table. σ: population sd over trials (ddof 0).", "",
        "## 1. The paper's table beside ours",
        "",
        "Appendix \"Comparison of the 5 configurations\" and the Results text. *inside ±2σ*: "
        "|ours − paper| ≤ 2 σ_paper; n/a where the paper gives a single value.", "",
        "| measurement | config | paper (mean ± σ) | ours (mean ± σ) | n | inside ±2σ |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['label']} | {r['number']} {r['config']} | {_paper_cell(r)} | "
                     f"{_ours_cell(r['ours'])} | {r['n']} | {_inside_cell(r['inside'])} |")
    notes = sorted({(r["label"], r["note"]) for r in rows if r["note"]})
    lines += [""] + [f"- {label}: {note}." for label, note in notes]

    lines += ["", "Learned (last-4 error < 10 cm) and bimodality (\"in every simulation the PD "
              "distribution showed significant bimodality\"):", "",
              "| config | learned: paper | learned: ours | bimodal, paper's test | bimodal, original's check |",
              "|---|---|---|---|---|"]
    for config in plan.configs:
        trials = data["trials"][config]
        learned = sum(bool(t["task"].get("learned")) for t in trials)
        bim = [nested_get(t["analysis"], "center_out", "tuning", "bimodality_paper", "bimodal") for t in trials]
        bio = [nested_get(t["analysis"], "center_out", "tuning", "bimodality_original", "bimodal") for t in trials]
        lines.append(f"| {config_number(config)} {config} | "
                     f"{'19/20' if config == 'spinal' else '20/20'} | {learned}/{len(trials)} | "
                     f"{sum(bool(b) for b in bim)}/{sum(b is not None for b in bim)} | "
                     f"{sum(bool(b) for b in bio)}/{sum(b is not None for b in bio)} |")

    from .findings import explanation

    own_slopes = str(plan.gain) in ("1", "1.0")
    learned_notes = [f"- {config}: {explanation('learned', config)}." for config in plan.configs
                     if own_slopes and explanation("learned", config)]
    lines += [""] + learned_notes if learned_notes else []
    lines += ["", "## 2. Our numbers in the paper's own definitions and other measures", "",
              "| measurement | " + " | ".join(f"{config_number(c)} {c}" for c in plan.configs) + " |",
              "|---|" + "---|" * len(plan.configs)]
    for key, label in OURS_ONLY_ROWS:
        cells = [_ours_cell(_mean_sd(_values(key, data["trials"][c]))) for c in plan.configs]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")

    lines += ["", "## 3. Outside the paper's ±2σ", "",
              *_outside_section(rows, outside, own_slopes=own_slopes)]

    lines += _mass_section(plan, data)
    lines += _fields_section(plan, data, field_errors or {})
    lines += _ablation_section(plan, data, one_sided_t_test, inside_paper_band)

    lines += ["", "## 7. Figures", ""]
    for config in plan.configs:
        first = trial_dir(_folders(plan)["trials"], config, plan.seeds[0], gain=gain_label(plan.gain))
        for name, what in (("fig2_training.png", "Fig. 2 training"),
                           ("fig3_center_out.png", "Fig. 3 center-out"),
                           ("fig4_reach_profiles.png", "Fig. 4 reach profiles")):
            if (first / name).is_file():
                lines.append(f"- {what}, configuration {config_number(config)}: "
                             f"[{first.relative_to(out) / name}]({first.relative_to(out) / name})")
    for path, what in figures:
        rel = Path(path).relative_to(out)
        lines.append(f"- {what}: [{rel}]({rel})")
        lines.append(f"  ![{what}]({rel})")

    lines += ["", "## 8. Every trial", "", seed_table([_seed_row(t) for c in plan.configs
                                                       for t in data["trials"][c]])
              if any(data["trials"].values()) else "No finished trial."]
    if outcome.failed:
        lines += ["", "## Failed tasks (rerun the command to retry them)", ""]
        lines += [f"- `{k}`: {v}" for k, v in sorted(outcome.failed.items())]
    report = out / "report.md"
    report.write_text("\n".join(lines) + "\n")
    return report, outside


def _outside_section(rows, outside, own_slopes: bool = True) -> list[str]:
    """Section 3: every cell outside ±2σ with its measured explanation (``findings.FINDINGS``,
    measured at the configurations' own slopes, so given only when ``own_slopes``); cells of rows
    whose paper σ had to be reinterpreted (``sd_scale`` ≠ 1) are flagged apart and not counted as
    misses (issue 13 §3)."""
    from .findings import explanation as finding

    def explanation(key, config):
        return finding(key, config) if own_slopes else None

    with_sd = [r for r in rows if r["inside"] is not None]
    flagged = [r for r in rows if r["inside"] is False and r["sd_scale"] != 1.0]
    explained = [r for r in outside if explanation(r["key"], r["config"])]
    lines = [f"{len(with_sd)} cells with a paper σ; **{len(outside)} outside ±2σ**, "
             f"{len(explained)} of them with a measured explanation (docs/paper.md, \"Cells "
             f"outside ±2σ\"); {len(flagged)} more outside only under a reinterpreted σ (flagged "
             "below, not counted).", ""]
    if outside:
        lines += ["| measurement | config | paper | ours | n | measured explanation |",
                  "|---|---|---|---|---|---|"]
        for r in outside:
            why = explanation(r["key"], r["config"]) or "**none yet**"
            lines.append(f"| {r['label']} | {r['number']} {r['config']} | {_paper_cell(r)} | "
                         f"{_ours_cell(r['ours'])} | {r['n']} | {why} |")
    if flagged:
        lines += ["", "Flagged, σ in other units (the band uses σ × the row's scale; see the "
                  "notes under section 1):", ""]
        for r in flagged:
            why = explanation(r["key"], r["config"])
            lines.append(f"- {r['label']}, configuration {r['number']} ({r['config']}): paper "
                         f"{_paper_cell(r)} (band σ × {r['sd_scale']:g}), ours {_ours_cell(r['ours'])}"
                         f" (n = {r['n']})" + (f": {why}" if why else "") + ".")
    return lines


def _variant_note(configs) -> list[str]:
    """The report's sentence on ``NAME@VARIANT`` rows (``--variant as-run``), if any."""
    variants = [c for c in configs if "@" in c]
    if not variants:
        return []
    return [f"Rows {', '.join(f'`{c}`' for c in variants)}: the as-run variants "
            "(models/configs/as_run/, docs/paper.md \"As-run variants\"), what the authors' batch "
            "actually ran where it differs from the paper's text (static@as-run: plastic "
            "input-correlation A→C/M, notes §3.9; mixed@as-run: the realised S_PA→M matrix, "
            "notes §3.5). The rows without '@' follow the paper's text (project decision 2).", ""]


def _gain_text(outcome: TaskRun) -> str:
    """The slope multipliers the finished trials ran at, per configuration."""
    found: dict = {}
    for result in outcome.results.values():
        if isinstance(result, dict) and result.get("config") and "gain" in result:
            found.setdefault(result["config"], set()).add(round(float(result["gain"]), 4))
    if not found:
        return "1 (the configurations' own slopes)"
    return "; ".join(f"{c} {', '.join(f'{k:g}' for k in sorted(v))}" for c, v in found.items())


def _seed_text(seeds) -> str:
    seeds = list(seeds)
    if seeds and seeds == list(range(seeds[0], seeds[-1] + 1)) and len(seeds) > 2:
        return f"{seeds[0]}–{seeds[-1]}"
    return ", ".join(str(s) for s in seeds)


def _seed_row(trial: dict) -> dict:
    t = trial["task"]
    return {"config": t.get("config"), "seed": t.get("seed"), "learned": t.get("learned"),
            "error_last4_m": t.get("error_last4_m") or math.nan,
            "failed_reaches": t.get("failed_reaches"),
            "center_out_error_cm": t.get("center_out_error_cm"), "wall_s": t.get("wall_s") or 0.0}


def _mass_section(plan: PaperPlan, data: dict) -> list[str]:
    lines = ["", "## 4. The effect of changing the mass", "",
             f"One trial per configuration (seed {plan.mass_seed}): after center-out, "
             f"{', '.join(f'{k} = {v:g}' for k, v in plan.protocol.mass_light)} kg and center-out "
             f"again, then {', '.join(f'{k} = {v:g}' for k, v in plan.protocol.mass_heavy)} kg "
             "and center-out again (one simulation). The paper: \"PD vectors could be predicted "
             "with R² between .74 and .92; all units in M were significantly tuned; the main axis "
             "ranged between 56 and 61 degrees, and the first jPCA plane captured between 33% "
             "and 58% of the variance\".", "",
             "| config | stage | error (cm) | paper error (cm) | tuned | R² (orig.) | main axis (orig., deg) "
             "| jPCA share (orig.) |",
             "|---|---|---|---|---|---|---|---|"]
    paper = {row.key: row.paper for row in PAPER_ROWS}
    for config in plan.configs:
        mass = data["mass"].get(config)
        if not mass or not mass.get("analysis"):
            lines.append(f"| {config_number(config)} {config} | – | not run | | | | | |")
            continue
        for stage in ("center_out", "light", "heavy"):
            a = mass["analysis"].get(stage, {})
            ref = {"light": "light_error", "heavy": "heavy_error", "center_out": "center_out_error"}[stage]
            lines.append(
                f"| {config_number(config)} {config} | {stage} | {_fmt(a.get('error_cm'))} | "
                f"{_fmt(paper[ref].get(config_number(config), (None,))[0])} | "
                f"{_fmt(nested_get(a, 'tuning', 'n_tuned'))} | {_fmt(nested_get(a, 'tuning', 'r2_original'))} | "
                f"{_fmt(nested_get(a, 'tuning', 'main_axis_original_deg'))} | "
                f"{_fmt(nested_get(a, 'jpca', 'original', 'eigenvalue_share_original'))} |")
    return lines


def _fields_section(plan: PaperPlan, data: dict, errors: dict) -> list[str]:
    p = plan.protocol
    lines = ["", "## 5. Direction fields of the isolated spinal cord", "",
             f"C units, α motoneurons, a constant INP and the plant; {p.fields_grid_points} × "
             f"{p.fields_grid_points} starting poses, {p.fields_duration_s:g} s each, E_amp "
             f"{p.fields_e_amp:g}, I_amp {p.fields_i_amp:g}; γ = angle between D(a+b) and "
             f"D(a) + D(b), grid mean, then mean over pairs; bootstrap "
             f"{p.fields_bootstrap_iterations} iterations, significant below the "
             f"{100 * p.fields_bootstrap_level:g} % quantile. The paper reports configuration 1's "
             "cord (C_1, the layout of configurations 1, 2, 3, 5) and configuration 4's.", "",
             "| config | resting field | γ_global (deg) | paper | shuffled mean (deg) | paper | p | significant "
             "| γ_global, resting removed | shuffled, removed | magnitude ratio ‖D(a+b)‖ / ‖D(a) + D(b)‖ |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    if not plan.fields:
        return lines[:2] + ["Not run (--no-fields)."]
    for config in plan.configs:
        a = data["fields"].get(config)
        number = config_number(config)
        if a is None:
            why = errors.get(config, "not finished")
            lines.append(f"| {number} {config} | {why} |" + " |" * 9)
            continue
        w, r = a["with_resting"], a["resting_removed"]
        ref = PAPER_FIELDS.get(number, {})
        lines.append(
            f"| {number} {config} | {_fmt(a['resting_mean_cm'])} cm (stimulated "
            f"{_fmt(a['singles_mean_cm'])} cm) | {_fmt(w['gamma_global_deg'])} | "
            f"{_fmt(ref.get('gamma_global_deg'))} | {_fmt(w['shuffled_mean_deg'])} | "
            f"{_fmt(ref.get('shuffled_mean_deg'))} | {_fmt(w['p_value'])} | "
            f"{'yes' if w['significant'] else 'no'} | {_fmt(r['gamma_global_deg'])} | "
            f"{_fmt(r['shuffled_mean_deg'])} | {_fmt(w['magnitude_ratio_mean'])} |")
    return lines


def _ablation_section(plan: PaperPlan, data: dict, t_test, band) -> list[str]:
    lines = ["", "## 6. Ablations (Appendix \"The model fails when elements are removed\")", ""]
    if not plan.ablations:
        return lines + ["Not run (--ablations none)."]
    lines += [f"{len(plan.ablation_seeds)} seeds each ({_seed_text(plan.ablation_seeds)}); the "
              "intact reference is the main trials of the same seeds. p: one-sided t-test "
              "(Student), H1 = the ablation raises the value. Paper cells with a σ are checked "
              "against ±2σ.", "",
              "| removed | config | learned | last-4 error cm: intact → ablated (p) | failed reaches (p) "
              "| center-out error cm (p) | paper | inside ±2σ |",
              "|---|---|---|---|---|---|---|---|"]
    metrics = (("error_last4_cm", lambda t: None if t.get("error_last4_m") is None
                else 100 * t["error_last4_m"]),
               ("failed_reaches", lambda t: t.get("failed_reaches")),
               ("center_out_error_cm", lambda t: t.get("center_out_error_cm")))
    for (config, ablation), trials in data["ablations"].items():
        intact = data["intact"].get(config, [])
        number = config_number(config)
        cells, checks = [], []
        for name, get in metrics:
            a = [get(t["task"]) for t in trials]
            b = [get(t["task"]) for t in intact]
            a = [float(x) for x in a if x is not None]
            b = [float(x) for x in b if x is not None]
            ma, mb = _mean_sd(a), _mean_sd(b)
            p = None
            if len(a) >= 2 and len(b) >= 2:
                p = t_test(a, b, "greater").p_value
            cells.append(f"{_ours_cell(mb)} → {_ours_cell(ma)} ({_fmt(p, 2)})")
            ref = PAPER_ABLATION_VALUES.get((ablation, number, name))
            if ref is not None and ma is not None:
                checks.append(f"{name}: {_inside_cell(band(ma[0], *ref))}")
        learned = sum(bool(t["task"].get("learned")) for t in trials)
        lines.append(f"| {ABLATION_LABELS[ablation]} | {number} {config} | {learned}/{len(trials)} | "
                     + " | ".join(cells) + f" | {PAPER_ABLATIONS.get((ablation, number), '–')} | "
                     f"{'; '.join(checks) or 'n/a'} |")
    return lines


# --- command line -------------------------------------------------------------------------------

def plan_from_args(args) -> PaperPlan:
    """The plan of a ``cosim paper`` command line (see :func:`add_paper_parser`)."""
    configs = tuple(study_config(c.strip()) for c in args.configs.split(",") if c.strip())
    if not configs:
        raise ValueError("--configs names no configuration")
    configs = with_variant(configs, getattr(args, "variant", "text"))
    overrides = dict(SHORT_PROTOCOL) if args.short else {}
    overrides.update(protocol_overrides(**{name: getattr(args, name) for name in PROTOCOL_OPTIONS}))
    if args.drift_reps is not None:
        overrides["drift_repetitions"] = args.drift_reps
    if "center_out_hold_s" in overrides and "drift_hold_s" not in overrides:
        overrides["drift_hold_s"] = overrides["center_out_hold_s"]
    from ..core.plant_parameters import parse_assignments

    trial = TrialSpec(plant=args.plant, port_map=args.port_map, plant_params=parse_assignments(args.plant_param),
                      protocol=args.protocol, protocol_overrides=overrides, keep_run_files=args.keep_run_files,
                      calibrate=not args.no_calibrate, plant_timeout=args.plant_timeout, progress=False)
    protocol = trial.load_protocol()      # a bad protocol fails here, in one line
    from ..linear.gain import resolve_gain

    # a bad --gain fails here, in one line
    gain = resolve_gain(args.gain, trial.plant, trial.calibrate, protocol,
                        plant_parameters=dict(trial.plant_params), port_map=trial.port_map)
    if args.ablations.strip().lower() in ("none", ""):
        ablations = ()
    elif args.ablations.strip().lower() == "all":
        ablations = ABLATIONS
    else:
        ablations = tuple(a.strip() for a in args.ablations.split(",") if a.strip())
        unknown = [a for a in ablations if a not in ABLATIONS]
        if unknown:
            raise ValueError(f"unknown ablation(s) {unknown}; allowed: {', '.join(ABLATIONS)}")
    return PaperPlan(configs=configs, seeds=tuple(parse_seeds(args.seeds)),
                     out_dir=Path(args.out), trial=trial,
                     ablation_seeds=(tuple(parse_seeds(args.ablation_seeds, "--ablation-seeds"))
                                     if ablations else ()),
                     ablations=ablations, mass=not args.no_mass, fields=not args.no_fields,
                     short=bool(args.short or overrides), gain=gain_label(gain), margin_deg=args.gain_margin_target)


def main_paper(args) -> int:
    """``cosim paper``: run the plan, write the report; exit status 1 if a task failed, 2 for
    a bad command line (configuration, seeds, ablations or protocol)."""
    from ..core.checkpoint import check_folder_path
    try:
        check_folder_path(args.out)
        plan = plan_from_args(args)
    except ValueError as error:      # ConfigError and ProtocolError are ValueErrors too
        print(f"cosim paper: error: {error}", file=sys.stderr)
        return 2
    from ..core.folder_lock import FolderLock

    with FolderLock(plan.out_dir, what="paper study folder"):
        outcome = run_paper(plan, scheduler=args.scheduler, workers=args.workers,
                            progress=not args.no_progress, run=not args.report_only)
    print(f"{outcome.report} ({outcome.wall_s:.0f} s; ran {len(outcome.tasks.ran)}, skipped "
          f"{len(outcome.tasks.skipped)}, failed {len(outcome.tasks.failed)}; "
          f"{len(outcome.outside)} cells outside the paper's ±2σ)")
    if outcome.tasks.failed:
        for key, error in sorted(outcome.tasks.failed.items()):
            print(f"cosim paper: task {key} failed: {error}", file=sys.stderr)
        return 1
    return 0


def add_paper_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``cosim paper`` on the ``cosim`` command's subparsers."""
    paper = subparsers.add_parser(
        "paper", help="the whole study on Dask (configurations x seeds, mass change, direction "
                      "fields, ablations), then report.md beside the paper's numbers")
    paper.add_argument("--configs", default="1,2,3,4,5", help="comma-separated names or numbers")
    paper.add_argument("--seeds", default="20", help="'20' (seeds 1..20), '1-5' or '1,3,5'")
    paper.add_argument("--ablation-seeds", default="5", help="seeds of each ablation (default 1..5)")
    paper.add_argument("--ablations", default="all",
                       help=f"'all', 'none' or a comma-separated subset of {','.join(ABLATIONS)}")
    paper.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    paper.add_argument("--workers", type=at_least_one, default=2,
                       help="local worker processes (>= 1; default 2)")
    paper.add_argument("--out", default=str(DEFAULT_OUT), help="results folder")
    paper.add_argument("--short", action="store_true",
                       help="a shortened protocol (~40 s simulated per trial) for a quick check")
    add_plant_protocol_options(paper, hold_help="override the center-out and drift hold (s)")
    paper.add_argument("--drift-reps", type=count, default=None,
                       help="override the repetitions of each PD-drift target")
    from ..linear.gain import add_gain_arguments

    add_gain_arguments(paper, "every trial of the study")
    paper.add_argument("--variant", default="text", choices=VARIANTS,
                       help="'as-run': also run each configuration's as-run variant (what the "
                            "authors' batch ran: static@as-run, mixed@as-run), reported beside "
                            "the text's rows (default 'text')")
    paper.add_argument("--no-mass", action="store_true", help="skip the mass-change trials")
    paper.add_argument("--no-fields", action="store_true", help="skip the direction fields")
    paper.add_argument("--keep-run-files", action="store_true",
                       help="keep the *.h5 results files (~34 MB per trial)")
    paper.add_argument("--report-only", action="store_true",
                       help="write the report from finished tasks without running any")
    paper.add_argument("--no-progress", action="store_true", help="no progress bar")
    paper.set_defaults(func=main_paper)
    return paper
