"""The figures of ``cosim paper``'s report: the paper's Figs. 5–9 from the per-trial analyses
(``analysis.json``) and the direction fields (Figs. 2–4 are drawn per trial by
``cosim.views.figures``).

* ``fig5_pd_polar_<config>.png``: Fig. 5 (Results "Center-out reaching 2"): A, mean rate of each M
  unit per target (wedges), its PD (red) and predicted PD (black); B, each muscle's required
  contraction per target and its direction of maximum contraction; C, the mean activity of the
  tension A units per target and its vector sum.
* ``fig6_pd_distributions.png``: Fig. 6, the 12 PD vectors of each configuration with the main
  axis (gray dotted) and its 45° rotation (red dotted).
* ``fig7_jpca.png``: Fig. 7, the condition-averaged M trajectories in the first jPCA plane,
  coloured by their initial jPC1 value (green smallest, red largest).
* ``fig8_mass_change.png``: Fig. 8, hand paths with the light and the heavy arm.
* ``fig9_direction_fields_<config>.png``: Fig. 9, the fields of two stimulation sites, both
  overlapped, the pair's field against the sum of the two, and the resting field.

Agg rendering on ``Figure`` objects (no pyplot), like ``cosim.views.figures``, with its conventions:
units on every axis (rates are dimensionless; polar radii are stated in the row titles), a bold
letter on every panel, legends and colour keys in titles or outside the axes.
"""
from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LinearSegmentedColormap
from matplotlib.figure import Figure

from ..core.jsonsafe import nested_get

log = logging.getLogger(__name__)
DPI = 100
_LETTERS = "ABCDEFGHIJKLMNOPQRSTUVWXYZ"
_GREEN_RED = LinearSegmentedColormap.from_list("green_red", ["tab:green", "gold", "tab:red"])


def _letter(ax, index: int) -> None:
    """Bold panel letter at the top left of ``ax`` (the centred title stays free for text)."""
    ax.set_title(_LETTERS[index % len(_LETTERS)], loc="left", fontweight="bold")


def _lettered_row(n: int) -> tuple[Figure, np.ndarray]:
    """A figure with one row of ``n`` lettered panels (A, B, ...), at least 7 inches wide."""
    fig = Figure(figsize=(max(4 * n, 7), 4.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, n))
    for index, ax in enumerate(axes):
        _letter(ax, index)
    return fig, axes


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=DPI)
    return path


def _arrow(ax, angle: float, length: float, color: str, lw: float = 2.0) -> None:
    ax.annotate("", xy=(angle, length), xytext=(0.0, 0.0),
                arrowprops=dict(arrowstyle="->", color=color, lw=lw))


def _wedges(ax, values, title: str, arrows=()) -> None:
    """Polar wedges: one per target (target k at 2 pi k / K), plus (vector, color) arrows scaled
    so the longest arrow reaches the largest wedge."""
    values = np.asarray(values, dtype=float)
    k = values.size
    angles = 2 * np.pi * np.arange(k) / k
    ax.bar(angles, values, width=2 * np.pi / k * 0.9, color="tab:purple", alpha=0.55)
    top = max(float(np.nanmax(values)), 1e-12)
    longest = max([float(np.hypot(*v)) for v, _ in arrows] + [1e-12])
    for vector, color in arrows:
        _arrow(ax, math.atan2(vector[1], vector[0]), top * float(np.hypot(*vector)) / longest, color)
    ax.set_title(f"{title}\nmax {top:.2g}", fontsize=9)   # the scale, as radii carry no labels
    ax.set_xticklabels([])
    ax.set_yticklabels([])


