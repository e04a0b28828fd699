"""Reaching performance of a run: the paper's learning criteria and center-out errors.

Definitions (paper, Results "The model can reach by matching perceived and desired sensory
activity" and "Center-out reaching 1"; model-notes §3.8):

* A row belongs to a presentation when ``t_start <= t < t_end``; its error is the Euclidean
  distance between the hand and *that presentation's* target (m).
* Presentation error: the mean error over the presentation's rows.
* Learned: the mean error of the last 4 training presentations (``error_l_4``) is < 10 cm.
* Failed reaches before the first success: the 0-based index of the first training presentation
  whose error is < 10 cm, i.e. the number of presentations before it (notes §3.8 write it as the
  1-based index − 1; the reference run's "first success at #3" is 2 failed reaches).
* Center-out error (``error_r``): mean error over all center-out rows, center and target phases
  both (the paper's 3.3 | 2.9 | 2.9 cm).
"""
from __future__ import annotations

import math

import numpy as np

LEARNED_BELOW_M = 0.10
LAST_PRESENTATIONS = 4
CENTER_OUT_PHASES = ("center", "target")
#: The recorded columns ``summarize`` reads besides ``t`` and the presentations (a
#: ``cosim.core.record.RunWriter`` ``keep`` mapping): the hand position.
SUMMARY_COLUMNS = {"plant": ["hand_x", "hand_y"]}


def presentation_rows(run) -> list[slice]:
    """Row slice of each presentation (rows with ``t_start <= t < t_end``), in table order."""
    t = run.t
    if t.size > 1 and np.any(np.diff(t) <= 0):
        raise ValueError("run.t must be strictly increasing to assign rows to presentations")
    starts = np.searchsorted(t, [p["t_start"] for p in run.presentations], side="left")
    stops = np.searchsorted(t, [p["t_end"] for p in run.presentations], side="left")
    return [slice(int(a), int(b)) for a, b in zip(starts, stops)]


def hand_target_distance(run) -> np.ndarray:
    """Distance (m) from the hand to the target of the presentation each row belongs to, (n,).

    NaN for rows outside every presentation (e.g. after the last recorded presentation).
    """
    distance = np.full(run.t.size, math.nan)
    hand = run.hand
    for rows, p in zip(presentation_rows(run), run.presentations):
        distance[rows] = np.linalg.norm(hand[rows] - np.asarray(p["target_xy"], dtype=float), axis=1)
    return distance


def presentation_errors(run) -> np.ndarray:
    """Mean hand–target distance (m) of each presentation; NaN for a presentation with no rows."""
    distance = hand_target_distance(run)
    return np.array([distance[rows].mean() if rows.stop > rows.start else math.nan
                     for rows in presentation_rows(run)])


def summarize(run) -> dict:
    """The run's learning and center-out metrics as a JSON-ready dict (NaN written as None).

    Keys: ``presentation_errors_m`` (every presentation, table order), ``training_errors_m``,
    ``error_last4_m`` (mean over the last ``last4_count`` ≤ 4 training presentations), ``learned``,
    ``first_success`` (index of the first training presentation under 10 cm, or None),
    ``failed_reaches`` (= first_success, or the number of training presentations if none),
    ``center_out_error_cm`` (all center-out rows), ``center_out_target_phase_error_cm``,
    ``center_out_center_phase_error_cm``, ``center_out_target_final_1s_error_cm`` (last 1 s of each
    target phase; notes §5 quote 2.2 cm), ``n_training_presentations``, ``n_reaches`` and
    ``simulated_s``. Presentations without rows (a run cut short) are left out of the training
    criteria.
    """
    distance = hand_target_distance(run)
    slices = presentation_rows(run)
    errors = presentation_errors(run)
    phases = [p["phase"] for p in run.presentations]
    training = [float(e) for e, ph in zip(errors, phases) if ph == "train" and np.isfinite(e)]

    last = training[-LAST_PRESENTATIONS:]
    error_last4 = float(np.mean(last)) if last else None
    first_success = next((i for i, e in enumerate(training) if e < LEARNED_BELOW_M), None)

    def mean_cm(selected_phases, final_s=None):
        """Mean distance (cm) over the rows of presentations in ``selected_phases``."""
        chunks = []
        for rows, p in zip(slices, run.presentations):
            if p["phase"] in selected_phases:
                d = distance[rows]
                if final_s is not None:
                    d = d[run.t[rows] >= p["t_end"] - final_s]
                chunks.append(d)
        values = np.concatenate(chunks) if chunks else np.empty(0)
        return 100.0 * float(values.mean()) if values.size else None

    return {
        "presentation_errors_m": [_json_float(e) for e in errors],
        "training_errors_m": training,
        "error_last4_m": error_last4,
        "last4_count": len(last),
        "learned": error_last4 is not None and error_last4 < LEARNED_BELOW_M,
        "first_success": first_success,
        "failed_reaches": len(training) if first_success is None else first_success,
        "center_out_error_cm": mean_cm(CENTER_OUT_PHASES),
        "center_out_target_phase_error_cm": mean_cm(("target",)),
        "center_out_center_phase_error_cm": mean_cm(("center",)),
        "center_out_target_final_1s_error_cm": mean_cm(("target",), final_s=1.0),
        "n_training_presentations": len(training),
        "n_reaches": phases.count("target"),
        "simulated_s": float(run.simulated_s),
    }


