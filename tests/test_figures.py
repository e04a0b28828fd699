"""cosim.figures on synthetic runs: files written, panels drawn, phases absent, config-4 units."""
from __future__ import annotations

import logging
import math
import struct

import numpy as np
import pytest

from cosim.figures import (MAX_PLOT_POINTS, _envelope, arm_geometry, center_out_figure,
                           make_figures, training_figure)
from cosim.record import RunWriter, load_run

CORE_UNITS = ([f"A{i}" for i in range(18)] + [f"S_A{i}" for i in range(6)]
              + [f"S_P{i}" for i in range(6)] + [f"S_PA{i}" for i in range(12)]
              + [f"M{i}" for i in range(12)])
CONFIG1_UNITS = (CORE_UNITS + [f"CE{i}" for i in range(6)] + [f"CI{i}" for i in range(6)]
                 + [f"alpha{i}" for i in range(6)] + ["ACT0", "CHG0"])
CONFIG4_UNITS = (CORE_UNITS + [f"SYNE{i}" for i in range(12)] + [f"SYNI{i}" for i in range(12)]
                 + [f"alpha{i}" for i in range(6)] + ["ACT0", "CHG0"])
PLANT_NAMES = (["hand_x", "hand_y", "q_shoulder", "q_elbow", "qd_shoulder", "qd_elbow"]
               + [f"{kind}_{i}" for kind in ("alpha", "length", "velocity", "tension")
                  for i in range(6)])
# Rest pose of notes §1.2: insertion points (proximal, distal) with the hand at (0.3, 0.3).
GEOMETRY = {"shoulder": [0.0, 0.0], "elbow": [0.3, 0.0], "hand": [0.3, 0.3],
            "muscles": [[[-0.01, 0.04], [0.29, 0.03]], [[0.0, 0.05], [0.1, 0.04]],
                        [[0.01, -0.05], [0.11, -0.04]], [[0.0, -0.04], [0.3, -0.03]],
                        [[0.2, 0.02], [0.29, 0.03]], [[0.2, -0.02], [0.3, -0.03]]]}


def synthetic_run(path, *, unit_names=CONFIG1_UNITS, n_train=4, train_s=4.0, reps=2,
                  hold_s=1.0, dt=0.01, geometry=GEOMETRY, seed=0):
    """A run whose hand relaxes towards each target with tau = 0.3 s plus a sideways bulge."""
    rng = np.random.default_rng(seed)
    center = np.array([0.3, 0.3])
    schedule = [("train", train_s, center + rng.uniform(-0.15, 0.15, 2), -1)
                for _ in range(n_train)]
    for k in rng.permutation(8 * reps) % 8:
        angle = 2 * math.pi * k / 8
        schedule += [("center", hold_s, center, -2),
                     ("target", hold_s, center + 0.1 * np.array([math.cos(angle), math.sin(angle)]),
                      int(k))]
    weights = [f"M{j}->CE{i}" for i in range(6) for j in range(12)]
    hand = center.copy()
    meta = {"config": "synthetic", "seed": seed}
    if geometry is not None:
        meta["geometry"] = geometry
    with RunWriter(path, meta=meta, unit_names=unit_names, weight_names=weights,
                   plant_signal_names=PLANT_NAMES, block_dt=dt) as writer:
        k0 = 0
        w = np.full(len(weights), 0.075)
        for index, (phase, duration, target, target_id) in enumerate(schedule):
            n = round(duration / dt)
            t_rel = np.arange(1, n + 1) * dt
            relax = np.exp(-t_rel / 0.3)[:, None]
            normal = np.array([-(target - hand)[1], (target - hand)[0]])
            path_xy = target + (hand - target) * relax + 0.4 * normal * relax * (1 - relax)
            sp = rng.random(6)
            activities = rng.random((n, len(unit_names))) * 0.1 + 0.2
            for i in range(6):
                activities[:, unit_names.index(f"S_P{i}")] = sp[i]
                activities[:, unit_names.index(f"S_A{i}")] = sp[i] + 0.3 * relax[:, 0]
            plant = rng.normal(0, 0.01, (n, len(PLANT_NAMES)))
            plant[:, :2] = path_xy
            for j in range(n):
                w += rng.normal(0, 1e-4, w.size)
                writer.append_block((k0 + j + 1) * dt, activities[j], w, plant[j], target, sp)
            writer.add_presentation(index=index, phase=phase, t_start=k0 * dt,
                                    t_end=(k0 + n) * dt, target_xy=tuple(target),
                                    target_id=target_id)
            hand = path_xy[-1]
            k0 += n
    return load_run(path)


