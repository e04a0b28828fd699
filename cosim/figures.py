"""The paper's figures for one run, as PNG files in the results folder.

* ``fig2_training.png``: paper Fig. 2 A–E (training phase; 5 panels sharing the time axis).
* ``fig3_center_out.png``: paper Fig. 3 A and B (arm at rest with muscle lines; hand paths of the
  center-out reaches, one colour per target, individual reaches dotted, per-target mean thick).
* ``fig4_reach_profiles.png``: paper Fig. 4 (distance to target and hand speed vs time since
  target onset, mean ± sd over all reaches).

Figures are drawn on ``matplotlib.figure.Figure`` objects rendered by Agg, without pyplot, so no
global backend state changes and no display is needed. Long time series are reduced to a min/max
envelope of at most ``MAX_PLOT_POINTS`` points per line (noise bands stay visible).
"""
from __future__ import annotations

import logging
import re
import warnings
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .metrics import LEARNED_BELOW_M, hand_target_distance, reach_profiles

log = logging.getLogger(__name__)

MAX_PLOT_POINTS = 4000
DPI = 110
# Fig 2E: the trio of muscle 0 (configs 1-3, 5), or the first synergy pair (config 4).
_TRIOS = (("CE0", "CI0", "alpha0"), ("SYNE0", "SYNI0", "alpha0"))


class FigureSkipped(Exception):
    """A figure cannot be drawn for this run (e.g. its phase is absent); the message says why."""