def reach_profiles(run, duration: float = 5.0) -> dict:
    """Distance to target and hand speed against time since onset, for every "target" presentation.

    Each reach takes the rows from its onset (first row with ``t >= t_start``) for ``duration`` s,
    cut at ``t_end``; reaches are aligned row by row and padded with NaN where shorter. Hand speed
    is |d(hand)/dt| by central differences over the whole trajectory (so onset rows use the sample
    before). Returns arrays of shape (n_reaches, n_samples): ``time_s`` (time since onset),
    ``distance_m``, ``speed_m_s``; ``hand_xy`` (n_reaches, n_samples, 2); ``t_axis_s``
    (n_samples,), the common time axis (median first-row delay + k × row period); ``target_ids``,
    ``target_xy`` (n_reaches, 2), ``presentation_index`` (n_reaches,).
    """
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
    n_samples = max(1, int(round(duration / run.row_dt)))
    hand = run.hand
    if run.t.size > 1:
        speed = np.linalg.norm(np.gradient(hand, run.t, axis=0), axis=1)
    else:
        speed = np.full(run.t.size, math.nan)
    reaches = [(rows, p) for rows, p in zip(presentation_rows(run), run.presentations)
               if p["phase"] == "target"]
    n = len(reaches)
    time_s = np.full((n, n_samples), math.nan)
    distance = np.full((n, n_samples), math.nan)
    speeds = np.full((n, n_samples), math.nan)
    hand_xy = np.full((n, n_samples, 2), math.nan)
    for k, (rows, p) in enumerate(reaches):
        t_rel = run.t[rows] - p["t_start"]
        keep = np.flatnonzero(t_rel < duration)[:n_samples] + rows.start
        m = keep.size
        time_s[k, :m] = run.t[keep] - p["t_start"]
        hand_xy[k, :m] = hand[keep]
        distance[k, :m] = np.linalg.norm(hand[keep] - np.asarray(p["target_xy"]), axis=1)
        speeds[k, :m] = speed[keep]
    onsets = time_s[:, 0][np.isfinite(time_s[:, 0])]
    t_axis = (float(np.median(onsets)) if onsets.size else 0.0) + np.arange(n_samples) * run.row_dt
    return {
        "time_s": time_s,
        "t_axis_s": t_axis,
        "distance_m": distance,
        "speed_m_s": speeds,
        "hand_xy": hand_xy,
        "target_ids": np.array([p["target_id"] for _, p in reaches], dtype=int),
        "target_xy": np.array([p["target_xy"] for _, p in reaches], dtype=float).reshape(n, 2),
        "presentation_index": np.array([p["index"] for _, p in reaches], dtype=int),
    }


def _json_float(x) -> float | None:
    return float(x) if np.isfinite(x) else None
