"""The paper's figures for one run, as PNG files in the results folder.

* ``fig2_training.png``: paper Fig. 2 A–E (training phase; 5 panels sharing the time axis).
* ``fig3_center_out.png``: paper Fig. 3 A and B (arm at rest with its muscles as lines between
  their insertion points, one colour per muscle; hand paths of the center-out reaches, one colour
  per target, individual reaches dotted, per-target mean thick).
* ``fig4_reach_profiles.png``: paper Fig. 4 A and B (distance to target and hand speed vs time
  since target onset, mean ± sd over all reaches).

Conventions (what a journal asks for): every axis is labelled with its unit ("dimensionless" for
firing rates), every panel of a multi-panel figure has its bold letter, and legends sit outside
the axes so they never cover data. Figures are drawn on ``matplotlib.figure.Figure`` objects
rendered by Agg, without pyplot, so no global backend state changes and no display is needed.
Long time series are reduced to a min/max envelope of at most ``MAX_PLOT_POINTS`` points per line
(noise bands stay visible); the noisy spinal trio of Fig. 2E is drawn raw in a light colour under
a ``SMOOTH_S`` moving average, so its slow dynamics show through the noise.
"""
from __future__ import annotations

import logging
import re
import warnings
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..core.metrics import LEARNED_BELOW_M, hand_target_distance, reach_profiles

if TYPE_CHECKING:
    from matplotlib.figure import Figure

log = logging.getLogger(__name__)

MAX_PLOT_POINTS = 4000
DPI = 110
#: zlib level of the PNGs: 3 encodes in 60 % of the default 6's time, for 5-10 % more bytes.
PNG_COMPRESS_LEVEL = 3
#: Width (s) of the centred moving average drawn over the raw traces of Fig. 2E.
SMOOTH_S = 1.0
RATE = "(dimensionless)"
#: The brain's muscle order (every port map follows it; models/portmaps/arm6.toml).
MUSCLE_NAMES = ("biarticular biceps", "anterior deltoid", "posterior deltoid",
                "biarticular triceps", "brachialis", "monoarticular triceps")
MUSCLE_COLORS = ("tab:red", "tab:orange", "tab:olive", "tab:blue", "tab:purple", "tab:cyan")
# Fig 2E: the trio of muscle 0 (configs 1-3, 5), or the first synergy pair (config 4).
_TRIOS = (("CE0", "CI0", "alpha0"), ("SYNE0", "SYNI0", "alpha0"))
# Fixed axes positions (figure fractions): those constrained layout chose for a cosim run, with
# room for the labels and the legends outside the axes. Constrained layout measured every
# text's extent first: 40 % of make_figures' time.
_FIG2_GRID = dict(left=0.073, right=0.839, bottom=0.036, top=0.961, hspace=0.161)
_FIG3_GRID = dict(left=0.043, right=0.892, bottom=0.226, top=0.928, wspace=0.163)
_FIG4_GRID = dict(left=0.061, right=0.903, bottom=0.068, top=0.928, hspace=0.132)


class FigureSkipped(Exception):
    """A figure cannot be drawn for this run (e.g. its phase is absent); the message says why."""


def make_figures(run, out_dir, names=None, *, parallel: bool = False) -> list[Path]:
    """Write the figures this run supports into ``out_dir`` (those of ``FIGURES`` named in
    ``names``; default all); return the paths written, in ``FIGURES`` order.

    A figure whose phase is absent (no training, no center-out reaches) is skipped with a
    logged warning naming the reason. With ``parallel``, every figure but the first is drawn in
    a forked process of its own (``cosim.core.forked.InChildProcess``: it shares this process's
    memory, so the run is not copied) while this one draws the first: ``cosim run``'s figure
    process draws Figs. 3 and 4 side by side, 0.15 s sooner. Where it cannot fork (other
    threads) they are drawn here, one after the other; the first error is raised either way.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    chosen = [filename for filename in FIGURES if names is None or filename in names]
    helpers = []
    if parallel and len(chosen) > 1:
        from ..core.forked import InChildProcess

        for filename in chosen[1:]:
            helper = InChildProcess(partial(_write_figure, run, out_dir, filename))
            helper.submit()
            helpers.append(helper)
        chosen = chosen[:1]
    try:
        written = [_write_figure(run, out_dir, filename) for filename in chosen]
        for helper in helpers:
            written += helper.result()
    except BaseException:
        for helper in helpers:      # the others' work is not wanted (a finished one: no-op)
            helper.cancel()
        raise
    return [path for path in written if path is not None]


def _write_figure(run, out_dir: Path, filename: str) -> Path | None:
    """Draw and write one figure of ``FIGURES``; None, with a warning, where it is skipped."""
    try:
        fig = FIGURES[filename](run)
    except FigureSkipped as why:
        log.warning("%s skipped: %s", filename, why)
        return None
    path = out_dir / filename
    write_png(fig, path)
    return path


def write_png(fig: Figure, path, dpi: float = DPI) -> None:
    """Render ``fig`` with Agg at ``dpi`` and write it as PNG (the image ``fig.savefig(path,
    dpi=dpi)`` writes), under a temporary name renamed to ``path`` when complete: a PNG at
    ``path`` is never a half-written one."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.image import imsave

    fig.set_dpi(dpi)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    path = Path(path)
    incomplete = path.with_name(path.name + ".partial")
    try:
        imsave(incomplete, canvas.buffer_rgba(), format="png", origin="upper", dpi=dpi,
               pil_kwargs={"compress_level": PNG_COMPRESS_LEVEL})
        incomplete.replace(path)
    finally:
        incomplete.unlink(missing_ok=True)