def pd_polar_figure(analysis: dict, label: str) -> Figure:
    """Fig. 5 A–C of one trial (see the module docstring)."""
    co = analysis["center_out"]
    tuning = co["tuning"]
    means = np.asarray(tuning["cond_means"], dtype=float)
    pds = np.asarray(tuning["pds_paper"], dtype=float)
    predicted = np.asarray(tuning["predicted"], dtype=float)
    contraction = np.asarray(analysis["contraction"], dtype=float)
    directions = np.asarray(analysis["contraction_directions"], dtype=float)
    tension = co["muscles"]["tension"]
    fig = Figure(figsize=(15, 11), layout="constrained")
    top, middle, bottom = fig.subfigures(3, 1, height_ratios=[2, 1, 1])
    axes = top.subplots(2, 6, subplot_kw={"projection": "polar"})
    for j, ax in enumerate(axes.ravel()):
        tuned = "" if tuning["tuned"][j] else " (not tuned)"
        _wedges(ax, means[:, j], f"M{j}{tuned}", [(pds[j], "red"), (predicted[j], "black")])
    top.suptitle("A  mean rate per target (radius: rate, dimensionless, linear from 0), PD (red) "
                 "and predicted PD (black)", x=0.02, ha="left", fontweight="bold")
    for ax, i in zip(middle.subplots(1, 6, subplot_kw={"projection": "polar"}), range(6)):
        _wedges(ax, contraction[i], f"muscle {i}", [(directions[i], "red")])
    middle.suptitle("B  required contraction (l0 − l)/l0 per target (radius: dimensionless), "
                    "direction of maximum contraction (red)", x=0.02, ha="left", fontweight="bold")
    t_means = np.asarray(tension["cond_means"], dtype=float)
    t_pds = np.asarray(tension["pds"], dtype=float)
    for ax, i in zip(bottom.subplots(1, 6, subplot_kw={"projection": "polar"}), range(6)):
        _wedges(ax, t_means[:, i], f"A{i} (tension {i})", [(t_pds[i], "black")])
    bottom.suptitle("C  tension A units per target (radius: rate, dimensionless) and their vector "
                    "sums (black)", x=0.02, ha="left", fontweight="bold")
    fig.suptitle(f"Directional tuning of M: {label}")
    return fig


def pd_distribution_figure(panels) -> Figure:
    """Fig. 6: ``panels`` = [(label, pds (12, 2), main axis in degrees)]."""
    fig, axes = _lettered_row(len(panels))
    for ax, (label, pds, axis_deg) in zip(axes, panels):
        pds = np.asarray(pds, dtype=float)
        scale = max(float(np.max(np.linalg.norm(pds, axis=1))), 1e-12)
        for vector in pds / scale:
            ax.annotate("", xy=tuple(vector), xytext=(0, 0),
                        arrowprops=dict(arrowstyle="->", color="tab:blue", lw=1.8))
        for angle, color in ((axis_deg, "gray"), (axis_deg + 45.0, "red")):
            c, s = math.cos(math.radians(angle)), math.sin(math.radians(angle))
            ax.plot([-1.1 * c, 1.1 * c], [-1.1 * s, 1.1 * s], ":", color=color, lw=1.5)
        ax.set_xlim(-1.15, 1.15)
        ax.set_ylim(-1.15, 1.15)
        ax.set_aspect("equal")
        ax.set_title(f"{label}\nmain axis {axis_deg:.0f}°", fontsize=10)
        ax.set_xlabel("PD x component (normalised to the longest)")
        ax.set_ylabel("PD y component (normalised)")
    fig.suptitle("PD vectors of the 12 M units (gray: main axis; red: rotated 45°)")
    return fig


