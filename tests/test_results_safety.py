"""Never lose a result, round 2: one writer per folder, damaged checkpoints and results files,
SIGTERM, write failures, and a plant FMU that crashes or hangs (docs/results.md)."""
from __future__ import annotations

import os
import random
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_resume import ROOT, SHORT, comparable, cosim, datasets, one_line_error

from cosim.core.checkpoint import (
    CHECKPOINT_FILE,
    PREVIOUS_CHECKPOINT_FILE,
    DamagedCheckpointError,
    read_checkpoint,
)
from cosim.core.folder_lock import LOCK_FILE, FolderLock, FolderLockedError
from plant_fmu.build import build_fmu


def same_run(folder: Path, reference: Path) -> None:
    """``folder`` holds the run ``reference`` holds: every data set equal, the same summary."""
    a, b = datasets(folder / "run.h5"), datasets(reference / "run.h5")
    assert a.keys() == b.keys()
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert comparable(folder / "summary.json") == comparable(reference / "summary.json")


@pytest.fixture(scope="module")
def lone(fast_protocol, tmp_path_factory) -> Path:
    """The short run with the fast (checkpoint at every flush) protocol, alone and uninterrupted."""
    out = tmp_path_factory.mktemp("lone") / "run"
    done = cosim("run", "--protocol", fast_protocol, *SHORT, "--out", out)
    assert done.returncode == 0, done.stderr
    return out


def wait_for(path: Path, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert time.monotonic() < deadline, f"{path} did not appear"
        time.sleep(0.02)


# --- one writer per folder -------------------------------------------------------------------------

def test_second_writer_is_refused_and_the_first_run_is_untouched(fast_protocol, lone, tmp_path):
    out = tmp_path / "run"
    first = cosim("run", "--protocol", fast_protocol, *SHORT, "--out", out, background=True)
    try:
        wait_for(out / "run.h5")
        started = time.monotonic()
        second = cosim("run", "--protocol", fast_protocol, *SHORT, "--out", out, timeout=30)
        elapsed = time.monotonic() - started
    finally:
        assert first.wait(timeout=120) == 0
    line = one_line_error(second)
    assert elapsed < 2.0 + 1.5, elapsed      # the interpreter's start-up is most of it
    assert f"{out} is in use by process {first.pid}" in line, line
    assert not (out / LOCK_FILE).exists()
    same_run(out, lone)


def test_a_stale_lock_is_taken_over_and_said(tmp_path):
    folder = tmp_path / "results"
    folder.mkdir()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (folder / LOCK_FILE).write_text(f'{{"pid": {dead.pid}, "host": "h", "started": "yesterday"}}')
    said = []
    with FolderLock(folder, report=said.append):
        assert said and f"left by process {dead.pid}" in said[0] and "no longer running" in said[0]
        holder = (folder / LOCK_FILE).read_text()
        assert f'"pid": {os.getpid()}' in holder
    assert not (folder / LOCK_FILE).exists()


def test_a_lock_held_by_another_process_refuses_at_once(tmp_path):
    folder = tmp_path / "held"
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from cosim.core.folder_lock import FolderLock\n"
         f"with FolderLock({str(folder)!r}):\n    print('held', flush=True); time.sleep(30)"],
        cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        started = time.monotonic()
        with pytest.raises(FolderLockedError, match=f"in use by process {holder.pid}"):
            FolderLock(folder).acquire()
        assert time.monotonic() - started < 0.5
    finally:
        holder.kill()
        holder.wait()
    with FolderLock(folder):      # the kernel released it with the process: no takeover needed
        pass


# --- checkpoints and results files that were damaged --------------------------------------------------

def stopped_run(fast_protocol, out: Path, after_checkpoints: int) -> None:
    """A run stopped by a SIGTERM that it sends itself after writing ``after_checkpoints``
    checkpoints (deterministic: the trial stops at the next exchange boundary)."""
    code = (
        "import os, signal, sys\n"
        "from cosim.core import checkpoint, simulation\n"
        "from cosim.cli import main\n"
        "write, calls = checkpoint.write_checkpoint, [0]\n"
        "def counting(*args, **kwargs):\n"
        "    write(*args, **kwargs)\n"
        "    calls[0] += 1\n"
        f"    if calls[0] == {after_checkpoints}:\n"
        "        os.kill(os.getpid(), signal.SIGTERM)\n"
        "simulation.write_checkpoint = counting\n"
        "sys.exit(main(sys.argv[1:]))\n")
    done = subprocess.run([sys.executable, "-c", code, "run", "--protocol", str(fast_protocol), *SHORT,
                           "--out", str(out), "--no-progress"], cwd=ROOT, capture_output=True, text=True,
                          env={**os.environ, "OPENBLAS_NUM_THREADS": "1"}, timeout=120)
    assert done.returncode == 143, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cosim run: stopped by SIGTERM at t = "), done.stderr
    assert "kept; continue with: cosim run" in lines[0] and lines[0].endswith("--resume"), lines[0]
    assert (out / CHECKPOINT_FILE).is_file() and (out / PREVIOUS_CHECKPOINT_FILE).is_file()


