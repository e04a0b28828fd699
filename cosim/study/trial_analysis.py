"""The paper's per-trial analyses, computed right after a trial from its results files.

``cosim paper`` calls :func:`analyse_trial` in the worker that ran the trial (through
``run_trial(..., analyse=True)``), writes the result to ``analysis.json`` and may then delete the
large ``*.h5`` files. Everything the report and the figures of Figs. 5–8 need is in that file.

Per 8-target center-out stage (``center_out``, and ``light``/``heavy`` of the mass change; paper
"Center-out reaching 2" and "3", "The effect of changing the mass"; Methods; notes §4):

* PDs of the 12 M units over 4 s from target onset, their tuning significance (10,000 target
  shuffles, 99.9 %), the predicted PDs from the muscles' directions of maximum contraction and the
  realised S_PA→M weights, R² (``paper`` and ``original``), the main axis (both) and the
  bimodality (the paper's bootstrap and the original's check), all via
  :func:`cosim.analysis.tuning.center_out_tuning`;
* the muscles' PDs "obtained as in Fig. 2C": vector sums of the condition-averaged activity of the
  A units of muscle tension (Ib, A0–A5), and the same for the α motoneurons;
* jPCA of the M population in the paper's window (50 ms + 0.5 s) and the original's (0.2 s +
  0.5 s), with both statistics (variance in the first plane, the original's eigenvalue share);
* the center-out error (all rows of the stage, center phases included, as ``error_r``).

Drift stage (10 targets): the PDs again (plane fit over the 10 targets) and the change of each
PD angle from the center-out stage, for the M units, the muscles (tension) and the α units.

The required-contraction matrix comes from the plant itself: the muscle lengths read from the
FMU at rest with the hand at the center and on each target (notes §1.2).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..analysis import (
    ORIGINAL_WINDOW_S,
    PAPER,
    PAPER_WINDOW_S,
    center_out_target_positions,
    center_out_tuning,
    condition_average_traces,
    condition_means,
    contraction_directions,
    jpca_analysis,
    pd_drift_deg,
    preferred_directions,
    reach_means,
    required_contraction,
    vector_sum_directions,
)
from ..core.jsonsafe import json_ready
from ..core.metrics import presentation_rows, reach_profiles
from ..core.plant import Plant, inverse_kinematics
from ..core.protocols import Protocol, center_out_targets

PD_WINDOW_S = 4.0
"""Window of the PD rates from target onset (Methods "Preferred Direction vectors")."""
JPCA_WINDOWS_S = {"paper": PAPER_WINDOW_S, "original": ORIGINAL_WINDOW_S}
PATH_DECIMATION = 5
"""Keep every 5th row (50 ms) of the hand paths stored for the mass-change figure."""
CENTER_OUT_STAGES = ("center_out", "light", "heavy")


class TrialAnalysisError(ValueError):
    """A trial's results cannot be analysed (no reaches, missing signals); the message says why."""


# --- inputs from the plant and the runs ----------------------------------------------------------

def rest_muscle_lengths(poses, fmu_path=None, port_map=None, parameters=None) -> np.ndarray:
    """Muscle lengths (n_poses, 6) of the plant at rest at each pose (q1, q2), read from the FMU
    right after its initialisation there."""
    lengths = []
    for pose in poses:
        with Plant(fmu_path, port_map, start_pose=tuple(pose), parameters=parameters,
                   instance_name="lengths") as plant:
            values = plant.record()[6:12]
        if not np.all(np.isfinite(values)):
            raise TrialAnalysisError(f"the plant gives no muscle lengths at pose {tuple(pose)} "
                                     "(its port map maps no length_0..5)")
        lengths.append(values)
    return np.array(lengths)


def trial_contraction(protocol: Protocol, link_lengths, fmu_path=None, port_map=None,
                      parameters=None) -> np.ndarray:
    """The (6, K) required-contraction matrix max((l0 - l_k)/l0, 0) of the center-out targets
    (notes §1.2, Fig. 2B), l0 at the center and l_k at target k, from the plant's own lengths."""
    poses = [inverse_kinematics(*protocol.center, *link_lengths)]
    poses += [inverse_kinematics(x, y, *link_lengths) for x, y in center_out_targets(protocol)]
    lengths = rest_muscle_lengths(poses, fmu_path, port_map, parameters)
    return required_contraction(lengths[0], lengths[1:].T)


