"""PNG plots of a linearised loop (Agg on ``matplotlib.figure.Figure``, no pyplot, as
``cosim.views.figures``): Bode and Nyquist of the loop-at-a-time gains, singular values of L, the
closed-loop poles in the z-plane, and the spectral radius against the slope multiplier."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .margins import frequency_grid, frequency_response, loop_at_a_time, singular_values
from .operating import KNOBS

DPI = 110


def _save(fig, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=DPI)
    return path


def loop_plots(model, out_dir, *, gain_search=None, label: str = "") -> list[Path]:
    """Write bode.png, nyquist.png, singular_values.png, poles.png (and, with ``gain_search``,
    spectral_radius.png) for ``model`` (``cosim.linear.analysis.LoopModel``) into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    omega = frequency_grid(model.L.dt)
    Lw = frequency_response(model.L, omega)
    Li = loop_at_a_time(Lw)
    hz = omega / (2 * np.pi)
    names = [f"α{i}" for i in range(Li.shape[1])]
    paths = []

    fig = Figure(figsize=(8, 7), layout="constrained")
    ax_m, ax_p = fig.subplots(2, 1, sharex=True)
    for i, name in enumerate(names):
        ax_m.semilogx(hz, 20 * np.log10(np.abs(Li[:, i])), label=name)
        ax_p.semilogx(hz, np.degrees(np.unwrap(np.angle(Li[:, i]))), label=name)
    ax_m.axhline(0.0, color="k", lw=0.6)
    ax_p.axhline(-180.0, color="k", lw=0.6)
    ax_m.set_ylabel("|L_i| (dB)")
    ax_p.set_ylabel("phase (deg)")
    ax_p.set_xlabel("frequency (Hz)")
    ax_m.legend(ncol=3, fontsize=8)
    ax_m.set_title(f"Loop-at-a-time gains (muscle inputs) {label}")
    paths.append(_save(fig, out / "bode.png"))

    fig = Figure(figsize=(7, 7), layout="constrained")
    ax = fig.subplots()
    for i, name in enumerate(names):
        line, = ax.plot(Li[:, i].real, Li[:, i].imag, label=name)
        ax.plot(Li[:, i].real, -Li[:, i].imag, color=line.get_color(), ls=":", lw=0.8)
    ax.plot([-1], [0], "r+", ms=14, mew=2)
    t = np.linspace(0, 2 * np.pi, 200)
    ax.plot(np.cos(t), np.sin(t), color="0.7", lw=0.6)
    ax.set_aspect("equal")
    ax.set_xlabel("Re L_i")
    ax.set_ylabel("Im L_i")
    ax.legend(fontsize=8)
    ax.set_title(f"Nyquist, loop at a time (−1 marked) {label}")
    paths.append(_save(fig, out / "nyquist.png"))

    fig = Figure(figsize=(8, 5), layout="constrained")
    ax = fig.subplots()
    sv = singular_values(Lw)
    for j in range(sv.shape[1]):
        ax.loglog(hz, sv[:, j], label=f"σ{j + 1}")
    ax.axhline(1.0, color="k", lw=0.6)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("singular value of L")
    ax.legend(ncol=3, fontsize=8)
    ax.set_title(f"Singular values of L(e^jωh) {label}")
    paths.append(_save(fig, out / "singular_values.png"))

    fig = Figure(figsize=(11, 5.5), layout="constrained")
    ax_all, ax_zoom = fig.subplots(1, 2)
    for ax in (ax_all, ax_zoom):
        ax.plot(np.cos(t), np.sin(t), color="k", lw=0.6)
        ax.plot(model.poles.real, model.poles.imag, "x", ms=5)
        ax.set_aspect("equal")
        ax.set_xlabel("Re z")
        ax.set_ylabel("Im z")
    ax_zoom.set_xlim(0.95, 1.02)
    ax_zoom.set_ylim(-0.06, 0.06)
    ax_all.set_title(f"Closed-loop poles (h = {1e3 * model.L.dt:g} ms) {label}")
    ax_zoom.set_title(f"near z = 1: radius {model.spectral_radius:.5f}")
    paths.append(_save(fig, out / "poles.png"))

    if gain_search is not None and gain_search.models:
        ks = np.array(sorted(gain_search.models))
        radius = np.array([gain_search.models[k].spectral_radius for k in ks])
        fig = Figure(figsize=(7, 4.5), layout="constrained")
        ax = fig.subplots()
        ax.plot(ks, radius, "o-")
        ax.axhline(1.0, color="k", lw=0.6)
        ax.axvline(1.0, color="0.5", ls="--", lw=0.8, label="paper's slopes")
        ax.set_xlabel(f"slope multiplier k ({KNOBS[gain_search.knob]})")
        ax.set_ylabel("closed-loop spectral radius per 10 ms")
        ax.legend()
        paths.append(_save(fig, out / "spectral_radius.png"))
    return paths