def make_figures(run, out_dir) -> list[Path]:
    """Write the figures this run supports into ``out_dir``; return the paths written.

    A figure whose phase is absent (no training, no center-out reaches) is skipped with a
    logged warning naming the reason.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for filename, draw in (("fig2_training.png", training_figure),
                           ("fig3_center_out.png", center_out_figure),
                           ("fig4_reach_profiles.png", reach_profiles_figure)):
        try:
            fig = draw(run)
        except FigureSkipped as why:
            log.warning("%s skipped: %s", filename, why)
            continue
        path = out_dir / filename
        FigureCanvasAgg(fig)
        fig.savefig(path, dpi=DPI)
        written.append(path)
    return written


def training_figure(run) -> Figure:
    """Paper Fig. 2: the training phase (all "train" presentations), panels A–E on one time axis.

    A: hand–target distance, 10 cm dotted line, dotted yellow verticals where S_P changes.
    B: desired (green X, red Y) vs actual (orange X, blue Y) hand coordinates.
    C: S_P (dotted) and S_A units 0 and 1. D: M units 1, 2 and their duals (M_i ↔ M_{i+n_M/2}).
    E: CE, CI, alpha of muscle 0 (SYNE0, SYNI0, alpha0 in the synergistic configuration).
    """
    training = [p for p in run.presentations if p["phase"] == "train"]
    if not training:
        raise FigureSkipped("the run has no training presentations")
    t0, t1 = training[0]["t_start"], training[-1]["t_end"]
    rows = slice(*np.searchsorted(run.t, [t0, t1], side="left"))
    if rows.stop - rows.start < 2:
        raise FigureSkipped("fewer than 2 recorded rows in the training phase")
    t = run.t[rows]

    fig = Figure(figsize=(11, 13), layout="constrained")
    axes = fig.subplots(5, 1, sharex=True)
    a, b, c, d, e = axes

    a.plot(*_envelope(t, hand_target_distance(run)[rows]), lw=0.8, color="tab:blue")
    a.axhline(LEARNED_BELOW_M, ls=":", color="k", lw=1, label="10 cm")
    for p in training[1:]:
        a.axvline(p["t_start"], ls=":", color="gold", lw=1.6)
    a.set_ylabel("distance to\ntarget (m)")
    a.legend(loc="upper right", fontsize=8)

    hand = run.hand[rows]
    desired = run.target_xy[rows]
    b.plot(*_envelope(t, desired[:, 0]), color="green", lw=1.2, label="desired X")
    b.plot(*_envelope(t, desired[:, 1]), color="red", lw=1.2, label="desired Y")
    b.plot(*_envelope(t, hand[:, 0]), color="orange", lw=0.8, label="hand X")
    b.plot(*_envelope(t, hand[:, 1]), color="tab:blue", lw=0.8, label="hand Y")
    b.set_ylabel("hand\ncoordinates (m)")
    b.legend(loc="upper right", fontsize=8, ncol=4)

    for i, color in ((0, "tab:blue"), (1, "tab:orange")):
        sp = run.unit(f"S_P{i}")[rows] if run.has_unit(f"S_P{i}") else run.sp[rows, i]
        c.plot(*_envelope(t, sp), ls=":", color=color, lw=1.4, label=f"S_P{i}")
        _plot_unit(c, run, f"S_A{i}", t, rows, color=color, lw=0.8)
    c.set_ylabel("S_P, S_A")
    c.legend(loc="upper right", fontsize=8, ncol=4)

    n_m = sum(1 for name in run.unit_names if re.fullmatch(r"M\d+", name))
    for i, color in ((1, "tab:blue"), (2, "tab:green")):
        _plot_unit(d, run, f"M{i}", t, rows, color=color, lw=0.8)
        if n_m >= 2:
            _plot_unit(d, run, f"M{i + n_m // 2}", t, rows, color=color, lw=0.8, ls="--",
                       label=f"M{i + n_m // 2} (dual of M{i})")
    d.set_ylabel("M")
    d.legend(loc="upper right", fontsize=8, ncol=4)

    trio = next((names for names in _TRIOS if all(run.has_unit(n) for n in names[:2])), _TRIOS[0])
    for name, color in zip(trio, ("tab:blue", "tab:orange", "tab:green")):
        _plot_unit(e, run, name, t, rows, color=color, lw=0.6)
    e.set_ylabel("/".join(trio))
    e.legend(loc="upper right", fontsize=8, ncol=3)
    e.set_xlabel("time (s)")
    e.set_xlim(t[0], t[-1])

    for ax, letter in zip(axes, "ABCDE"):
        ax.set_title(letter, loc="left", fontweight="bold")
    fig.suptitle(f"Training phase ({len(training)} presentations): {_run_label(run)}")
    return fig


def center_out_figure(run) -> Figure:
    """Paper Fig. 3: A, the arm at rest (muscle lines red) with the targets; B, the hand paths.

    One colour per target; dotted lines are individual reaches (whole target phases), thick lines
    the per-target mean path (row-by-row average of the reaches to that target).
    """
    profiles = _center_out_profiles(run)
    ids = profiles["target_ids"]
    unique_ids = np.unique(ids)
    colors = _target_colors(unique_ids)
    targets = {k: profiles["target_xy"][ids == k][0] for k in unique_ids}
    centers = [p["target_xy"] for p in run.presentations if p["phase"] == "center"]

    fig = Figure(figsize=(12, 6), layout="constrained")
    arm_ax, paths_ax = fig.subplots(1, 2)

    geometry = arm_geometry(run.meta)
    if geometry is not None:
        for proximal, distal in geometry["muscles"]:
            arm_ax.plot([proximal[0], distal[0]], [proximal[1], distal[1]], color="red", lw=1.5)
        joints = np.array([geometry["shoulder"], geometry["elbow"], geometry["hand"]], float)
        arm_ax.plot(joints[:, 0], joints[:, 1], "-o", color="k", lw=4, ms=6, alpha=0.6)
        arm_ax.set_title("A  arm at rest (muscle lines red)", loc="left", fontweight="bold")
    else:
        log.warning("fig3: no rest-pose arm geometry in run.meta; panel A shows targets only")
        arm_ax.set_title("A  targets (no arm geometry recorded)", loc="left", fontweight="bold")
    target_array = np.array(list(targets.values()))
    arm_ax.plot(target_array[:, 0], target_array[:, 1], "o", color="cyan", mec="k", ms=8,
                label="peripheral targets")
    for ax in (arm_ax, paths_ax):
        if centers:
            ax.plot(*centers[0], "o", color="k", ms=7, label="center")
    arm_ax.legend(loc="lower right", fontsize=8)

    hand = profiles["hand_xy"]
    for k in unique_ids:
        reaches = hand[ids == k]
        for path in reaches:
            paths_ax.plot(path[:, 0], path[:, 1], ":", color=colors[k], lw=0.9)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN tails of short reaches
            mean_path = np.nanmean(reaches, axis=0)
        paths_ax.plot(mean_path[:, 0], mean_path[:, 1], color=colors[k], lw=2.8,
                      label=f"target {k} (n={len(reaches)})")
        paths_ax.plot(*targets[k], "o", color=colors[k], mec="k", ms=9)
    paths_ax.set_title("B  hand paths", loc="left", fontweight="bold")
    paths_ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8)
    for ax in (arm_ax, paths_ax):
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    fig.suptitle(f"Center-out reaching ({len(ids)} reaches): {_run_label(run)}")
    return fig


def reach_profiles_figure(run) -> Figure:
    """Paper Fig. 4: distance to target and hand speed vs time since onset, mean ± sd band."""
    profiles = _center_out_profiles(run)
    t = profiles["t_axis_s"]
    fig = Figure(figsize=(7, 7), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    for ax, key, label in ((axes[0], "distance_m", "distance to target (cm)"),
                           (axes[1], "speed_m_s", "hand speed (cm/s)")):
        values = 100.0 * profiles[key]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # columns where every reach is NaN
            mean, sd = np.nanmean(values, axis=0), np.nanstd(values, axis=0)
        ax.fill_between(t, mean - sd, mean + sd, color="tab:blue", alpha=0.3, lw=0, label="± sd")
        ax.plot(t, mean, color="tab:blue", lw=2, label="mean")
        ax.set_ylabel(label)
        ax.legend(loc="upper right", fontsize=8)
    axes[1].set_xlabel("time since target onset (s)")
    axes[1].set_xlim(0, t[-1])
    fig.suptitle(f"Reach profiles ({len(profiles['target_ids'])} reaches): {_run_label(run)}")
    return fig


def arm_geometry(meta: dict) -> dict | None:
    """The rest-pose arm geometry in ``meta`` (key "geometry", else any top-level value of that
    shape): ``{"shoulder": [x, y], "elbow": [x, y], "hand": [x, y], "muscles": [[[xp, yp],
    [xd, yd]], ...]}``; None if absent or malformed.
    """
    candidates = [meta.get("geometry")] + [v for k, v in meta.items() if k != "geometry"]
    for value in candidates:
        if not (isinstance(value, dict) and {"shoulder", "elbow", "hand", "muscles"} <= set(value)):
            continue
        try:
            points = [np.asarray(value[k], dtype=float) for k in ("shoulder", "elbow", "hand")]
            muscles = np.asarray(value["muscles"], dtype=float)
        except (TypeError, ValueError):
            continue
        if all(p.shape == (2,) for p in points) and muscles.ndim == 3 and muscles.shape[1:] == (2, 2):
            return value
    return None


def _center_out_profiles(run) -> dict:
    reaches = [p for p in run.presentations if p["phase"] == "target"]
    if not reaches:
        raise FigureSkipped("the run has no center-out reaches ('target' presentations)")
    duration = max(p["t_end"] - p["t_start"] for p in reaches)
    profiles = reach_profiles(run, duration=duration)
    if not np.isfinite(profiles["distance_m"]).any():
        raise FigureSkipped("no recorded rows inside the center-out reaches")
    return profiles


def _plot_unit(ax, run, name, t, rows, *, label=None, **style):
    """Plot unit ``name`` if the run has it; otherwise note its absence in the legend."""
    if run.has_unit(name):
        ax.plot(*_envelope(t, run.unit(name)[rows]), label=label or name, **style)
    else:
        ax.plot([], [], label=f"{name} (not recorded)", **style)


def _envelope(t: np.ndarray, y: np.ndarray, max_points: int = MAX_PLOT_POINTS):
    """Reduce (t, y) to the min and max of ``max_points // 2`` equal bins, in time order."""
    n = y.size
    if n <= max_points:
        return t, y
    bins = max_points // 2
    width = n // bins
    used = bins * width
    blocks = y[:used].reshape(bins, width)
    offsets = np.arange(bins) * width
    # nanarg* reject all-NaN bins: give those a dummy 0 (the NaN sample itself is then plotted)
    filled = np.where(np.isnan(blocks).all(axis=1, keepdims=True), 0.0, blocks)
    lo, hi = np.nanargmin(filled, axis=1), np.nanargmax(filled, axis=1)
    index = np.unique(np.concatenate([lo + offsets, hi + offsets, np.arange(used, n)]))
    return t[index], y[index]


def _target_colors(ids) -> dict:
    from matplotlib import colormaps

    cmap = colormaps["tab10"] if len(ids) <= 10 else colormaps["hsv"]
    n = max(len(ids), 1)
    return {k: cmap(i if len(ids) <= 10 else i / n) for i, k in enumerate(ids)}


def _run_label(run) -> str:
    config = run.meta.get("config", "?")
    seed = run.meta.get("seed", "?")
    return f"config {config}, seed {seed}"