def reach_onsets(run) -> tuple[np.ndarray, np.ndarray, float]:
    """Row index of each "target" presentation's onset, its target id, and the shortest hold (s)."""
    rows = presentation_rows(run)
    reaches = [(r, p) for r, p in zip(rows, run.presentations) if p["phase"] == "target"]
    if not reaches:
        raise TrialAnalysisError("the run has no center-out reaches ('target' presentations)")
    onsets = np.array([r.start for r, _ in reaches], dtype=np.int64)
    ids = np.array([p["target_id"] for _, p in reaches], dtype=np.int64)
    hold = min((r.stop - r.start) * run.row_dt for r, _ in reaches)
    return onsets, ids, hold


def population(run, prefix: str, n: int) -> np.ndarray:
    """Activities (n_rows, n) of units ``prefix0`` .. ``prefix{n-1}``."""
    return np.column_stack([run.unit(f"{prefix}{i}") for i in range(n)]).astype(float)


# --- one stage ------------------------------------------------------------------------------------

def _bimodality(test) -> dict:
    return {"r": test.r, "threshold": test.threshold, "p_value": test.p_value,
            "bimodal": bool(test.bimodal), "n_angles": test.n_angles}


def _jpca(activity, onsets, ids, n_targets, dt, hold_s, errors) -> dict:
    out = {}
    for name, (start, duration) in JPCA_WINDOWS_S.items():
        duration = min(duration, hold_s - start)   # a shortened protocol's hold may be shorter
        if duration < 3 * dt:
            errors.append(f"jPCA {name}: a {hold_s} s hold leaves no window after {start} s")
            continue
        try:
            traces = condition_average_traces(activity, onsets, ids, n_targets, dt, start, duration)
            result = jpca_analysis(traces, dt)
        except ValueError as why:
            errors.append(f"jPCA {name}: {why}")
            continue
        out[name] = {"window_s": [start, duration],
                     "variance_fraction": result.variance_fraction,
                     "eigenvalue_share_original": result.eigenvalue_share_original,
                     "rotation_frequency_hz": result.rotation_frequency_hz,
                     "r2_skew": result.r2_skew, "r2_unconstrained": result.r2_unconstrained,
                     "projections": result.projections}
    return out


def _vector_pds(activity, onsets, ids, positions, dt, window_s) -> tuple[np.ndarray, np.ndarray]:
    """Condition means (K, n) and their vector sums (n, 2) (the muscle PDs of Fig. 2C)."""
    means = condition_means(reach_means(activity, onsets, dt=dt, window_s=window_s), ids,
                            positions.shape[0])
    return means, vector_sum_directions(means, positions)


def center_out_stage(run, protocol: Protocol, contraction, spa_to_m, rng, *,
                     error_cm=None, paths: bool = False) -> dict:
    """Tuning, muscle PDs, jPCA and error of one 8-target center-out stage (module docstring)."""
    onsets, ids, hold = reach_onsets(run)
    dt = run.row_dt
    n_targets = protocol.center_out_targets
    positions = center_out_target_positions(n_targets, protocol.center_out_radius)
    window = min(PD_WINDOW_S, hold)
    m_activity = population(run, "M", 12)
    errors: list[str] = []
    out: dict = {"error_cm": error_cm, "n_reaches": int(ids.size), "targets": n_targets,
                 "pd_window_s": window, "spa_to_m": spa_to_m}
    try:
        t = center_out_tuning(m_activity, onsets, ids, positions, contraction, spa_to_m, rng,
                              dt=dt, window_s=window)
        out["tuning"] = {
            "n_tuned": t.n_tuned, "tuned": t.significance.tuned,
            "pd_length": t.significance.pd_length, "threshold": t.significance.threshold,
            "cond_means": t.cond_means, "pds_paper": t.pds_paper, "pds_original": t.pds_original,
            "predicted": t.predicted, "r2_paper": t.r2_paper, "r2_original": t.r2_original,
            "main_axis_paper_deg": t.main_axis_paper_deg,
            "main_axis_original_deg": t.main_axis_original_deg,
            "bimodality_paper": _bimodality(t.bimodality_paper),
            "bimodality_original": _bimodality(t.bimodality_original)}
    except ValueError as why:
        errors.append(f"tuning: {why}")
    muscles = {}
    for name, prefix in (("tension", "A"), ("alpha", "alpha")):
        means, pds = _vector_pds(population(run, prefix, 6), onsets, ids, positions, dt, window)
        muscles[name] = {"cond_means": means, "pds": pds}
    out["muscles"] = muscles
    out["jpca"] = _jpca(m_activity, onsets, ids, n_targets, dt, hold, errors)
    if paths:
        profiles = reach_profiles(run, duration=hold)
        out["paths"] = {"target_ids": profiles["target_ids"],
                        "target_xy": center_out_targets(protocol), "center": protocol.center,
                        "hand_xy": profiles["hand_xy"][:, ::PATH_DECIMATION],
                        "row_dt_s": dt * PATH_DECIMATION}
    out["errors"] = errors
    return out


