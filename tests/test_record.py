"""cosim.core.record: the results file round trip, decimation, crash safety (a real SIGKILL) and errors."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import h5py
import numpy as np
import pytest

from cosim.core.record import RUN_DATASETS, RunFileError, RunWriter, load_run

REPO_ROOT = Path(__file__).resolve().parent.parent

UNIT_NAMES = ([f"A{i}" for i in range(18)] + [f"S_A{i}" for i in range(6)]
              + [f"S_P{i}" for i in range(6)] + [f"S_PA{i}" for i in range(12)]
              + [f"M{i}" for i in range(12)] + [f"CE{i}" for i in range(6)]
              + [f"CI{i}" for i in range(6)] + [f"alpha{i}" for i in range(6)] + ["ACT0", "CHG0"])
PLANT_NAMES = (["hand_x", "hand_y", "q_shoulder", "q_elbow", "qd_shoulder", "qd_elbow"]
               + [f"{kind}_{i}" for kind in ("alpha", "length", "velocity", "tension")
                  for i in range(6)])
WEIGHT_NAMES = [f"M{j}->CE{i}" for i in range(6) for j in range(12)]
META = {"config": "spinal", "config_toml": "[brain]\nM_slope = 1.5  # notes §3.9\n" * 50,
        "seed": 7, "versions": {"numpy": np.__version__}, "protocol": {"training_targets": 16},
        "geometry": {"shoulder": [0, 0], "elbow": [0.3, 0], "hand": [0.3, 0.3],
                     "muscles": [[[-0.01, 0.04], [0.29, 0.03]]] * 6}}


def random_rows(n_blocks: int, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    return {"t": 0.01 * np.arange(1, n_blocks + 1),
            "activities": rng.random((n_blocks, len(UNIT_NAMES))),
            "weights": rng.normal(0.1, 0.05, (n_blocks, len(WEIGHT_NAMES))),
            "plant": rng.normal(0, 1, (n_blocks, len(PLANT_NAMES))),
            "target_xy": rng.uniform(0, 0.6, (n_blocks, 2)),
            "sp": rng.random((n_blocks, 6))}


def write_rows(writer: RunWriter, rows: dict, blocks) -> None:
    for k in blocks:
        writer.append_block(rows["t"][k], rows["activities"][k], rows["weights"][k],
                            rows["plant"][k], rows["target_xy"][k], rows["sp"][k])


def new_writer(path, **kwargs) -> RunWriter:
    return RunWriter(path, meta=META, unit_names=UNIT_NAMES, weight_names=WEIGHT_NAMES,
                     plant_signal_names=PLANT_NAMES, **kwargs)


PRESENTATIONS = [dict(index=0, phase="train", t_start=0.0, t_end=4.0, target_xy=(0.2, 0.4),
                      target_id=-1),
                 dict(index=1, phase="center", t_start=4.0, t_end=5.0, target_xy=(0.3, 0.3),
                      target_id=-2),
                 dict(index=2, phase="target", t_start=5.0, t_end=6.0, target_xy=(0.4, 0.3),
                      target_id=0)]


def test_round_trip_float64_is_exact(tmp_path):
    # 1234 rows: two full 500-row chunks written from append_block, the rest at close.
    rows = random_rows(1234)
    with new_writer(tmp_path / "run.h5", dtype="float64", block_dt=0.01) as writer:
        write_rows(writer, rows, range(1234))
        for p in PRESENTATIONS:
            writer.add_presentation(**p)
    run = load_run(tmp_path / "run.h5")
    for name, expected in rows.items():
        np.testing.assert_array_equal(getattr(run, name), expected, err_msg=name)
    assert run.meta == META
    assert (run.unit_names, run.weight_names, run.plant_signal_names) == (
        UNIT_NAMES, WEIGHT_NAMES, PLANT_NAMES)
    assert run.presentations == PRESENTATIONS
    assert run.closed and run.error is None
    assert run.simulated_s == pytest.approx(12.34, abs=1e-12)
    np.testing.assert_array_equal(run.unit("M7"), rows["activities"][:, UNIT_NAMES.index("M7")])
    np.testing.assert_array_equal(run.signal("tension_3"),
                                  rows["plant"][:, PLANT_NAMES.index("tension_3")])
    np.testing.assert_array_equal(run.weight("M2->CE1"),
                                  rows["weights"][:, WEIGHT_NAMES.index("M2->CE1")])
    np.testing.assert_array_equal(run.hand, rows["plant"][:, :2])


def test_default_storage_is_float32_with_float64_time(tmp_path):
    rows = random_rows(300)
    with new_writer(tmp_path / "run.h5") as writer:
        write_rows(writer, rows, range(300))
    run = load_run(tmp_path / "run.h5")
    assert run.t.dtype == np.float64
    np.testing.assert_array_equal(run.t, rows["t"])
    for name in ("activities", "weights", "plant", "target_xy", "sp"):
        assert getattr(run, name).dtype == np.float32
        np.testing.assert_array_equal(getattr(run, name), rows[name].astype(np.float32))


def test_file_is_self_describing(tmp_path):
    with new_writer(tmp_path / "run.h5", sample_every=2, block_dt=0.005, chunk_rows=64) as w:
        write_rows(w, random_rows(10), range(10))
    with h5py.File(tmp_path / "run.h5", "r") as f:
        assert f.attrs["format"] == "cosim-run"
        assert f.attrs["row_dt"] == pytest.approx(0.01)
        assert list(f["plant"].attrs["columns"]) == PLANT_NAMES
        assert f["t"].attrs["units"] == "s"
        assert f["activities"].chunks == (64, len(UNIT_NAMES))
        assert f["activities"].maxshape == (None, len(UNIT_NAMES))
        assert json.loads(f.attrs["meta_json"])["seed"] == 7


def test_sample_every_keeps_one_block_in_n(tmp_path):
    rows = random_rows(100)
    with new_writer(tmp_path / "run.h5", sample_every=3, chunk_rows=7) as writer:
        write_rows(writer, rows, range(100))
    run = load_run(tmp_path / "run.h5")
    kept = np.arange(0, 100, 3)  # blocks 0, 3, ..., 99
    np.testing.assert_array_equal(run.t, rows["t"][kept])
    np.testing.assert_array_equal(run.sp, rows["sp"][kept].astype(np.float32))
    assert run.row_dt == pytest.approx(0.03)
    assert run.simulated_s == pytest.approx(1.0)  # all 100 blocks, not just the kept ones


def test_exception_in_with_block_keeps_rows_and_records_error(tmp_path):
    rows = random_rows(40)
    with pytest.raises(RuntimeError, match="plant diverged"):
        with new_writer(tmp_path / "run.h5") as writer:
            write_rows(writer, rows, range(40))
            raise RuntimeError("plant diverged")
    run = load_run(tmp_path / "run.h5")
    assert len(run.t) == 40
    assert run.error == "RuntimeError: plant diverged"


def test_meta_accepts_numpy_values_and_paths(tmp_path):
    meta = {"elbow": np.array([0.3, 0.0]), "seed": np.int64(4), "fmu": tmp_path / "arm.fmu"}
    with RunWriter(tmp_path / "run.h5", meta=meta, unit_names=["u"], weight_names=[],
                   plant_signal_names=["hand_x", "hand_y"]):
        pass
    run = load_run(tmp_path / "run.h5")
    assert run.meta == {"elbow": [0.3, 0.0], "seed": 4, "fmu": str(tmp_path / "arm.fmu")}
    assert len(run.t) == 0 and run.presentations == []


def test_run_without_plastic_weights(tmp_path):
    with RunWriter(tmp_path / "run.h5", meta={}, unit_names=["S_P0"], weight_names=[],
                   plant_signal_names=["hand_x", "hand_y"], chunk_rows=4) as writer:
        for k in range(10):
            writer.append_block(0.01 * k, [k], [], [0.1 * k, 0.2], [0.3, 0.3], np.zeros(6))
    run = load_run(tmp_path / "run.h5")
    assert run.weights.shape == (10, 0)
    np.testing.assert_allclose(run.hand[:, 0], 0.1 * np.arange(10), rtol=1e-6)


_KILLED_WRITER = textwrap.dedent("""
    import sys, time
    import numpy as np
    from cosim.core.record import RunWriter
    n_units, path = 8, sys.argv[1]
    def row(k):  # every value encodes its block index, so the reader can check them
        return (0.01 * k, k + np.arange(n_units) / 10, np.full(3, -k), np.full(2, 2 * k),
                np.array([k, -k]), np.full(6, k % 7))
    w = RunWriter(path, meta={"seed": 3}, unit_names=[f"u{i}" for i in range(n_units)],
                  weight_names=["a", "b", "c"], plant_signal_names=["hand_x", "hand_y"],
                  chunk_rows=50, dtype="float64")
    for k in range(275):            # full chunks are written at 50, 100, ..., 250 rows
        w.append_block(*row(k))
    w.add_presentation(index=0, phase="train", t_start=0.0, t_end=2.75, target_xy=(0.1, 0.2),
                       target_id=-1)
    w.flush()                       # 275 rows and 1 presentation are now on disk
    for k in range(275, 305):       # 30 rows: less than a chunk, so they stay in memory
        w.append_block(*row(k))
    w.add_presentation(index=1, phase="center", t_start=2.75, t_end=3.05, target_xy=(0.3, 0.3),
                       target_id=-2)
    print("READY", flush=True)
    time.sleep(60)
