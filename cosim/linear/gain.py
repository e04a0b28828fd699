"""The loop gain the co-simulation sets itself: ``--gain auto`` (and the check of a fixed gain).

The paper tuned the slopes of M and S_A by hand, "1-3 tries" per configuration, so that the
loop was stable but close to the onset of oscillations (Appendix "Gain and oscillations").
``choose_gain`` automates those tries for a configuration and a plant, in two steps:

1. **Margins** (before training). The loop is linearised at the center of the protocol
   (``cosim.linear``: operating point, identified plant, lifted brain) and the slope multiplier
   k of M and S_A is set to min(1, k_target), k_target being the largest multiplier whose
   multiloop disk phase margin is at least ``margin_deg`` (default
   :data:`DEFAULT_MARGIN_DEG`). Only oscillations count: closed-loop poles slower than
   :data:`DRIFT_HZ` and frequencies below it are left out, because an untrained network does not
   hold a pose but creeps (a real pole at ~1 per 10 ms; the cortical network creeps 10 cm in
   10 min and its full disk margin is 0 at every k), which learning removes.
2. **Calibration trials** (the check after training). A learning network's loop gain grows as
   it learns (configuration 1's onset falls from > 20 before training to 1.40 after it), and
   after training the loop can oscillate on a large limit cycle born far below the linear onset
   (on arm6_alt the trained spinal network's linear onset is 1.67, disk phase margin 14.6° at
   k = 1, but its cycle exists from k = 1.13, docs/linear.md §4): no linearisation at rest sees
   that. So trials of the protocol (training and center-out) run with the seeds
   :data:`CALIBRATION_SEEDS`, first at the margins' k, then at :data:`STEP` times it, and so
   on: a try passes when every seed learns (``cosim.core.metrics``) and the hand holds still at the
   end of the holds of the second half of center-out (median peak-to-peak over their last 2 s
   below :data:`OSCILLATION_LIMIT_M`). The gain goes down while the tries fail, and past the
   first passing try while each one passes and reaches clearly better (mean center-out error
   lower by more than :data:`IMPROVEMENT_CM`) than the passing ones before, at most
   :data:`MAX_TRIES` times; the highest passing gain within :data:`IMPROVEMENT_CM` of the best
   passing try is kept — the paper's "stable but close to the onset", found by its own
   criterion. When no try passes, the one with the lowest center-out error is kept
   (``confirmed`` false).
3. **Rises** (a plant with headroom). Where the margins leave k = 1 (disk phase margin at
   least the target there) and the trained loop holds still at k = 1, the gain first goes up
   by 1 / :data:`STEP` while each try still holds still and reaches clearly better (by
   :data:`IMPROVEMENT_CM`), at most :data:`MAX_RISES` times, and the last such rise is kept;
   with none, the descent of step 2 runs. The paper's slopes are "close to the onset" for arm6
   only: on arm26 the cortical network has 48° of margin at k = 1 and its trained loop holds
   still up to k = 1.25, where it reaches 0.4 cm better (docs/gain.md). A rise is judged on
   holding still and reaching, not on learning: arm26's seed 1001 never learns the cortical
   configuration at any k, and the one that does is no better for it.

The result (:class:`GainChoice`) is cached on disk (:func:`cache_dir`) under a key of the
content hashes of the FMU, the configuration, the port map, the plant parameters, the protocol
and the options, so a sweep pays once per (configuration, plant, port map) and a rerun not at
all. ``fixed_gain_warning`` is the seconds-long check behind ``cosim run --plant X`` at a fixed
gain.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.jsonsafe import json_ready
from ..paths import file_sha256

DEFAULT_MARGIN_DEG = 10.0
"""Target multiloop disk phase margin (deg). 10° is the margin at which the static network on
arm6 comes to rest at the center (k = 0.748; its linear onset 0.873 validated against the
co-simulation to 0.2 %, docs/linear.md) and reaches the paper's center-out error (2.75 cm at
k = 0.75 against the paper's 2.9; 3.64 cm at the paper's slopes, 15 % past its onset)."""

DRIFT_HZ = 0.05
"""Closed-loop poles slower than this (one cycle in 20 s) are drift, not oscillation."""

CALIBRATION_SEEDS = (1001, 1002)
"""Seeds of the calibration trials: two, because one seed can learn at a gain where another
does not; far from the seeds users sweep (1, 2, ...), so a choice is never judged on the trials
it was tuned with."""

OSCILLATION_LIMIT_M = 0.025
"""A calibration trial oscillates when the median peak-to-peak hand excursion over the last 2 s
of its center-out holds exceeds this. Measured with the full protocol: 4–11 mm in every trial
that learned and reached well (spinal and static on arm6 below their onsets, arm6_alt at
k = 0.7), 65–350 mm in the ones that circled their targets (static on arm6 at k = 1, every
configuration on arm6_alt at k = 1)."""

HOLD_TAIL_S = 2.0
STEP = 0.8
MAX_TRIES = 4
"""Calibration tries at most on the way down: k, 0.8 k, 0.64 k, 0.51 k (k the margins' choice)."""
MAX_RISES = 2
"""Tries above the configuration's own slopes at most: 1.25 and 1.5625 (see :func:`choose_gain`)."""
IMPROVEMENT_CM = 0.25
"""A lower gain must reach better by more than this (mean center-out error of the calibration
seeds) to be preferred: the paper kept the gain "close to the onset", and two seeds' mean moves
by a few tenths of a centimetre from one multiplier to the next without a trend (spinal on arm6:
3.56, 3.49, 3.48 cm at k = 1, 0.8, 0.64)."""

ALGORITHM_VERSION = 6
"""Part of the cache key: bump it when the choice would change for the same inputs (5: configuration
4's ``[motor] alpha_scale`` is composed onto the map once, not twice; 6: the rises above k = 1)."""


class GainError(ValueError):
    """A bad ``--gain`` or ``--gain-margin-target`` value (the message names it)."""


@dataclass
class GainChoice:
    """The slope multiplier a run uses and how it was chosen (JSON-ready via ``as_dict``).

    ``multiplier``: k of M and S_A; ``mode``: "auto" or "fixed"; ``margin_deg``: the target;
    ``linear``: the margins step (multiplier, disk phase margin at it, onset where searched,
    operating point); ``calibration``: one record per try; ``disk_phase_margin_deg``: the
    pre-training loop's disk phase margin at the chosen k; ``confirmed``: a calibration try
    passed; ``seconds``: wall time of the choice; ``cache``: the cache file and whether it was
    read from it.
    """
    multiplier: float
    mode: str = "auto"
    margin_deg: float = DEFAULT_MARGIN_DEG
    linear: dict = field(default_factory=dict)
    calibration: list = field(default_factory=list)
    disk_phase_margin_deg: float | None = None
    confirmed: bool = False
    seconds: float = 0.0
    cache: dict = field(default_factory=dict)
    key: str = ""

    def as_dict(self) -> dict:
        return json_ready(dataclasses.asdict(self))


def cache_dir() -> Path:
    """Where gain choices are cached: ``gain/`` in the user cache (``cosim.paths.cache_dir``:
    ``$COSIM_CACHE_DIR``, else ``$XDG_CACHE_HOME/cosim``, else ``~/.cache/cosim``)."""
    from ..paths import cache_dir as user_cache

    return user_cache() / "gain"


def cache_key(cfg, fmu_path, port_map_source: str, plant_parameters: dict, protocol,
              margin_deg: float, ablate=()) -> str:
    """SHA-256 of everything the choice depends on: FMU bytes, configuration text, port map text,
    plant parameters, protocol text and fields, target margin, ablations, algorithm version."""
    from ..core.trial_spec import protocol_fields

    parts = {
        "fmu": file_sha256(fmu_path), "config": cfg.source_text, "port_map": port_map_source,
        "plant_parameters": plant_parameters, "protocol": protocol.source,
        "protocol_fields": protocol_fields(protocol),
        "margin_deg": float(margin_deg), "ablate": sorted(ablate),
        "seeds": list(CALIBRATION_SEEDS), "version": ALGORITHM_VERSION,
    }
    return hashlib.sha256(json.dumps(json_ready(parts), sort_keys=True).encode()).hexdigest()


def choose_gain(config="spinal", *, plant_path=None, port_map=None, protocol=None,
                margin_deg: float | None = None, ablate=(), use_cache: bool = True,
                report=None) -> GainChoice:
    """The slope multiplier for ``config`` on the plant (see the module docstring), from the
    cache when it holds this exact case. ``report(text)`` receives one line per stage.
    ``ablate``: ablations of the calibration trials (the margins step linearises the intact
    network; ``cosim paper`` chooses for the intact configuration and reuses it for its
    ablations, so an ablation changes only what it removes)."""
    from brain import load_config

    from ..core.plant import Plant
    from ..core.protocols import load_protocol
    from ..core.trial_setup import loop_config
    from .brain_model import LinearisationError
    from .operating import OperatingPointError

    margin_deg = DEFAULT_MARGIN_DEG if margin_deg is None else float(margin_deg)
    if not 0.0 < margin_deg < 90.0:
        raise GainError(f"--gain-margin-target must lie in (0, 90) deg, got {margin_deg:g}")
    say = report or (lambda text: None)
    protocol = protocol or load_protocol()
    if protocol.center_out_repetitions < 1:
        raise GainError("--gain auto judges its calibration trials by their center-out holds, and this protocol "
                        "has none (center-out repetitions 0); give --center-out-reps 1 or more, or a fixed --gain")
    cfg = loop_config(load_config(config))
    parameters = dict(cfg.values.get("plant", {}))
    # the map as the caller gives it: new_loop and the trials compose [motor] alpha_scale onto it themselves
    probe = Plant(plant_path, port_map, parameters=parameters)
    fmu_path, port_source = probe.fmu_path, probe.port_map.source
    probe.close()
    key = cache_key(cfg, fmu_path, port_source, parameters, protocol, margin_deg, ablate)
    path = cache_dir() / f"{key}.json"
    if use_cache and path.is_file():
        try:
            cached = json.loads(path.read_text())
            choice = GainChoice(**{k: v for k, v in cached.items()
                                   if k in {f.name for f in dataclasses.fields(GainChoice)}})
            choice.cache = {"file": str(path), "hit": True}
            say(f"gain auto: k = {choice.multiplier:.3f} from the cache ({path.name[:12]}…)")
            return choice
        except (OSError, ValueError, TypeError):
            pass            # an unreadable entry is recomputed and overwritten
    wall = time.perf_counter()
    choice = GainChoice(multiplier=1.0, margin_deg=float(margin_deg), key=key)
    center = tuple(protocol.center)
    try:
        choice.linear = linear_gain(config, plant_path=plant_path, port_map=port_map,
                                    margin_deg=margin_deg, report=say, center=center)
    except LinearisationError as error:     # e.g. a plant whose loop cannot be identified: the trials judge
        say(f"gain auto: the margins step failed ({error}); calibration trials from k = 1")
        choice.linear = _skipped_margins([str(error)])
    k = choice.linear["multiplier"]

    def attempt(k: float, what: str) -> dict:
        say(f"gain auto: calibration trials ({what}) at k = {k:.3f} "
            f"(seeds {', '.join(map(str, CALIBRATION_SEEDS))})")
        trial = calibration_trials(config, k, plant_path=plant_path, port_map=port_map,
                                   protocol=protocol, ablate=ablate)
        choice.calibration.append(trial)
        return trial

    first = attempt(k, "the margins' choice")
    rises = []
    margin_at_1 = choice.linear["disk_phase_margin_deg"]
    if (math.isclose(k, 1.0) and margin_at_1 is not None and margin_at_1 >= margin_deg
            and first["still"]):
        best = first["error_cm"]        # headroom: up while the trained loop holds still and reaches better
        for rise in range(MAX_RISES):
            trial = attempt(k / STEP ** (rise + 1), f"rise {rise + 1}/{MAX_RISES}")
            if not (trial["still"] and trial["error_cm"] < best - IMPROVEMENT_CM):
                break
            rises.append(trial)
            best = trial["error_cm"]
    if rises:
        chosen = rises[-1]
    else:
        for step in range(1, MAX_TRIES):
            earlier = [t["error_cm"] for t in choice.calibration
                       if t["passed"] and t["multiplier"] <= first["multiplier"]]
            k *= STEP
            trial = attempt(k, f"step down {step}/{MAX_TRIES - 1}")
            if earlier and not (trial["passed"] and trial["error_cm"] < min(earlier) - IMPROVEMENT_CM):
                break           # a lower gain no longer reaches clearly better
        considered = [t for t in choice.calibration if t["multiplier"] <= first["multiplier"]]
        passed = [t for t in considered if t["passed"]]
        if passed:              # the highest gain within IMPROVEMENT_CM of the best passing try
            best = min(t["error_cm"] for t in passed)
            chosen = max((t for t in passed if t["error_cm"] <= best + IMPROVEMENT_CM),
                         key=lambda t: t["multiplier"])
        else:
            chosen = min(considered, key=lambda t: t["error_cm"])
            say(f"gain auto: no calibration try passed; keeping k = {chosen['multiplier']:.3f}, "
                f"whose trials had the lowest center-out error")
    k = chosen["multiplier"]
    choice.confirmed = bool(chosen["passed"])
    choice.multiplier = float(k)
    if math.isclose(k, choice.linear["multiplier"]) or choice.linear["operating_point"] is None:
        choice.disk_phase_margin_deg = choice.linear["disk_phase_margin_deg"]
    else:
        say(f"gain auto: margins at k = {k:.3f}")
        search = _search(config, plant_path, port_map, center)
        try:
            choice.disk_phase_margin_deg = search.disk_phase_margin(k)
        except OperatingPointError:
            choice.disk_phase_margin_deg = None
        finally:
            search.start.plant.close()
    choice.seconds = time.perf_counter() - wall
    choice.cache = {"file": str(path), "hit": False}
    if use_cache:
        _write_atomic(path, json.dumps(choice.as_dict(), indent=2))
    margin_text = ("no rest at the center" if choice.disk_phase_margin_deg is None
                   else f"disk phase margin {choice.disk_phase_margin_deg:.1f} deg")
    verdict = "confirmed" if choice.confirmed else "NOT confirmed"
    tries = len(choice.calibration)
    say(f"gain auto: k = {k:.3f} ({margin_text} before training; {verdict} by {tries} "
        f"calibration tr{'y' if tries == 1 else 'ies'}; {choice.seconds:.0f} s)")
    return choice


def _search(config, plant_path, port_map, center=(0.3, 0.3), seed: int = CALIBRATION_SEEDS[0]):
    """The gain search of the untrained loop at ``center`` (seed: the first calibration seed)."""
    from .analysis import GainSearch
    from .operating import new_loop

    start = new_loop(config, seed, plant_path=plant_path, port_map=port_map)
    return GainSearch(start, target_xy=tuple(center), knob="both", drift_hz=DRIFT_HZ)


def linear_gain(config, *, plant_path=None, port_map=None, margin_deg: float = DEFAULT_MARGIN_DEG,
                report=None, center=(0.3, 0.3)) -> dict:
    """Step 1: min(1, k_target) from the pre-training loop's disk phase margin at the center.

    At k = 1 first (or the largest of 1, 0.8, 0.64, 0.51 at which the loop comes to rest; at
    none of them, the step is skipped: multiplier 1, margin None); where its margin is below
    the target, the oscillation onset is bracketed and the multiplier with the target margin
    found below it (``GainSearch``).
    """
    from .brain_model import LinearisationError
    from .operating import OperatingPointError

    say = report or (lambda text: None)
    warnings.simplefilter("ignore", UserWarning)     # python-control's FRD interpolation notes
    say("gain auto: linearising the loop at the center (operating point, plant, brain)")
    search = _search(config, plant_path, port_map, center)
    try:
        k0, notes, margin = 1.0, [], None
        for _ in range(MAX_TRIES):  # the largest of 1, 0.8, 0.64, 0.51 at which the loop rests
            try:
                margin = search.disk_phase_margin(k0)
                break
            except OperatingPointError as error:
                notes.append(str(error))
                say(f"gain auto: no rest at the center at k = {k0:.3f}")
                k0 *= STEP
        if margin is None:          # the margins cannot say anything: calibration from k = 1
            say("gain auto: the loop rests at the center at none of these multipliers; the "
                "margins step is skipped")
            return _skipped_margins(notes, len(search.failures))
        result = {"multiplier": k0, "disk_phase_margin_deg": margin, "onset_multiplier": None,
                  "onset_frequency_hz": None, "notes": notes}
        if margin < margin_deg:
            say(f"gain auto: disk phase margin {margin:.1f} deg at k = {k0:.3f} is below "
                f"{margin_deg:g} deg; searching the onset and the multiplier for {margin_deg:g} deg")
            try:
                onset = search.onset(k0)
                proposal = search.multiplier_for_phase_margin(margin_deg,
                                                              onset["onset_multiplier"])
                result.update(multiplier=min(k0, proposal["multiplier"]),
                              disk_phase_margin_deg=proposal["disk_phase_margin_deg"],
                              onset_multiplier=onset["onset_multiplier"],
                              onset_frequency_hz=onset["onset_frequency_hz"])
            except LinearisationError as error:    # e.g. no rest below the onset: calibrate
                result["notes"].append(str(error))
                say(f"gain auto: the margins step is inconclusive ({error}); calibration "
                    f"from k = {k0:.3f}")
        op = search.model(result["multiplier"]).op
    finally:
        search.start.plant.close()
    result.update(operating_point={"target_xy": list(op.target_xy), "hand": op.hand.tolist(),
                                   "alpha": op.alpha.tolist(), "settle_s": op.settle_s,
                                   "residual": op.residual, "damping": op.damping},
                  evaluations=len(search.models), drift_hz=DRIFT_HZ)
    if not result["multiplier"] > 0:
        raise LinearisationError("the margins step found no positive multiplier")
    return result


def _skipped_margins(notes: list, evaluations: int = 0) -> dict:
    """Step 1's record where the margins cannot say anything: k = 1, no margin (no rises)."""
    return {"multiplier": 1.0, "disk_phase_margin_deg": None, "onset_multiplier": None,
            "onset_frequency_hz": None, "operating_point": None, "notes": list(notes),
            "evaluations": evaluations, "drift_hz": DRIFT_HZ}


def calibration_trials(config, k: float, *, plant_path=None, port_map=None, protocol=None,
                       ablate=(), seeds=CALIBRATION_SEEDS) -> dict:
    """Step 2: trials of the protocol (training and center-out) at multiplier ``k`` for each
    seed; whether each learned and how much the hand still moves at the end of the holds of the
    second half of center-out. The whole center-out matters: plasticity stays on during it and
    the loop gain keeps growing (the cortical network on arm6_alt holds still through its first
    round at k = 1 and circles its targets by the sixth)."""
    from ..core.metrics import CENTER_OUT_PHASES
    from ..core.protocols import load_protocol
    from ..core.record import load_run
    from ..core.simulation import simulate_trial
    from ..core.trial_spec import TrialSpec, protocol_fields

    protocol = protocol or load_protocol()
    per_seed = []
    with tempfile.TemporaryDirectory(prefix="cosim-gain-") as tmp:
        if port_map is not None and not isinstance(port_map, (str, Path)):     # a PortMap built in memory
            from ..core.calibration import calibration_table
            from ..core.portmap import port_map_toml

            (Path(tmp) / "portmap.toml").write_text(port_map_toml(port_map, calibration=calibration_table(port_map)))
            port_map = str(Path(tmp) / "portmap.toml")
        for seed in seeds:
            out = Path(tmp) / f"seed{seed}"
            # the caller's map is the plant's resolved one (parameters, calibration): as it is
            spec = TrialSpec(config=str(config), seed=seed, plant=plant_path, port_map=port_map,
                             protocol_overrides=protocol_fields(protocol), gain=k, ablate=tuple(ablate),
                             figures=False, progress=False, calibrate=False)
            summary = simulate_trial(spec, out)
            run = load_run(out / "run.h5", datasets=("plant",))
            motion = hold_motion(run, CENTER_OUT_PHASES, last_fraction=0.5)
            per_seed.append({"seed": seed, "learned": bool(summary["learned"]),
                             "hold_motion_m": motion,
                             "center_out_error_cm": summary["center_out_error_cm"]})
    still = all(s["hold_motion_m"] <= OSCILLATION_LIMIT_M for s in per_seed)
    passed = still and all(s["learned"] for s in per_seed)
    error = float(np.mean([s["center_out_error_cm"] for s in per_seed]))
    return {"multiplier": float(k), "passed": passed, "still": still, "error_cm": error, "seeds": per_seed}


def hold_motion(run, phases, tail_s: float = HOLD_TAIL_S, last_fraction: float = 1.0) -> float:
    """Median over the presentations of ``phases`` (the last ``last_fraction`` of them) of the
    hand's peak-to-peak excursion (the larger of x and y, m) over their last ``tail_s``: ~0
    when the hand holds still."""
    t, hand = run.t, run.hand
    values = []
    chosen = [p for p in run.presentations if p["phase"] in phases]
    for p in chosen[len(chosen) - math.ceil(last_fraction * len(chosen)):]:
        rows = (t >= p["t_end"] - tail_s) & (t < p["t_end"])
        if rows.any():
            values.append(float(np.max(np.ptp(hand[rows], axis=0))))
    if not values:
        raise ValueError("the calibration run has no center-out holds to measure")
    return float(np.median(values))


def fixed_gain_warning(config, k: float, *, plant_path=None, port_map=None,
                       center=(0.3, 0.3)) -> str | None:
    """One line when the loop at slope multiplier ``k`` is predicted to oscillate at the center
    before training (oscillatory closed-loop poles outside the unit circle), with the predicted
    onset; None when it is predicted stable. Costs a few linearisations (seconds)."""
    from .brain_model import LinearisationError

    warnings.simplefilter("ignore", UserWarning)
    search = _search(config, plant_path, port_map, center)
    try:
        try:
            if search.radius(k) < 1.0:
                return None
        except LinearisationError as error:       # no equilibrium: a warning, not a failure
            return (f"at slope multiplier {k:g} the loop found no rest at the center before "
                    f"training ({error}); try --gain auto")
        try:
            onset = search.onset(k)
            where = (f"onset at k = {onset['onset_multiplier']:.3f}, "
                     f"{onset['onset_frequency_hz']:.2f} Hz")
        except LinearisationError as error:
            where = f"onset not bracketed: {error}"
    finally:
        search.start.plant.close()
    return (f"at slope multiplier {k:g} the loop is predicted to oscillate on "
            f"{Path(str(plant_path)).name if plant_path else 'the default plant'} "
            f"(closed-loop pole radius {search.radius(k):.4f} per 10 ms; {where}); "
            f"try --gain auto")


def stderr_report(enabled: bool = True):
    """A ``report`` callback printing each stage line to stderr (None when disabled)."""
    if not enabled:
        return None
    return lambda text: print(text, file=sys.stderr, flush=True)


def add_gain_arguments(parser, what: str = "the run") -> None:
    """``--gain`` and ``--gain-margin-target`` on a command line that runs trials (``cosim run``,
    ``sweep``, ``paper``); ``what`` says what the gain applies to in the help text."""
    parser.add_argument("--gain", default=None,
                        help=f"slope multiplier K of M and S_A for {what}, or 'auto': chosen once per "
                             "configuration, plant and port map from the loop's margins and "
                             "calibration trials (docs/gain.md; cached). Default: 1 (the "
                             "configuration's own slopes) on arm6 as built and with --no-calibrate, "
                             "'auto' on any other plant or parameters")
    parser.add_argument("--gain-margin-target", type=float, default=None, metavar="DEG",
                        help=f"disk phase margin that --gain auto aims for "
                             f"(default {DEFAULT_MARGIN_DEG:g} deg)")


def resolve_gain(gain, plant=None, calibrate: bool = True, protocol=None, *, plant_parameters=None, port_map=None,
                 report=None):
    """``--gain`` as given (:func:`parse_gain`), or its default where ``gain`` is None: 1, the
    configurations' own slopes, on the reference plant arm6 as built (the paper tuned them on it),
    where the port map is used as it is (``calibrate`` false, ``--no-calibrate``) and for a
    ``protocol`` without center-out (the calibration trials are judged by its holds); "auto" on any
    other plant, whose loop gain is one of the interface terms calibrated for it (docs/gain.md,
    step 3), arm6 with other ``plant_parameters`` (``--plant-param``) or a ``port_map`` with a
    ``[parameters]`` table included: that is another arm, calibrated like one
    (``cosim.core.calibration.needs_calibration``). ``plant``: the FMU path (None: the reference).
    ``report(line)`` is told :data:`DEFAULT_AUTO_LINE` when the default is "auto"."""
    if gain is not None:
        return parse_gain(gain)
    if not calibrate or (protocol is not None and protocol.center_out_repetitions < 1):
        return 1.0
    from plant_fmu.build import resolve_fmu_path

    from ..core.calibration import is_reference
    from ..core.portmap import load_port_map

    path = resolve_fmu_path(plant)
    if path.is_file() and is_reference(path) and not plant_parameters \
            and not (port_map is not None and load_port_map(port_map, path).parameters):
        return 1.0
    if report is not None:
        report(f"cosim: {DEFAULT_AUTO_LINE}")
    return "auto"


DEFAULT_AUTO_LINE = ("gain: auto, the default on a plant other than arm6 as built (docs/gain.md; --gain 1 keeps "
                     "the configurations' own slopes)")
"""What a run or sweep says once when ``--gain`` was left out and the plant's default is "auto"."""


def parse_gain(text: str):
    """``--gain`` value: "auto" or a positive finite multiplier."""
    if str(text).strip().lower() == "auto":
        return "auto"
    try:
        value = float(text)
    except ValueError:
        raise GainError(f"--gain must be 'auto' or a positive number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise GainError(f"--gain must be 'auto' or a positive number, got {text!r}")
    return value


def _write_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.{os.getpid()}.partial")
    partial.write_text(text)
    os.replace(partial, path)