def drift_stage(run, protocol: Protocol, before: dict, *, error_cm=None) -> dict:
    """PD drift (paper "Center-out reaching 2"): the PDs over the drift stage's targets, and the
    change of each PD angle from the center-out stage ``before`` (M units, muscles, α)."""
    onsets, ids, hold = reach_onsets(run)
    dt = run.row_dt
    positions = center_out_target_positions(protocol.drift_targets, protocol.center_out_radius)
    window = min(PD_WINDOW_S, hold)
    out: dict = {"error_cm": error_cm, "n_reaches": int(ids.size),
                 "targets": protocol.drift_targets, "pd_window_s": window, "errors": []}
    m_activity = population(run, "M", 12)
    means = condition_means(reach_means(m_activity, onsets, dt=dt, window_s=window), ids,
                            positions.shape[0])
    after = preferred_directions(means, positions, PAPER)
    if "tuning" in before:
        out["m_pds_after"] = after
        out["m_drift_deg"] = pd_drift_deg(before["tuning"]["pds_paper"], after)
    else:
        out["errors"].append("no center-out PDs to compare with")
    for name, prefix in (("tension", "A"), ("alpha", "alpha")):
        _, pds = _vector_pds(population(run, prefix, 6), onsets, ids, positions, dt, window)
        out[f"{name}_pds_after"] = pds
        out[f"{name}_drift_deg"] = pd_drift_deg(before["muscles"][name]["pds"], pds)
    return out


# --- the whole trial ------------------------------------------------------------------------------

def analyse_trial(runs: dict, protocol: Protocol, *, spa_to_m: dict, seed: int, link_lengths,
                  fmu_path=None, port_map=None, plant_parameters=None, summary=None) -> dict:
    """Every per-trial analysis of ``runs`` (stage name -> ``cosim.core.record.Run``; "center_out"
    is the run holding training and center-out).

    ``spa_to_m``: the realised S_PA→M matrix at the end of each stage
    (``cosim.core.trial_setup.spa_to_m_matrix``); ``summary``: the trial's summary (stage errors).
    Random procedures use ``default_rng([seed, 0xA1])``.
    """
    if "center_out" not in runs:
        raise TrialAnalysisError("analyse_trial needs the center-out run")
    rng = np.random.default_rng([seed, 0xA1])
    summary = summary or {}
    stage_summaries = summary.get("stages", {})
    contraction = trial_contraction(protocol, link_lengths, fmu_path, port_map, plant_parameters)
    positions = center_out_target_positions(protocol.center_out_targets, protocol.center_out_radius)
    out: dict = {"contraction": contraction,
                 "contraction_directions": contraction_directions(contraction, positions)}
    for stage in CENTER_OUT_STAGES:
        if stage in runs:
            error = (summary.get("center_out_error_cm") if stage == "center_out"
                     else stage_summaries.get(stage, {}).get("center_out_error_cm"))
            out[stage] = center_out_stage(runs[stage], protocol, contraction, spa_to_m[stage], rng,
                                          error_cm=error, paths=stage != "center_out")
    if "drift" in runs:
        out["drift"] = drift_stage(runs["drift"], protocol, out["center_out"],
                                   error_cm=stage_summaries.get("drift", {}).get("center_out_error_cm"))
    return out


def write_analysis(analysis: dict, path) -> Path:
    """Write an analysis dict as JSON (atomically: a killed writer leaves no partial file)."""
    path = Path(path)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(json_ready(analysis, digits=6, non_finite_as_null=True)))
    tmp.replace(path)
    return path
