"""cosim.views.figures on synthetic runs: files written, panels drawn, phases absent, config-4 units."""
from __future__ import annotations

import logging
import math
import os
import struct
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

from cosim.core.record import RunWriter, load_run
from cosim.views.figures import (
    MAX_PLOT_POINTS,
    MUSCLE_NAMES,
    _envelope,
    arm_geometry,
    center_out_figure,
    make_figures,
    moving_average,
    reach_profiles_figure,
    training_figure,
)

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


def labels(ax) -> list[str]:
    """Labels of the lines of ``ax`` that reach its legend (matplotlib hides names with '_')."""
    return [ln.get_label() for ln in ax.get_lines() if not ln.get_label().startswith("_")]


def test_training_figure_panels(config1_run):
    fig = training_figure(config1_run)
    a, b, c, d, e = fig.axes
    # A: distance trace, the 10 cm line and one yellow line per S_P change (3 of them), in the key
    assert [ln.get_ydata()[0] for ln in a.get_lines() if ln.get_label() == "10 cm"] == [0.1]
    assert sum(ln.get_color() == "gold" for ln in a.get_lines()) == 3
    assert [t.get_text() for t in a.get_legend().get_texts()] == ["10 cm", "target change (S_P)"]
    assert labels(b) == ["desired X", "desired Y", "hand X", "hand Y"]
    assert labels(c) == ["S_P0", "S_A0", "S_P1", "S_A1"]
    assert labels(d) == ["M1", "M7 (dual of M1)", "M2", "M8 (dual of M2)"]
    assert labels(e)[:3] == ["CE0", "CI0", "alpha0"]
    # E: each unit raw and light under its 1 s moving average, which shows far less noise
    raw = {ln.get_label()[1:-4]: ln for ln in e.get_lines() if ln.get_label().endswith(" raw")}
    for name in ("CE0", "CI0", "alpha0"):
        smooth = next(ln for ln in e.get_lines() if ln.get_label() == name)
        assert raw[name].get_alpha() < 0.5 and raw[name].get_linewidth() < smooth.get_linewidth()
        assert np.std(smooth.get_ydata()) < np.std(raw[name].get_ydata()) / 4
    # shared time axis covering exactly the 4 × 4 s of training
    assert a.get_shared_x_axes().joined(a, e)
    assert e.get_xlim() == pytest.approx((0.0, 16.0), abs=0.011)


def test_config4_units_draw_the_synergy_pair(tmp_path):
    run = synthetic_run(tmp_path / "run.h5", unit_names=CONFIG4_UNITS, n_train=2, reps=1)
    fig = training_figure(run)
    assert labels(fig.axes[4])[:3] == ["SYNE0", "SYNI0", "alpha0"]
    assert len(make_figures(run, tmp_path / "figs")) == 3


def test_run_without_center_out_skips_figures_3_and_4(tmp_path, caplog):
    run = synthetic_run(tmp_path / "run.h5", reps=0)
    with caplog.at_level(logging.WARNING, logger="cosim.views.figures"):
        paths = make_figures(run, tmp_path / "figs")
    assert [p.name for p in paths] == ["fig2_training.png"]
    skipped = " ".join(r.getMessage() for r in caplog.records)
    assert "fig3_center_out.png skipped" in skipped and "fig4_reach_profiles.png skipped" in skipped


def test_run_without_training_skips_figure_2(tmp_path, caplog):
    run = synthetic_run(tmp_path / "run.h5", n_train=0, reps=1)
    with caplog.at_level(logging.WARNING, logger="cosim.views.figures"):
        paths = make_figures(run, tmp_path / "figs")
    assert [p.name for p in paths] == ["fig3_center_out.png", "fig4_reach_profiles.png"]
    assert "no training presentations" in caplog.text


def test_center_out_figure_draws_arm_muscles_and_one_mean_per_target(config1_run):
    fig = center_out_figure(config1_run)
    arm_ax, paths_ax = fig.axes
    muscles = [ln for ln in arm_ax.get_lines() if ln.get_label()[0].isdigit()]
    assert [ln.get_label() for ln in muscles] == [f"{i} {n}" for i, n in enumerate(MUSCLE_NAMES)]
    assert len({ln.get_color() for ln in muscles}) == 6          # colour-keyed, one per muscle
    np.testing.assert_allclose(muscles[3].get_xydata(), GEOMETRY["muscles"][3])
    assert {t.get_text() for t in arm_ax.get_legend().get_texts()} >= {ln.get_label() for ln in muscles}
    means = [ln for ln in paths_ax.get_lines() if ln.get_label().startswith("target ")]
    assert sorted(ln.get_label() for ln in means) == [f"target {k} (n=2)" for k in range(8)]
    assert all(ln.get_linestyle() == "-" and ln.get_linewidth() > 2 for ln in means)
    dotted = [ln for ln in paths_ax.get_lines() if ln.get_linestyle() == ":"]
    assert len(dotted) == 16  # every individual reach


def test_missing_geometry_still_draws_figure_3(tmp_path):
    run = synthetic_run(tmp_path / "run.h5", n_train=1, reps=1, geometry=None)
    assert arm_geometry(run.meta) is None
    fig = center_out_figure(run)
    assert not [ln for ln in fig.axes[0].get_lines() if ln.get_label()[0].isdigit()]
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