def jpca_figure(panels) -> Figure:
    """Fig. 7: ``panels`` = [(label, projections (K, T, 2), window text)]."""
    fig, axes = _lettered_row(len(panels))
    for ax, (label, projections, window) in zip(axes, panels):
        proj = np.asarray(projections, dtype=float)
        first = proj[:, 0, 0]
        span = np.ptp(first) or 1.0
        for trace, start in zip(proj, first):
            color = _GREEN_RED((start - first.min()) / span)
            ax.plot(trace[:, 0], trace[:, 1], color=color, lw=1.6)
            ax.plot(*trace[0], "o", color=color, ms=3)
            ax.annotate("", xy=tuple(trace[-1]), xytext=tuple(trace[-2]),
                        arrowprops=dict(arrowstyle="->", color=color, lw=1.6))
        ax.set_xlabel("jPC1 (M rate, dimensionless)")
        ax.set_ylabel("jPC2 (M rate, dimensionless)")
        ax.set_title(f"{label}\n{window}", fontsize=10)
    fig.suptitle("M population in the first jPCA plane, one trace per target\n"
                 "colour: initial jPC1 (green smallest, red largest)")
    return fig


def mass_change_figure(panels) -> Figure:
    """Fig. 8: ``panels`` = {stage: [(label, paths dict)]} for the stages light and heavy."""
    stages = [s for s in ("light", "heavy") if panels.get(s)]
    n = max(len(panels[s]) for s in stages)
    fig = Figure(figsize=(max(4 * n, 7), 4.2 * len(stages)), layout="constrained")
    axes = np.atleast_2d(fig.subplots(len(stages), n, squeeze=False))
    colors = [f"C{k}" for k in range(10)]
    index = 0
    for row, stage in zip(axes, stages):
        for ax, (label, paths) in zip(row, panels[stage]):
            _letter(ax, index)
            index += 1
            ids = np.asarray(paths["target_ids"], dtype=int)
            hand = np.asarray(paths["hand_xy"], dtype=float)
            targets = np.asarray(paths["target_xy"], dtype=float)
            for k in np.unique(ids):
                color = colors[k % len(colors)]
                for path in hand[ids == k]:
                    ax.plot(path[:, 0], path[:, 1], ":", color=color, lw=0.8)
                with np.errstate(all="ignore"):
                    ax.plot(*np.nanmean(hand[ids == k], axis=0).T, color=color, lw=2.4)
                ax.plot(*targets[k], "o", color=color, mec="k", ms=8)
            ax.plot(*paths["center"], "o", color="k", ms=6)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_title(f"{label}: {stage} arm", fontsize=10)
            ax.set_xlabel("x (m)")
            ax.set_ylabel("y (m)")
        for ax in row[len(panels[stage]):]:
            ax.set_visible(False)
    fig.suptitle("Hand paths after the mass change\n(dotted: reaches; thick: mean per target; "
                 "circles: targets; black: center)")
    return fig


def fixed_point(start_xy, displacement) -> np.ndarray | None:
    """Fixed point of the least-squares affine field D ≈ J x + c, x* = −J⁻¹ c (None if J is
    singular): the approximate convergence point marked in Fig. 9."""
    x = np.asarray(start_xy, dtype=float)
    d = np.asarray(displacement, dtype=float)
    design = np.column_stack([x, np.ones(len(x))])
    coef, *_ = np.linalg.lstsq(design, d, rcond=None)
    jac, c = coef[:2].T, coef[2]
    if np.linalg.cond(jac) > 1e8:
        return None
    return -np.linalg.solve(jac, c)


