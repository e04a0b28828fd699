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


def test_kept_run_holds_the_kept_columns_as_the_file_does(tmp_path):
    """RunWriter(keep=...).kept_run(): the summary and figures of `cosim run` from memory give what
    the file read back gives."""
    sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
    try:
        from test_figures import CONFIG1_UNITS, PLANT_NAMES, synthetic_run
    finally:
        sys.path.pop(0)
    from cosim.core.metrics import SUMMARY_COLUMNS
    from cosim.core.simulation import kept_columns
    from cosim.views.figures import figure_columns

    keep = kept_columns(CONFIG1_UNITS, figure_columns(CONFIG1_UNITS))
    assert keep["plant"] == ["hand_x", "hand_y"] and keep["target_xy"] is None and "sp" not in keep
    assert {"S_P0", "S_A1", "M1", "M7", "CE0", "CI0", "alpha0"} <= set(keep["activities"])
    assert kept_columns(CONFIG1_UNITS, {}) == SUMMARY_COLUMNS
    assert figure_columns(["A0", "M0", "M1"])["sp"] is None     # no S_P units: the sp data set

    writers = []
    original = RunWriter.__init__

    def keeping(self, *args, **kwargs):
        original(self, *args, keep=keep, **kwargs)
        writers.append(self)

    RunWriter.__init__ = keeping
    try:
        from_file = synthetic_run(tmp_path / "run.h5")
    finally:
        RunWriter.__init__ = original
    kept = writers[0].kept_run()
    assert kept.unit_names == keep["activities"] and kept.plant_signal_names == ["hand_x", "hand_y"]
    assert kept.presentations == from_file.presentations and kept.meta == from_file.meta
    assert kept.blocks == from_file.blocks and kept.row_dt == from_file.row_dt
    np.testing.assert_array_equal(kept.t, from_file.t)
    np.testing.assert_array_equal(kept.hand, from_file.hand)
    np.testing.assert_array_equal(kept.target_xy, from_file.target_xy)
    for name in keep["activities"]:
        np.testing.assert_array_equal(kept.unit(name), from_file.unit(name))
    assert summarize(kept) == summarize(from_file)
    assert [p.name for p in make_figures(kept, tmp_path / "kept")] == [
        p.name for p in make_figures(from_file, tmp_path / "file")]
    for name in ("fig2_training.png", "fig3_center_out.png", "fig4_reach_profiles.png"):
        assert (tmp_path / "kept" / name).read_bytes() == (tmp_path / "file" / name).read_bytes()
    assert writers[0].kept_run().t is kept.t           # joined once
    assert len(PLANT_NAMES) > 2 and kept.loaded() == list(RUN_DATASETS)   # nothing to read
    # a reopened writer holds only the rows it adds: no kept run
    reopened = RunWriter.reopen(tmp_path / "run.h5", rows=10, blocks=10, presentations=0,
                                weight_rows=10)
    with reopened:
        assert reopened.kept_run() is None
    import pytest

    with pytest.raises(ValueError, match="keep"):
        RunWriter(tmp_path / "bad.h5", meta={}, unit_names=["a"], weight_names=[],
                  plant_signal_names=["hand_x"], keep={"weights": None})
    with pytest.raises(KeyError, match="no unit named 'b'"):
        RunWriter(tmp_path / "bad.h5", meta={}, unit_names=["a"], weight_names=[],
                  plant_signal_names=["hand_x"], keep={"activities": ["b"]})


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


def test_a_subcommand_is_parsed_without_the_other_subcommands_modules():
    """`cosim run ...` builds only the run parser: no matplotlib (the animate parser), no study."""
    code = ("import sys; from cosim.cli import COMMANDS, build_parser; "
            "args = build_parser('run').parse_args(['run', '--seed', '3']); assert args.seed == 3; "
            "print(','.join(m for m in ('matplotlib', 'h5py', 'fmpy', 'cosim.study.paper', "
            "'cosim.views.animate') if m in sys.modules))")
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert loaded.stdout.strip() == ""
    from cosim.cli import COMMANDS, build_parser

    every = build_parser()._subparsers._group_actions[0].choices
    assert list(every) == list(COMMANDS)
    assert list(build_parser("linear")._subparsers._group_actions[0].choices) == ["linear"]