""")


def kill_writer_after(script: str, path: Path, lines_to_wait: int) -> list[str]:
    """Run ``script`` in a child Python, read ``lines_to_wait`` lines of its output, SIGKILL it."""
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    with subprocess.Popen([sys.executable, "-c", script, str(path)], stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True, env=env) as child:
        try:
            lines = [child.stdout.readline().strip() for _ in range(lines_to_wait)]
            if not all(lines):
                raise AssertionError(f"writer child ended early: {child.stderr.read()}")
            child.send_signal(signal.SIGKILL)
            assert child.wait(timeout=10) == -signal.SIGKILL
        finally:
            if child.poll() is None:
                child.kill()
                child.wait()
    return lines


def test_writer_killed_with_sigkill_leaves_file_readable_up_to_last_flush(tmp_path):
    path = tmp_path / "killed.h5"
    assert kill_writer_after(_KILLED_WRITER, path, 1) == ["READY"]
    run = load_run(path)
    k = np.arange(275)
    np.testing.assert_array_equal(run.t, 0.01 * k)
    np.testing.assert_array_equal(run.activities, k[:, None] + np.arange(8) / 10)
    np.testing.assert_array_equal(run.weights, np.repeat(-k[:, None], 3, axis=1))
    np.testing.assert_array_equal(run.hand, np.repeat(2 * k[:, None], 2, axis=1))
    np.testing.assert_array_equal(run.target_xy, np.column_stack([k, -k]))
    np.testing.assert_array_equal(run.sp, np.repeat((k % 7)[:, None], 6, axis=1))
    assert [p["phase"] for p in run.presentations] == ["train"]
    assert run.meta == {"seed": 3}
    assert not run.closed
    assert run.simulated_s == pytest.approx(2.75)


_FREE_RUNNING_WRITER = textwrap.dedent("""
    import sys
    import numpy as np
    from cosim.core.record import RunWriter
    w = RunWriter(sys.argv[1], meta={}, unit_names=[f"u{i}" for i in range(74)],
                  weight_names=[f"w{i}" for i in range(600)],
                  plant_signal_names=["hand_x", "hand_y"], chunk_rows=100)
    base, k = np.arange(74) / 100, 0
    while True:                      # writes (chunks and flushes) never stop: the kill lands anywhere
        w.append_block(0.01 * k, base + (k % 1000), np.full(600, k % 1000), [k % 1000, 0.0],
                       [0.3, 0.3], np.zeros(6))
        k += 1
        if k % 400 == 0:
            w.flush()
            print("FLUSHED", k, flush=True)