def png_size(path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    return struct.unpack(">II", data[16:24])


@pytest.fixture(scope="module")
def config1_run(tmp_path_factory):
    return synthetic_run(tmp_path_factory.mktemp("c1") / "run.h5")


def test_make_figures_writes_three_plausible_pngs(config1_run, tmp_path):
    paths = make_figures(config1_run, tmp_path / "figs")
    assert [p.name for p in paths] == ["fig2_training.png", "fig3_center_out.png",
                                       "fig4_reach_profiles.png"]
    for path in paths:
        width, height = png_size(path)
        # 110 dpi on 7-13 inch figures: several hundred pixels a side; a rendered plot with
        # text and lines compresses to tens of kB, an empty canvas to ~5 kB
        assert width >= 600 and height >= 600, (path.name, width, height)
        assert path.stat().st_size > 30_000, path.name


def test_training_figure_panels(config1_run):
    fig = training_figure(config1_run)
    a, b, c, d, e = fig.axes
    labels = lambda ax: [ln.get_label() for ln in ax.get_lines()]  # noqa: E731
    # A: distance trace, the 10 cm line and one yellow line per S_P change (3 of them)
    assert [ln.get_ydata()[0] for ln in a.get_lines() if ln.get_label() == "10 cm"] == [0.1]
    assert sum(ln.get_color() == "gold" for ln in a.get_lines()) == 3
    assert labels(b) == ["desired X", "desired Y", "hand X", "hand Y"]
    assert labels(c) == ["S_P0", "S_A0", "S_P1", "S_A1"]
    assert labels(d) == ["M1", "M7 (dual of M1)", "M2", "M8 (dual of M2)"]
    assert labels(e) == ["CE0", "CI0", "alpha0"]
    # shared time axis covering exactly the 4 × 4 s of training
    assert a.get_shared_x_axes().joined(a, e)
    assert e.get_xlim() == pytest.approx((0.0, 16.0), abs=0.011)


def test_config4_units_draw_the_synergy_pair(tmp_path):
    run = synthetic_run(tmp_path / "run.h5", unit_names=CONFIG4_UNITS, n_train=2, reps=1)
    fig = training_figure(run)
    assert [ln.get_label() for ln in fig.axes[4].get_lines()] == ["SYNE0", "SYNI0", "alpha0"]
    assert len(make_figures(run, tmp_path / "figs")) == 3


def test_run_without_center_out_skips_figures_3_and_4(tmp_path, caplog):
    run = synthetic_run(tmp_path / "run.h5", reps=0)
    with caplog.at_level(logging.WARNING, logger="cosim.figures"):
        paths = make_figures(run, tmp_path / "figs")
    assert [p.name for p in paths] == ["fig2_training.png"]
    skipped = " ".join(r.getMessage() for r in caplog.records)
    assert "fig3_center_out.png skipped" in skipped and "fig4_reach_profiles.png skipped" in skipped


def test_run_without_training_skips_figure_2(tmp_path, caplog):
    run = synthetic_run(tmp_path / "run.h5", n_train=0, reps=1)
    with caplog.at_level(logging.WARNING, logger="cosim.figures"):
        paths = make_figures(run, tmp_path / "figs")
    assert [p.name for p in paths] == ["fig3_center_out.png", "fig4_reach_profiles.png"]
    assert "no training presentations" in caplog.text


def test_center_out_figure_draws_arm_muscles_and_one_mean_per_target(config1_run):
    fig = center_out_figure(config1_run)
    arm_ax, paths_ax = fig.axes
    red = [ln for ln in arm_ax.get_lines() if ln.get_color() == "red"]
    assert len(red) == 6
    np.testing.assert_allclose(red[3].get_xydata(), GEOMETRY["muscles"][3])
    means = [ln for ln in paths_ax.get_lines() if ln.get_label().startswith("target ")]
    assert sorted(ln.get_label() for ln in means) == [f"target {k} (n=2)" for k in range(8)]
    assert all(ln.get_linestyle() == "-" and ln.get_linewidth() > 2 for ln in means)
    dotted = [ln for ln in paths_ax.get_lines() if ln.get_linestyle() == ":"]
    assert len(dotted) == 16  # every individual reach


def test_missing_geometry_still_draws_figure_3(tmp_path):
    run = synthetic_run(tmp_path / "run.h5", n_train=1, reps=1, geometry=None)
    assert arm_geometry(run.meta) is None
    fig = center_out_figure(run)
    assert not [ln for ln in fig.axes[0].get_lines() if ln.get_color() == "red"]
    assert arm_geometry({"config": "x", "plant": GEOMETRY}) == GEOMETRY


def test_envelope_keeps_extremes_and_bounds_the_point_count():
    rng = np.random.default_rng(1)
    t = np.arange(112_003) * 0.01
    y = rng.normal(size=t.size)
    y[5000], y[90_000] = 9.0, -9.0
    y[100:300] = np.nan  # a gap: must not break the reduction
    te, ye = _envelope(t, y)
    assert te.size <= MAX_PLOT_POINTS + 112_003 % (MAX_PLOT_POINTS // 2)
    assert np.all(np.diff(te) > 0)
    assert np.nanmax(ye) == 9.0 and np.nanmin(ye) == -9.0
    np.testing.assert_array_equal(ye, y[np.searchsorted(t, te)])
    small_t, small_y = _envelope(t[:100], y[:100])
    assert small_t.size == 100