def test_a_truncated_checkpoint_resumes_from_the_previous_one(fast_protocol, lone, tmp_path):
    out = tmp_path / "run"
    stopped_run(fast_protocol, out, after_checkpoints=30)
    newest = out / CHECKPOINT_FILE
    newest.write_bytes(newest.read_bytes()[: newest.stat().st_size // 2])
    done = cosim("run", "--protocol", fast_protocol, *SHORT, "--out", out, "--resume")
    assert done.returncode == 0, done.stderr
    assert f"{newest} is damaged; continuing from the previous checkpoint" in done.stderr
    assert "Traceback" not in done.stderr
    same_run(out, lone)
    assert not newest.exists() and not (out / PREVIOUS_CHECKPOINT_FILE).exists()


def test_two_damaged_checkpoints_are_one_line(fast_protocol, tmp_path):
    out = tmp_path / "run"
    stopped_run(fast_protocol, out, after_checkpoints=5)
    for name in (CHECKPOINT_FILE, PREVIOUS_CHECKPOINT_FILE):
        (out / name).write_bytes(b"PK\x03\x04 not a whole zip")
    with pytest.raises(DamagedCheckpointError, match=f"{out / CHECKPOINT_FILE} is damaged"):
        read_checkpoint(out)
    line = one_line_error(cosim("run", "--protocol", fast_protocol, *SHORT, "--out", out, "--resume"))
    assert "is damaged" in line and "--overwrite" in line


def test_a_truncated_results_file_starts_again_and_keeps_the_damaged_one(fast_protocol, lone, tmp_path):
    out = tmp_path / "run"
    stopped_run(fast_protocol, out, after_checkpoints=30)
    results = out / "run.h5"
    results.write_bytes(results.read_bytes()[: results.stat().st_size // 2])
    done = cosim("run", "--protocol", fast_protocol, *SHORT, "--out", out, "--resume")
    assert done.returncode == 0, done.stderr
    said = [line for line in done.stderr.splitlines() if "damaged" in line]
    assert len(said) == 1 and "starts again from t = 0" in said[0] and "run.h5.damaged" in said[0], said
    assert (out / "run.h5.damaged").is_file()
    same_run(out, lone)


# --- signals ---------------------------------------------------------------------------------------

def test_sigterm_at_a_random_time_stops_in_one_line_and_resumes_bit_identical(fast_protocol, lone, tmp_path):
    out = tmp_path / "run"
    run = subprocess.Popen([sys.executable, "-m", "cosim.cli", "run", "--protocol", str(fast_protocol), *SHORT,
                            "--out", str(out), "--no-progress"], cwd=ROOT, stderr=subprocess.PIPE,
                           stdout=subprocess.DEVNULL, text=True, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    wait_for(out / "run.h5")
    time.sleep(random.Random().uniform(0.0, 0.6))
    run.send_signal(signal.SIGTERM)
    stderr = run.communicate(timeout=60)[1]
    if run.returncode == 0:
        pytest.skip("the run ended before the signal came")     # a very fast machine
    assert run.returncode == 143, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "stopped by SIGTERM at t = " in lines[0] and "--resume" in lines[0], stderr
    done = cosim("run", "--protocol", fast_protocol, *SHORT, "--out", out, "--resume")
    assert done.returncode == 0, done.stderr
    same_run(out, lone)


# --- write failures -------------------------------------------------------------------------------

def limited_file_size(limit: int):
    def apply():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)     # a write past the limit fails with EFBIG
    return apply


def test_a_write_that_fails_is_one_line_and_resume_completes(lone, fast_protocol, tmp_path):
    """A file-size limit makes HDF5's own write fail (EFBIG), the failure a full disk gives when the
    free-space check before each write cannot see it (a quota, another writer)."""
    out = tmp_path / "run"
    done = subprocess.run([sys.executable, "-m", "cosim.cli", "run", "--protocol", str(fast_protocol), *SHORT,
                           "--out", str(out), "--no-progress"], cwd=ROOT, capture_output=True, text=True,
                          env={**os.environ, "OPENBLAS_NUM_THREADS": "1"},
                          preexec_fn=limited_file_size(1_200_000), timeout=120)
    assert done.returncode == 1, (done.returncode, done.stderr)
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert lines[0].startswith(f"cosim run: error: cannot write {out}"), lines[0]
    assert "File too large" in lines[0] and "free space there" in lines[0] and "--resume" in lines[0]
    resumed = cosim("run", "--protocol", fast_protocol, *SHORT, "--out", out, "--resume")
    assert resumed.returncode == 0, resumed.stderr
    same_run(out, lone)


def test_a_full_disk_is_seen_before_hdf5_writes(lone, fast_protocol, tmp_path, monkeypatch):
    """The free-space check: the writer stops while its file is whole (checkpoint kept), and the
    resumed run equals the lone one."""
    from cosim.core import checkpoint
    from cosim.core.checkpoint import ResultsWriteError
    from cosim.core.trial_spec import TrialSpec
    from cosim.trial import run_trial

    out = tmp_path / "run"
    real_free = checkpoint.free_bytes
    monkeypatch.setattr(checkpoint, "free_bytes",
                        lambda path: 3_000_000 if (out / "run.h5").is_file()
                        and (out / "run.h5").stat().st_size > 400_000 else real_free(path))
    spec = TrialSpec(protocol=fast_protocol, progress=False,
                     protocol_overrides={"training_targets": 2, "training_presentation_s": 10,
                                         "center_out_repetitions": 1})
    with pytest.raises(ResultsWriteError) as failed:
        run_trial(spec, out)
    assert "No space left on device" in str(failed.value) and "checkpoint at t = " in str(failed.value)
    monkeypatch.setattr(checkpoint, "free_bytes", real_free)
    run_trial(spec, out, resume=True)
    same_run(out, lone)


# --- a plant that crashes or hangs -------------------------------------------------------------------

@pytest.fixture(scope="module")
def faulty_plants(tmp_path_factory) -> dict[str, Path]:
    """arm6 built to crash (SIGSEGV) and to hang in fmi2DoStep from t = 2 s on."""
    folder = tmp_path_factory.mktemp("faulty")
    return {kind: build_fmu(folder / f"{kind}.fmu", force=True, variant="arm6",
                            defines={"COSIM_TEST_FAULT_AT": 2.0, "COSIM_TEST_FAULT_KIND": code})
            for kind, code in (("crash", 1), ("hang", 2))}


def faulty_run(plant: Path, out: Path, *extra) -> subprocess.CompletedProcess:
    return cosim("run", "--plant", plant, "--port-map", ROOT / "models/portmaps/arm6.toml", "--no-calibrate",
                 *SHORT, "--out", out, *extra, timeout=120)


def test_a_crashing_plant_is_one_line_naming_fmu_call_and_time(faulty_plants, tmp_path):
    done = faulty_run(faulty_plants["crash"], tmp_path / "run")
    assert done.returncode == 1, done.stderr
    lines = done.stderr.strip().splitlines()
    assert lines == [f"cosim run: error: the plant {faulty_plants['crash']} crashed (SIGSEGV, segmentation "
                     "fault) in fmi2DoStep at t = 2.000 s"], done.stderr
    assert not list((tmp_path / "run").glob("*.packing"))     # the dead child's temporary files


def test_a_hanging_plant_is_stopped_within_the_bound(faulty_plants, tmp_path):
    started = time.monotonic()
    done = faulty_run(faulty_plants["hang"], tmp_path / "run", "--plant-timeout", "1.5")
    elapsed = time.monotonic() - started
    assert done.returncode == 1, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and f"the plant {faulty_plants['hang']} did not return from fmi2DoStep within 1.5 s " \
        "at t = 2.000 s" in lines[0], done.stderr
    assert elapsed < 1.5 + 8.0, elapsed      # the bound, the poll, the start-up


def test_a_sweep_on_a_crashing_plant_records_every_trial_as_failed(faulty_plants, tmp_path):
    from cosim.core.trial_spec import TrialSpec
    from cosim.study.sweep import TaskError, run_sweep

    spec = TrialSpec(protocol_overrides={"training_targets": 2, "training_presentation_s": 10,
                                         "center_out_repetitions": 1},
                     plant=faulty_plants["crash"], port_map=ROOT / "models/portmaps/arm6.toml",
                     calibrate=False, figures=False, progress=False)
    started = time.monotonic()
    with pytest.raises(TaskError) as failed:
        run_sweep(["static"], [1, 2, 3, 4], tmp_path / "sweep", spec=spec, workers=2)
    assert time.monotonic() - started < 120
    message = str(failed.value)
    assert message.startswith("4 of 4 trials failed")
    assert message.count("crashed (SIGSEGV, segmentation fault) in fmi2DoStep at t = 2.000 s") == 4, message