def direction_field_figure(fields: dict, label: str, sites=(0, 3)) -> Figure:
    """Fig. 9 for sites a, b: D(a), D(b), both overlapped, D(a+b) (green) against D(a) + D(b)
    (purple), and the resting field; dots mark the fields' approximate fixed points."""
    a, b = sites
    x = fields["start_xy"]
    pair = [tuple(p) for p in fields["pair_sites"].tolist()].index((a, b))
    d_a, d_b, d_ab = fields["singles"][a], fields["singles"][b], fields["pairs"][pair]
    panels = [(f"D({a})", [(d_a, "tab:blue")]), (f"D({b})", [(d_b, "tab:red")]),
              ("A and B overlapped", [(d_a, "tab:blue"), (d_b, "tab:red")]),
              (f"D({a}+{b}) green, D({a}) + D({b}) purple",
               [(d_ab, "tab:green"), (d_a + d_b, "tab:purple")]),
              ("resting field", [(fields["resting"], "gray")])]
    fig = Figure(figsize=(20, 4.6), layout="constrained")
    axes = fig.subplots(1, len(panels))
    scale = max(float(np.max(np.linalg.norm(d, axis=1))) for _, arrows in panels for d, _ in arrows)
    for index, (ax, (title, arrows)) in enumerate(zip(axes, panels)):
        _letter(ax, index)
        for d, color in arrows:
            ax.quiver(x[:, 0], x[:, 1], d[:, 0], d[:, 1], color=color, angles="xy",
                      scale_units="xy", scale=scale / 0.08, width=0.006)
            point = fixed_point(x, d)
            if point is not None and np.all(np.abs(point) < 2.0):
                ax.plot(*point, "o", color=color, mec="k", ms=8)
        ax.plot(0.3, 0.3, "+", color="k", ms=10)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    fig.suptitle(f"Direction fields of the isolated cord: {label} (arrows: hand displacement, "
                 f"scaled alike in every panel; dots: fixed points; +: hand at rest pose)")
    return fig


def make_paper_figures(plan, data: dict, folder) -> list[tuple[Path, str]]:
    """Draw every figure the finished results allow; returns (path, description) pairs.

    The representative trial of each configuration is its first seed's (as the paper shows one
    simulation per configuration).
    """
    from brain import load_config
    from brain.spec import spinal_sites

    from .configs import config_number, config_source
    from .direction_fields import load_fields

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []

    def label(config):
        return f"configuration {config_number(config) or '?'} ({config})"

    reps = {}
    for config in plan.configs:
        first = next((t for t in data["trials"][config]
                      if t["seed"] == plan.seeds[0] and t.get("analysis")), None)
        if first is not None and "tuning" in first["analysis"].get("center_out", {}):
            reps[config] = first["analysis"]
    for config, analysis in reps.items():
        path = folder / f"fig5_pd_polar_{config}.png"
        written.append((_save(pd_polar_figure(analysis, f"{label(config)}, seed {plan.seeds[0]}"),
                              path), f"Fig. 5 directional tuning, {label(config)}"))
    if reps:
        panels = [(label(c), a["center_out"]["tuning"]["pds_original"],
                   a["center_out"]["tuning"]["main_axis_original_deg"]) for c, a in reps.items()]
        written.append((_save(pd_distribution_figure(panels), folder / "fig6_pd_distributions.png"),
                        "Fig. 6 PD distributions and main axes"))
        panels = []
        for c, a in reps.items():
            jp = a["center_out"].get("jpca", {}).get("paper")
            if jp:
                start, duration = jp["window_s"]
                panels.append((label(c), jp["projections"],
                               f"{1000 * start:.0f} ms + {duration:g} s after onset"))
        if panels:
            written.append((_save(jpca_figure(panels), folder / "fig7_jpca.png"),
                            "Fig. 7 rotational dynamics (jPCA)"))
    mass_panels = {"light": [], "heavy": []}
    for config in plan.configs:
        mass = data["mass"].get(config)
        for stage in mass_panels:
            paths = nested_get(mass, "analysis", stage, "paths")
            if paths:
                mass_panels[stage].append((label(config), paths))
    if any(mass_panels.values()):
        written.append((_save(mass_change_figure(mass_panels), folder / "fig8_mass_change.png"),
                        "Fig. 8 hand paths with the light and the heavy arm"))
    for config in plan.configs:
        if data["fields"].get(config) is None:
            continue
        _, _, n_sites = spinal_sites(load_config(config_source(config)))
        fields = load_fields(Path(plan.out_dir) / "fields" / config, n_sites)
        sites = (0, 3) if n_sites > 3 else (0, 1)
        path = folder / f"fig9_direction_fields_{config}.png"
        written.append((_save(direction_field_figure(fields, label(config), sites), path),
                        f"Fig. 9 direction fields, {label(config)}"))
    return written


