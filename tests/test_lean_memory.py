"""Lean memory (issue 12 §3): run files are read lazily, and `cosim` carries only what a
subcommand needs (a full `cosim run` peaked at 382 MiB, 115 MiB of it python-control imported
for the `linear` subcommand's parser)."""
from __future__ import annotations

import subprocess
import sys

import numpy as np

from cosim.core.metrics import summarize
from cosim.core.record import RUN_DATASETS, RunWriter, load_run
from cosim.views.figures import make_figures


def small_run(path, n=300):
    units = ["S_P0", "S_P1", "S_A0", "S_A1", "M0", "M1", "M2", "M3"]
    signals = ["hand_x", "hand_y", "q_shoulder", "q_elbow"]
    rng = np.random.default_rng(3)
    with RunWriter(path, meta={"config": "test"}, unit_names=units, weight_names=["a->b", "c->d"],
                   plant_signal_names=signals, chunk_rows=64, weights_every=10) as writer:
        for k in range(n):
            writer.append_block(k * 0.01, rng.random(len(units)), rng.random(2),
                                [0.3 + 0.01 * rng.random(), 0.3, 0.1, 1.5], (0.3, 0.3), np.zeros(6))
            if k % 100 == 99:
                writer.add_presentation(index=k // 100, phase="train", t_start=(k - 99) * 0.01,
                                        t_end=(k + 1) * 0.01, target_xy=(0.3, 0.32), target_id=-1)
    return path


def test_load_run_reads_data_sets_on_demand_with_the_same_values(tmp_path):
    path = small_run(tmp_path / "run.h5")
    run = load_run(path)
    assert run.loaded() == []
    assert run.unit_names[:2] == ["S_P0", "S_P1"] and run.weight_names == ["a->b", "c->d"]
    hand = run.hand                      # two columns of the plant signals, nothing else
    m2 = run.unit("M2")
    assert run.loaded() == []
    summary = summarize(run)
    assert run.loaded() == [] and summary["simulated_s"] == 3.0
    eager = load_run(path, datasets=RUN_DATASETS)
    assert eager.loaded() == list(RUN_DATASETS)
    np.testing.assert_array_equal(hand, eager.hand)
    np.testing.assert_array_equal(m2, eager.activities[:, eager.unit_names.index("M2")])
    assert summarize(eager) == summary
    # a whole data set, once read, is kept and serves the columns
    np.testing.assert_array_equal(run.activities, eager.activities)
    assert run.loaded() == ["activities"]
    assert np.shares_memory(run.unit("M2"), run.activities)
    assert run.weights.shape == (30, 2) and run.weights_t.shape == (30,)
    assert load_run(path, datasets=("plant",)).loaded() == ["plant"]


def test_figures_read_only_what_they_draw(tmp_path):
    sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
    try:
        from test_figures import synthetic_run
    finally:
        sys.path.pop(0)
    synthetic_run(tmp_path / "run.h5")
    run = load_run(tmp_path / "run.h5")
    assert len(make_figures(run, tmp_path)) == 3
    assert "activities" not in run.loaded() and "weights" not in run.loaded()
    assert run._columns["weights"] == {}


def test_the_cosim_parser_imports_no_analysis_libraries():
    code = ("import sys; from cosim.cli import build_parser; build_parser(); "
            "print(','.join(m for m in ('control', 'dask', 'distributed', 'scipy', 'numba') "
            "if m in sys.modules))")
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert loaded.stdout.strip() == ""


def test_linear_knob_choices_are_the_knobs():
    from cosim.linear.cli import KNOB_CHOICES
    from cosim.linear.operating import KNOBS

    assert KNOB_CHOICES == tuple(KNOBS)