""")


def test_writer_killed_while_writing_keeps_a_consistent_prefix(tmp_path):
    path = tmp_path / "killed.h5"
    assert kill_writer_after(_FREE_RUNNING_WRITER, path, 3)[-1] == "FLUSHED 1200"
    run = load_run(path)
    n = len(run.t)
    # at least the 3 reported flushes; HDF5 is written only in whole 100-row chunks
    assert n >= 1200 and n % 100 == 0
    k = np.arange(n)
    np.testing.assert_array_equal(run.t, 0.01 * k)
    np.testing.assert_allclose(run.activities, (k % 1000)[:, None] + np.arange(74) / 100, atol=1e-4)
    np.testing.assert_array_equal(run.weights, np.repeat((k % 1000)[:, None], 600, axis=1))


def test_descriptive_errors(tmp_path):
    with pytest.raises(TypeError, match="JSON-serialisable"):
        RunWriter(tmp_path / "a.h5", meta={"x": object()}, unit_names=["u"], weight_names=[],
                  plant_signal_names=["hand_x", "hand_y"])
    with pytest.raises(ValueError, match="unique"):
        RunWriter(tmp_path / "b.h5", meta={}, unit_names=["u", "u"], weight_names=[],
                  plant_signal_names=["hand_x", "hand_y"])
    with pytest.raises(ValueError, match="sample_every"):
        new_writer(tmp_path / "c.h5", sample_every=0)
    with new_writer(tmp_path / "d.h5") as writer:
        rows = random_rows(2)
        with pytest.raises(ValueError, match=r"activities has shape \(73,\)"):
            writer.append_block(0.0, rows["activities"][0][:-1], rows["weights"][0],
                                rows["plant"][0], rows["target_xy"][0], rows["sp"][0])
        with pytest.raises(ValueError, match="phase must be one of"):
            writer.add_presentation(index=0, phase="reach", t_start=0, t_end=1,
                                    target_xy=(0, 0), target_id=0)
        write_rows(writer, rows, range(2))
    with pytest.raises(RuntimeError, match="closed"):
        write_rows(writer, rows, range(1))
    run = load_run(tmp_path / "d.h5")
    with pytest.raises(KeyError, match="did you mean"):
        run.unit("M13")
    with pytest.raises(RunFileError, match="no run file"):
        load_run(tmp_path / "missing.h5")
    with h5py.File(tmp_path / "other.h5", "w") as f:
        f["x"] = 1
    with pytest.raises(RunFileError, match="not a cosim-run file"):
        load_run(tmp_path / "other.h5")
    (tmp_path / "junk.h5").write_bytes(b"not hdf5 at all")
    with pytest.raises(RunFileError, match="cannot open"):
        load_run(tmp_path / "junk.h5")


def test_weights_have_their_own_sampling_period(tmp_path):
    rows = random_rows(103)
    with new_writer(tmp_path / "run.h5", sample_every=2, weights_every=10, chunk_rows=4,
                    dtype="float64") as writer:
        write_rows(writer, rows, range(103))
    run = load_run(tmp_path / "run.h5")
    assert run.weights_every == 10 and run.sample_every == 2
    np.testing.assert_array_equal(run.t, rows["t"][::2])
    np.testing.assert_array_equal(run.weights_t, rows["t"][::10])
    np.testing.assert_array_equal(run.weights, rows["weights"][::10])
    np.testing.assert_array_equal(run.weight("M3->CE1"),
                                  rows["weights"][::10, WEIGHT_NAMES.index("M3->CE1")])
    with h5py.File(tmp_path / "run.h5", "r") as f:
        assert f.attrs["weight_row_dt"] == pytest.approx(0.1) and f.attrs["format_version"] == 2


def test_reopen_continues_a_file_as_if_never_stopped(tmp_path):
    rows = random_rows(90, seed=3)
    with new_writer(tmp_path / "whole.h5", sample_every=2, weights_every=7, chunk_rows=5) as writer:
        write_rows(writer, rows, range(90))
        writer.add_presentation(**PRESENTATIONS[0])
    writer = new_writer(tmp_path / "cut.h5", sample_every=2, weights_every=7, chunk_rows=5)
    write_rows(writer, rows, range(41))
    writer.flush()
    counts = writer.counts()
    write_rows(writer, rows, range(41, 60))   # written after the "checkpoint", then a "kill"
    writer.add_presentation(**PRESENTATIONS[1])
    writer.flush()
    writer._file.close()
    with RunWriter.reopen(tmp_path / "cut.h5", **counts, chunk_rows=3) as resumed:
        write_rows(resumed, rows, range(41, 90))
        resumed.add_presentation(**PRESENTATIONS[0])
    whole, cut = load_run(tmp_path / "whole.h5"), load_run(tmp_path / "cut.h5")
    for name in ("t", "weights_t", "activities", "weights", "plant", "target_xy", "sp"):
        np.testing.assert_array_equal(getattr(cut, name), getattr(whole, name), err_msg=name)
    assert cut.presentations == whole.presentations and cut.closed and cut.blocks == 90
    with pytest.raises(RunFileError, match="fewer than"):
        RunWriter.reopen(tmp_path / "cut.h5", **{**counts, "rows": 10_000})


def test_filters_apply_once_the_run_is_complete_also_after_a_resume(tmp_path):
    # A run being written is never filtered (a kill then leaves every chunk readable); close packs it.
    rows = random_rows(60, seed=4)
    with new_writer(tmp_path / "plain.h5", chunk_rows=5) as writer:
        write_rows(writer, rows, range(60))
    writer = new_writer(tmp_path / "cut.h5", chunk_rows=5, compression="gzip", compression_level=1)
    write_rows(writer, rows, range(33))
    writer.flush()
    counts = writer.counts()
    with h5py.File(tmp_path / "cut.h5", "r") as f:
        assert f["activities"].compression is None and not f.attrs["closed"]
    writer._file.close()                       # a "kill"
    with RunWriter.reopen(tmp_path / "cut.h5", **counts) as resumed:
        write_rows(resumed, rows, range(33, 60))
    with h5py.File(tmp_path / "cut.h5", "r") as f:
        assert {f[name].compression for name in RUN_DATASETS} == {"gzip"} and f.attrs["closed"]
        assert [f["activities"].dims[i][0].name for i in (0, 1)] == ["/t", "/unit"]   # scales kept
    plain, packed = (load_run(tmp_path / name, datasets=RUN_DATASETS) for name in ("plain.h5", "cut.h5"))
    for name in ("t", "weights_t", *RUN_DATASETS):
        np.testing.assert_array_equal(getattr(packed, name), getattr(plain, name), err_msg=name)
    assert packed.closed and packed.blocks == 60 and not (tmp_path / "cut.h5.packing").exists()


def test_close_without_packing_then_pack(tmp_path):
    # cosim run closes its files unpacked and packs them while its figures are drawn
    rows = random_rows(40, seed=5)
    with new_writer(tmp_path / "run.h5", chunk_rows=5, compression="gzip") as writer:
        write_rows(writer, rows, range(40))
        writer.close(pack=False)
    with h5py.File(tmp_path / "run.h5", "r") as f:
        assert f["activities"].compression is None and f.attrs["closed"]
    unpacked = load_run(tmp_path / "run.h5", datasets=RUN_DATASETS)
    writer.pack()
    with h5py.File(tmp_path / "run.h5", "r") as f:
        assert {f[name].compression for name in RUN_DATASETS} == {"gzip"}
    packed = load_run(tmp_path / "run.h5", datasets=RUN_DATASETS)
    for name in ("t", "weights_t", *RUN_DATASETS):
        np.testing.assert_array_equal(getattr(packed, name), getattr(unpacked, name), err_msg=name)
    before = (tmp_path / "run.h5").stat().st_mtime_ns
    writer.pack()                               # once: a second call leaves the file alone
    assert (tmp_path / "run.h5").stat().st_mtime_ns == before
    with new_writer(tmp_path / "open.h5", compression="gzip") as still_open:
        with pytest.raises(RuntimeError, match="close it before packing"):
            still_open.pack()


def test_a_run_that_failed_is_left_unfiltered(tmp_path):
    with pytest.raises(RuntimeError, match="plant failed"):
        with new_writer(tmp_path / "failed.h5", chunk_rows=5, compression="gzip") as writer:
            write_rows(writer, random_rows(12), range(12))
            raise RuntimeError("plant failed")
    run = load_run(tmp_path / "failed.h5")
    assert run.error == "RuntimeError: plant failed" and run.t.size == 12
    with h5py.File(tmp_path / "failed.h5", "r") as f:
        assert f["activities"].compression is None


def test_a_version_1_file_is_still_read(tmp_path):
    rows = random_rows(12)
    with new_writer(tmp_path / "old.h5", sample_every=3) as writer:
        write_rows(writer, rows, range(12))
    with h5py.File(tmp_path / "old.h5", "r+") as f:     # the layout before weights_every
        f.attrs["format_version"] = 1
        for name in ("weights_every", "weight_row_dt", "weight_rows_flushed"):
            del f.attrs[name]
        del f["weights_t"]
    run = load_run(tmp_path / "old.h5")
    assert run.weights_every == 3 and run.weights.shape == (4, len(WEIGHT_NAMES))
    np.testing.assert_array_equal(run.weights_t, run.t)


@pytest.mark.parametrize("compression", ["gzip", "lzf", {"weights": "gzip", "sp": "lzf"}])
def test_compressed_files_hold_the_same_data(tmp_path, compression):
    rows = random_rows(57, seed=5)
    with new_writer(tmp_path / "plain.h5", chunk_rows=8, weights_every=3) as writer:
        write_rows(writer, rows, range(57))
    with new_writer(tmp_path / "packed.h5", chunk_rows=8, weights_every=3, compression=compression,
                    compression_level=1) as writer:
        write_rows(writer, rows, range(57))
        writer.flush()
        write_rows(writer, rows, range(3))      # rows after a flush land in a compressed chunk
    plain, packed = (load_run(tmp_path / name, datasets=RUN_DATASETS) for name in ("plain.h5", "packed.h5"))
    for name in RUN_DATASETS:
        np.testing.assert_array_equal(getattr(packed, name)[:len(getattr(plain, name))], getattr(plain, name))
    with h5py.File(tmp_path / "packed.h5", "r") as f:
        wanted = compression if isinstance(compression, str) else None
        assert f["activities"].compression == wanted
        assert f["weights"].compression == (compression if isinstance(compression, str) else "gzip")


def test_columns_of_compressed_data_sets_read_the_data_once(tmp_path):
    rows = random_rows(40, seed=6)
    with new_writer(tmp_path / "packed.h5", chunk_rows=8, compression="gzip") as writer:
        write_rows(writer, rows, range(40))
    run = load_run(tmp_path / "packed.h5")
    np.testing.assert_array_equal(run.unit(UNIT_NAMES[1]), rows["activities"][:, 1].astype(np.float32))
    assert "activities" in run.loaded()      # one decompression of every chunk, then from memory
    np.testing.assert_array_equal(run.unit(UNIT_NAMES[2]), rows["activities"][:, 2].astype(np.float32))


def test_compression_names_are_checked(tmp_path):
    with pytest.raises(ValueError, match="unknown data sets"):
        new_writer(tmp_path / "x.h5", compression={"weigths": "gzip"})
    with pytest.raises(ValueError, match="compression must be None"):
        new_writer(tmp_path / "x.h5", compression="zstd")
    assert not (tmp_path / "x.h5").exists()


def test_wide_data_sets_get_chunks_within_the_chunk_cache(tmp_path):
    with RunWriter(tmp_path / "w.h5", meta=META, unit_names=UNIT_NAMES,
                   weight_names=[f"w{i}" for i in range(600)], plant_signal_names=PLANT_NAMES):
        pass
    with h5py.File(tmp_path / "w.h5", "r") as f:
        assert f["weights"].chunks == (109, 600)      # 256 KiB of float32
        assert f["activities"].chunks == (500, len(UNIT_NAMES))


@pytest.mark.parametrize("background", [True, False])
def test_full_buffers_are_written_by_the_writing_thread_in_order(tmp_path, background):
    """Rows filling the buffer several times over (each full buffer goes to the writing thread,
    or is written in place without one) land in order, equal to the rows given; flush leaves no
    write in flight."""
    rows = random_rows(2600, seed=3)
    with new_writer(tmp_path / "run.h5", buffer_rows=300, chunk_rows=100, dtype="float64",
                    background=background) as writer:
        write_rows(writer, rows, range(2600))
        assert (writer._io is not None) == background
        writer.flush()
        assert writer._job is None
        with h5py.File(tmp_path / "run.h5", "r") as f:   # flushed: readable as it stands
            assert f.attrs["rows_flushed"] == 2600
    run = load_run(tmp_path / "run.h5")
    for name in ("t", "activities", "plant", "target_xy", "sp"):
        np.testing.assert_array_equal(getattr(run, name) if name != "t" else run.t, rows[name])
    np.testing.assert_array_equal(run.weights, rows["weights"])


def test_an_error_in_the_writing_thread_is_raised_in_the_caller(tmp_path, monkeypatch):
    """A write that fails in the writing thread is not lost: the next call that waits for it
    (here the flush) raises it, and the file is marked as failed."""
    rows = random_rows(700)
    writer = new_writer(tmp_path / "run.h5", buffer_rows=200)

    def failing(*args):
        raise OSError("disk full")

    monkeypatch.setattr(writer, "_append_rows", failing)
    with pytest.raises(OSError, match="disk full"):
        with writer:
            write_rows(writer, rows, range(700))
            writer.flush()
    assert writer._io is None      # the thread was stopped with the writer


def test_the_copy_packed_as_the_run_goes_is_the_file_packing_at_the_end_writes(tmp_path, monkeypatch):
    """gzip throughout: the writing thread writes the packed copy chunk by chunk as the run goes
    (RunWriter's _PackedCopy). Every data set, its layout and filters, and every attribute equal
    those of the file packed at the end (the route of a resumed run), for row counts that leave
    partial chunks, a flush in the middle of a chunk and full buffers written by the thread."""
    rows = random_rows(1333, seed=8)
    presentations = [dict(p, t_start=4.0 * i, t_end=4.0 * i + 4.0, index=i) for i, p in
                     enumerate(PRESENTATIONS * 2)]

    def write(path):
        with new_writer(path, chunk_rows=64, buffer_rows=200, weights_every=7, compression="gzip",
                        compression_level=1) as writer:
            write_rows(writer, rows, range(555))
            writer.add_presentation(**presentations[0])
            writer.flush()
            write_rows(writer, rows, range(555, 1333))
            for p in presentations[1:]:
                writer.add_presentation(**p)
            assert (writer._copy is not None) == (path.name == "as_it_goes.h5")
        assert not path.with_name(path.name + ".packing").exists()

    write(tmp_path / "as_it_goes.h5")
    monkeypatch.setattr("cosim.core.record._gzip_level", lambda filters: None)
    write(tmp_path / "at_the_end.h5")
    with h5py.File(tmp_path / "as_it_goes.h5", "r") as a, h5py.File(tmp_path / "at_the_end.h5", "r") as b:
        assert set(a) == set(b) and dict(a.attrs).keys() == dict(b.attrs).keys()
        for key, value in b.attrs.items():
            assert np.array_equal(a.attrs[key], value), key
        for name in b:
            for what in ("shape", "dtype", "chunks", "compression", "compression_opts", "shuffle"):
                assert getattr(a[name], what) == getattr(b[name], what), (name, what)
            assert np.array_equal(a[name][...], b[name][...]), name
    run = load_run(tmp_path / "as_it_goes.h5", datasets=RUN_DATASETS)
    np.testing.assert_array_equal(run.activities, rows["activities"].astype(np.float32))
    np.testing.assert_array_equal(run.weights, rows["weights"][::7].astype(np.float32))
    assert run.closed and len(run.presentations) == len(presentations)


def test_a_failed_run_leaves_no_packed_copy(tmp_path):
    with pytest.raises(RuntimeError, match="plant failed"):
        with new_writer(tmp_path / "failed.h5", chunk_rows=5, buffer_rows=20, compression="gzip") as writer:
            write_rows(writer, random_rows(100), range(100))
            raise RuntimeError("plant failed")
    assert not (tmp_path / "failed.h5.packing").exists()
    assert load_run(tmp_path / "failed.h5").t.size == 100