def import_matplotlib() -> None:
    """Import the parts of matplotlib the figures use (0.4 s; ``cosim run`` does it in the
    process that will draw them, during the simulation)."""
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.figure  # noqa: F401
    import matplotlib.image  # noqa: F401


def figure_columns(unit_names) -> dict[str, list[str] | None]:
    """The recorded columns ``make_figures`` reads of a run with units ``unit_names``, as a
    ``cosim.core.record.RunWriter`` ``keep`` mapping: the hand, the target, and the units of
    Fig. 2 (S_P0-1, S_A0-1, every M unit, which gives the duals, and the trios of panel E),
    ``sp`` where the run has no S_P units."""
    names = list(unit_names)
    drawn = {"S_P0", "S_P1", "S_A0", "S_A1", *(n for trio in _TRIOS for n in trio)}
    units = [n for n in names if n in drawn or re.fullmatch(r"M\d+", n)]
    columns = {"activities": units, "plant": ["hand_x", "hand_y"], "target_xy": None}
    if not all(f"S_P{i}" in names for i in (0, 1)):
        columns["sp"] = None
    return columns


def panel_letter(ax, letter: str) -> None:
    """The bold panel letter at the top left of ``ax`` (a centred title may stand beside it)."""
    ax.set_title(letter, loc="left", fontweight="bold")


def outside_legend(ax, **kwargs):
    """A legend to the right of ``ax``, outside the axes, so it covers no data."""
    options = dict(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8)
    options.update(kwargs)
    return ax.legend(**options)


def moving_average(y: np.ndarray, width: int) -> np.ndarray:
    """Centred moving average over ``width`` samples (NaN-aware; the edges average what exists)."""
    width = max(1, min(int(width), y.size))   # np.convolve "same" is as long as the longer input
    finite = np.isfinite(y)
    kernel = np.ones(width)
    total = np.convolve(np.where(finite, y, 0.0), kernel, mode="same")
    count = np.convolve(finite.astype(float), kernel, mode="same")
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / count, np.nan)