def _overlap_px(a, b) -> float:
    width = min(a.x1, b.x1) - max(a.x0, b.x0)
    height = min(a.y1, b.y1) - max(a.y0, b.y0)
    return max(width, 0.0) * max(height, 0.0)


@pytest.mark.parametrize("draw", [training_figure, center_out_figure, reach_profiles_figure])
def test_figures_have_units_panel_letters_and_legends_off_the_data(config1_run, draw):
    fig = draw(config1_run)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    axes = fig.axes
    assert [ax.get_title(loc="left") for ax in axes] == list("ABCDE"[:len(axes)])
    for ax in axes:
        assert "(" in ax.get_ylabel() and ")" in ax.get_ylabel(), ax.get_ylabel()
        # an x label with its unit on the axes or on one sharing its time axis (Fig. 2: E's)
        xlabels = [a.get_xlabel() for a in ax.get_shared_x_axes().get_siblings(ax)]
        assert any("(" in x and ")" in x for x in xlabels), xlabels
    legends = [ax.get_legend() for ax in axes if ax.get_legend() is not None] + fig.legends
    assert legends
    for legend in legends:
        box = legend.get_window_extent(renderer)
        for ax in axes:
            assert _overlap_px(box, ax.get_window_extent(renderer)) < 1.0, (legend, ax)


def test_moving_average_is_centred_and_nan_aware():
    y = np.array([0.0, 0, 0, 9, 0, 0, 0, np.nan, 3.0])
    smooth = moving_average(y, 3)
    np.testing.assert_allclose(smooth[2:5], [3.0, 3.0, 3.0])
    assert smooth[7] == pytest.approx(1.5) and smooth[8] == pytest.approx(3.0)
    # a window longer than the series (a training phase shorter than SMOOTH_S): as long as it
    np.testing.assert_array_equal(moving_average(np.arange(4.0), 10), moving_average(np.arange(4.0), 4))


def test_figures_and_animation_frames_need_no_display(config1_run, tmp_path):
    """In a fresh interpreter without DISPLAY: the figures and an animation frame are drawn by Agg
    and pyplot (which would pick a GUI backend) is never imported."""
    script = textwrap.dedent(f"""
        import sys
        from cosim.core.record import load_run
        from cosim.views.figures import make_figures
        from cosim.views.animate import ArmAnimation, arm_track
        run = load_run({str(config1_run.path)!r})
        assert len(make_figures(run, {str(tmp_path)!r})) == 3
        assert ArmAnimation(arm_track(run, 0.0, 1.0), t_from=0.0, n_frames=2).frame(1).shape[2] == 3
        assert "matplotlib.pyplot" not in sys.modules, "pyplot imported"
    """)
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MPLBACKEND")}
    result = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]


def _paper_figures():
    """Figs. 6-9 of `cosim paper` from small synthetic inputs (two configurations)."""
    from cosim.study.paper_figures import (
        direction_field_figure,
        jpca_figure,
        mass_change_figure,
        pd_distribution_figure,
    )

    rng = np.random.default_rng(3)
    pds = [("configuration 1", rng.normal(size=(12, 2)), 60.0),
           ("configuration 3", rng.normal(size=(12, 2)), 80.0)]
    jpca = [(label, rng.normal(size=(8, 20, 2)).cumsum(axis=1), "50 ms + 0.5 s") for label, *_ in pds]
    paths = {"target_ids": np.arange(8), "hand_xy": 0.3 + 0.01 * rng.normal(size=(8, 30, 2)).cumsum(1),
             "target_xy": 0.3 + 0.1 * rng.normal(size=(8, 2)), "center": [0.3, 0.3]}
    grid = np.stack(np.meshgrid(np.linspace(0, 0.6, 3), np.linspace(0, 0.6, 3)), -1).reshape(-1, 2)
    fields = {"start_xy": grid, "singles": rng.normal(size=(4, 9, 2)), "pairs": rng.normal(size=(6, 9, 2)),
              "pair_sites": np.array([[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]]),
              "resting": rng.normal(size=(9, 2))}
    return [pd_distribution_figure(pds), jpca_figure(jpca),
            mass_change_figure({"light": [("c1", paths), ("c3", paths)],
                                "heavy": [("c1", paths), ("c3", paths)]}),
            direction_field_figure(fields, "configuration 1", (0, 3))]


def test_paper_figures_have_units_and_panel_letters():
    for fig in _paper_figures():
        FigureCanvasAgg(fig).draw()
        visible = [ax for ax in fig.axes if ax.get_visible()]
        assert [ax.get_title(loc="left") for ax in visible] == list("ABCDE"[:len(visible)])
        for ax in visible:
            for label in (ax.get_xlabel(), ax.get_ylabel()):
                assert "(" in label and ")" in label, (fig.get_suptitle(), label)


def test_a_png_interrupted_while_written_leaves_no_file(config1_run, tmp_path, monkeypatch):
    """write_png writes under a temporary name: a failure while encoding leaves neither a
    truncated PNG under the figure's name nor the temporary file."""
    import matplotlib.image

    def failing_imsave(path, *args, **kwargs):
        Path(path).write_bytes(b"\x89PNG\r\n\x1a\n truncated")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(matplotlib.image, "imsave", failing_imsave)
    with pytest.raises(OSError, match="No space left"):
        make_figures(config1_run, tmp_path)
    assert list(tmp_path.iterdir()) == []
