"""A short open-loop run of the plant FMU: a few muscle excitation patterns, plotted.

``run_open_loop_demo(out_dir)`` builds the FMU if needed, drives it with 10 ms exchanges and writes
``open_loop_demo.png`` (hand path with arm snapshots, joint angles, afferents). No brain involved.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from cosim.core.plant import Plant

DT = 0.01
#: (name, excitation of muscles 0..5) held for one segment each; cycled over the duration.
PATTERNS = (
    ("elbow flexors (0, 4)", (0.4, 0.0, 0.0, 0.0, 0.4, 0.0)),
    ("elbow extensors (3, 5)", (0.0, 0.0, 0.0, 0.4, 0.0, 0.4)),
    ("anterior deltoid (1)", (0.0, 0.5, 0.0, 0.0, 0.0, 0.0)),
    ("posterior deltoid (2)", (0.0, 0.0, 0.5, 0.0, 0.0, 0.0)),
    ("co-contraction", (0.3, 0.3, 0.3, 0.3, 0.3, 0.3)),
)


def excitation_schedule(duration: float) -> tuple[np.ndarray, list[tuple[float, str]]]:
    """alpha for each 10 ms exchange, and the (start time, pattern name) of each segment."""
    n = int(round(duration / DT))
    segment = max(1, n // len(PATTERNS))
    alpha = np.zeros((n, 6))
    starts = []
    for k in range(n):
        index = min(k // segment, len(PATTERNS) - 1)
        if k % segment == 0 and k // segment < len(PATTERNS):
            starts.append((k * DT, PATTERNS[index][0]))
        alpha[k] = PATTERNS[index][1]
    return alpha, starts


def run_open_loop_demo(out_dir: Path, duration: float = 5.0, fmu_path: Path | None = None) -> Path:
    """Drive the plant open loop for ``duration`` seconds and save the plot; returns the PNG's path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    alpha, segments = excitation_schedule(duration)
    times = np.arange(len(alpha) + 1) * DT
    records = np.empty((len(alpha) + 1, len(Plant.RECORDED_OUTPUT_NAMES)))
    afferents = np.empty((len(alpha) + 1, 18))
    snapshots = []
    with Plant(instance_name="demo") as plant:
        plant.record(records[0])
        afferents[0] = plant.afferents()
        snapshots.append(plant.geometry())
        for k, a in enumerate(alpha, start=1):
            afferents[k] = plant.exchange(a, DT)
            plant.record(records[k])
            if any(abs(k * DT - (start + 0.9 * (duration / len(PATTERNS)))) < DT / 2 for start, _ in segments):
                snapshots.append(plant.geometry())
    path = out_dir / "open_loop_demo.png"
    _plot(path, times, records, afferents, snapshots, segments)
    return path


def _plot(path: Path, times, records, afferents, snapshots, segments) -> None:
    """Panels A (hand path and arm snapshots), B (joint angles), C (II), D (Ia and Ib); pattern
    names sit above B and every legend outside its axes, so no label covers a curve."""
    from .figures import RATE, outside_legend, panel_letter

    names = Plant.RECORDED_OUTPUT_NAMES
    column = {name: i for i, name in enumerate(names)}
    figure = Figure(figsize=(14, 9), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.subplots(2, 2)
    for ax, letter in zip(axes.ravel(), "ABCD"):
        panel_letter(ax, letter)   # first: a later set_title(pad=...) moves the letter along
    ax = axes[0, 0]
    ax.plot(records[:, column["hand_x"]], records[:, column["hand_y"]], color="k", lw=1.5,
            label="hand path")
    for n, snapshot in enumerate(snapshots):
        shade = 0.3 + 0.7 * n / max(1, len(snapshots) - 1)
        xs = [snapshot["shoulder"][0], snapshot["elbow"][0], snapshot["hand"][0]]
        ys = [snapshot["shoulder"][1], snapshot["elbow"][1], snapshot["hand"][1]]
        ax.plot(xs, ys, "-o", color=(0.1, 0.3, shade), lw=3, ms=4, alpha=0.8,
                label="arm at the end of each pattern (darker: later)" if n == 0 else None)
        for k, ((px, py), (dx, dy)) in enumerate(snapshot["muscles"]):
            ax.plot([px, dx], [py, dy], color=(0.8, 0.2, 0.2), lw=0.8, alpha=0.6,
                    label="muscles (insertion to insertion)" if n == 0 and k == 0 else None)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("hand path, arm and muscles")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), fontsize=8)
    ax = axes[0, 1]
    ax.plot(times, records[:, column["q_shoulder"]], label="shoulder q1")
    ax.plot(times, records[:, column["q_elbow"]], label="elbow q2")
    ends = [start for start, _ in segments[1:]] + [times[-1]]
    for number, ((start, name), end) in enumerate(zip(segments, ends), start=1):
        ax.axvline(start, color="0.8", lw=0.8)
        # a number over each pattern's segment, above the curves; the legend names it
        ax.text((start + end) / 2, 1.01, str(number), transform=ax.get_xaxis_transform(),
                ha="center", va="bottom", fontsize=8, fontweight="bold")
        ax.plot([], [], ls="", label=f"{number}: {name}")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("joint angle (rad)")
    ax.set_title("joint angles; numbers: excitation pattern", pad=20)
    outside_legend(ax, title="excitation patterns", title_fontsize=8)
    ax = axes[1, 0]
    for i in range(6):
        ax.plot(times, afferents[:, 12 + i], label=f"II_{i}")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"II rate {RATE}")
    ax.set_title("II afferents (muscle length)")
    outside_legend(ax, ncol=1)
    ax = axes[1, 1]
    for i in range(6):
        line, = ax.plot(times, afferents[:, 6 + i], label=f"Ia_{i}")
        ax.plot(times, afferents[:, i], ls="--", color=line.get_color(), label=f"Ib_{i}")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"Ia, Ib rate {RATE}")
    ax.set_title("Ia (solid; velocity), Ib (dashed; tension)")
    outside_legend(ax, ncol=2)
    figure.suptitle("arm6 plant FMU, open loop (no brain)")
    figure.savefig(path, dpi=100)