def training_figure(run) -> Figure:
    """Paper Fig. 2: the training phase (all "train" presentations), panels A–E on one time axis.

    A: hand–target distance, 10 cm dotted line, dotted yellow verticals where S_P changes.
    B: desired (green X, red Y) vs actual (orange X, blue Y) hand coordinates.
    C: S_P (dotted) and S_A units 0 and 1. D: M units 1, 2 and their duals (M_i ↔ M_{i+n_M/2}).
    E: CE, CI, alpha of muscle 0 (SYNE0, SYNI0, alpha0 in the synergistic configuration): the raw
    rows light, their ``SMOOTH_S`` moving average on top (the line labelled with the unit name).
    """
    training = [p for p in run.presentations if p["phase"] == "train"]
    if not training:
        raise FigureSkipped("the run has no training presentations")
    t0, t1 = training[0]["t_start"], training[-1]["t_end"]
    rows = slice(*np.searchsorted(run.t, [t0, t1], side="left"))
    if rows.stop - rows.start < 2:
        raise FigureSkipped("fewer than 2 recorded rows in the training phase")
    t = run.t[rows]

    fig = _new_figure((12, 13))
    axes = fig.subplots(5, 1, sharex=True, gridspec_kw=_FIG2_GRID)
    a, b, c, d, e = axes

    a.plot(*_envelope(t, hand_target_distance(run)[rows]), lw=0.8, color="tab:blue")
    a.axhline(LEARNED_BELOW_M, ls=":", color="k", lw=1, label="10 cm")
    for k, p in enumerate(training[1:]):
        a.axvline(p["t_start"], ls=":", color="gold", lw=1.6,
                  label="target change (S_P)" if k == 0 else "_target change")
    a.set_ylabel("distance to\ntarget (m)")
    outside_legend(a)

    hand = run.hand[rows]
    desired = run.target_xy[rows]
    b.plot(*_envelope(t, desired[:, 0]), color="green", lw=1.2, label="desired X")
    b.plot(*_envelope(t, desired[:, 1]), color="red", lw=1.2, label="desired Y")
    b.plot(*_envelope(t, hand[:, 0]), color="orange", lw=0.8, label="hand X")
    b.plot(*_envelope(t, hand[:, 1]), color="tab:blue", lw=0.8, label="hand Y")
    b.set_ylabel("hand\ncoordinates (m)")
    outside_legend(b)

    for i, color in ((0, "tab:blue"), (1, "tab:orange")):
        sp = run.unit(f"S_P{i}")[rows] if run.has_unit(f"S_P{i}") else run.sp[rows, i]
        c.plot(*_envelope(t, sp), ls=":", color=color, lw=1.4, label=f"S_P{i}")
        _plot_unit(c, run, f"S_A{i}", t, rows, color=color, lw=0.8)
    c.set_ylabel(f"S_P, S_A rate\n{RATE}")
    outside_legend(c)

    n_m = sum(1 for name in run.unit_names if re.fullmatch(r"M\d+", name))
    for i, color in ((1, "tab:blue"), (2, "tab:green")):
        _plot_unit(d, run, f"M{i}", t, rows, color=color, lw=0.8)
        if n_m >= 2:
            _plot_unit(d, run, f"M{i + n_m // 2}", t, rows, color=color, lw=0.8, ls="--",
                       label=f"M{i + n_m // 2} (dual of M{i})")
    d.set_ylabel(f"M rate\n{RATE}")
    outside_legend(d)

    trio = next((names for names in _TRIOS if all(run.has_unit(n) for n in names[:2])), _TRIOS[0])
    width = max(1, round(SMOOTH_S / run.row_dt))
    for name, color in zip(trio, ("tab:blue", "tab:orange", "tab:green")):
        if run.has_unit(name):
            raw = run.unit(name)[rows]
            e.plot(*_envelope(t, raw), color=color, lw=0.5, alpha=0.22, label=f"_{name} raw")
            e.plot(*_envelope(t, moving_average(raw, width)), color=color, lw=1.4, label=name)
        else:
            e.plot([], [], color=color, label=f"{name} (not recorded)")
    e.plot([], [], color="0.6", lw=3, alpha=0.4, label=f"light: raw ({1000 * run.row_dt:g} ms rows)")
    e.plot([], [], color="0.3", lw=1.4, label=f"dark: {SMOOTH_S:g} s moving average")
    e.set_ylabel(f"{'/'.join(trio)} rate\n{RATE}")
    outside_legend(e)
    e.set_xlabel("time (s)")
    e.set_xlim(t[0], t[-1])

    for ax, letter in zip(axes, "ABCDE"):
        panel_letter(ax, letter)
    _suptitle(fig, f"Training phase ({len(training)} presentations): {_run_label(run)}")
    return fig


def center_out_figure(run) -> Figure:
    """Paper Fig. 3: A, the arm at rest (its muscles as lines between their insertion points, one
    colour per muscle, named in the legend) with the targets; B, the hand paths.

    One colour per target; dotted lines are individual reaches (whole target phases), thick lines
    the per-target mean path (row-by-row average of the reaches to that target).
    """
    profiles = _center_out_profiles(run)
    ids = profiles["target_ids"]
    unique_ids = np.unique(ids)
    colors = _target_colors(unique_ids)
    targets = {k: profiles["target_xy"][ids == k][0] for k in unique_ids}
    centers = [p["target_xy"] for p in run.presentations if p["phase"] == "center"]

    fig = _new_figure((13, 7))
    arm_ax, paths_ax = fig.subplots(1, 2, gridspec_kw=_FIG3_GRID)

    geometry = arm_geometry(run.meta)
    panel_letter(arm_ax, "A")
    panel_letter(paths_ax, "B")
    if geometry is not None:
        joints = np.array([geometry["shoulder"], geometry["elbow"], geometry["hand"]], float)
        arm_ax.plot(joints[:, 0], joints[:, 1], "-o", color="0.35", lw=5, ms=7, alpha=0.5,
                    solid_capstyle="round", label="arm segments", zorder=1)
        for i, (proximal, distal) in enumerate(geometry["muscles"]):
            name = MUSCLE_NAMES[i] if i < len(MUSCLE_NAMES) else "muscle"
            arm_ax.plot([proximal[0], distal[0]], [proximal[1], distal[1]], "-o", ms=3, lw=1.8,
                        color=MUSCLE_COLORS[i % len(MUSCLE_COLORS)], label=f"{i} {name}", zorder=2)
        arm_ax.set_title("arm at rest, muscles between insertion points")
    else:
        log.warning("fig3: no rest-pose arm geometry in run.meta; panel A shows targets only")
        arm_ax.set_title("targets (no arm geometry recorded)")
    target_array = np.array(list(targets.values()))
    arm_ax.plot(target_array[:, 0], target_array[:, 1], "o", color="cyan", mec="k", ms=8,
                label="peripheral targets")
    for ax in (arm_ax, paths_ax):
        if centers:
            ax.plot(*centers[0], "o", color="k", ms=7, label="center")
    arm_ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2, fontsize=8)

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
    paths_ax.set_title("hand paths (dotted: reaches; thick: mean per target)")
    paths_ax.legend(loc="center left", bbox_to_anchor=(1.02, 0.5), fontsize=8)
    for ax in (arm_ax, paths_ax):
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    _suptitle(fig, f"Center-out reaching ({len(ids)} reaches): {_run_label(run)}")
    return fig


def reach_profiles_figure(run) -> Figure:
    """Paper Fig. 4: A, distance to target and B, hand speed vs time since onset, mean ± sd band
    (one legend, outside the axes)."""
    profiles = _center_out_profiles(run)
    t = profiles["t_axis_s"]
    fig = _new_figure((8.5, 7))
    axes = fig.subplots(2, 1, sharex=True, gridspec_kw=_FIG4_GRID)
    for ax, letter, key, label in ((axes[0], "A", "distance_m", "distance to target (cm)"),
                                   (axes[1], "B", "speed_m_s", "hand speed (cm/s)")):
        values = 100.0 * profiles[key]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # columns where every reach is NaN
            mean, sd = np.nanmean(values, axis=0), np.nanstd(values, axis=0)
        ax.fill_between(t, mean - sd, mean + sd, color="tab:blue", alpha=0.3, lw=0, label="± sd")
        ax.plot(t, mean, color="tab:blue", lw=2, label="mean")
        ax.set_ylabel(label)
        panel_letter(ax, letter)
    outside_legend(axes[0])
    axes[1].set_xlabel("time since target onset (s)")
    axes[1].set_xlim(0, t[-1])
    _suptitle(fig, f"Reach profiles ({len(profiles['target_ids'])} reaches): {_run_label(run)}")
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


def _new_figure(figsize) -> Figure:
    """An empty figure; matplotlib is imported here (0.4 s), not with the module, whose
    ``figure_columns`` ``cosim run`` needs before its simulation."""
    from matplotlib.figure import Figure

    return Figure(figsize=figsize)


def _suptitle(fig: Figure, text: str) -> None:
    """The figure's title, its top 3 points below the figure's edge (constrained layout's place)."""
    fig.suptitle(text, y=1.0 - 3.0 / 72.0 / fig.get_figheight(), va="top")


def _run_label(run) -> str:
    config = run.meta.get("config", "?")
    seed = run.meta.get("seed", "?")
    return f"config {config}, seed {seed}"


#: The figures of a run, by file name, in the order they are drawn.
FIGURES = {"fig2_training.png": training_figure, "fig3_center_out.png": center_out_figure,
           "fig4_reach_profiles.png": reach_profiles_figure}
#: The figures complete once a stage has ended (their rows are all recorded): ``cosim run`` has
#: Fig. 2 drawn during the center-out reaches.
FIGURES_AFTER = {"training": ("fig2_training.png",)}
