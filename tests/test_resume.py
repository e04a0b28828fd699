"""`cosim run` survives a kill: checkpoints, `--resume`, and the results-folder rules."""
from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import h5py
import numpy as np
import pytest

from cosim.core.checkpoint import CHECKPOINT_FILE, ResultsFolderError, prepare_results_folder, read_checkpoint
from cosim.core.folder_lock import FolderLock
from plant_fmu.build import ensure_fmu

ROOT = Path(__file__).resolve().parents[1]
SHORT = ["--train-targets", "2", "--presentation-s", "10", "--center-out-reps", "1"]
N_PRESENTATIONS = 2 + 2 * 8   # training, then a center hold and a reach per target


def cosim(*args, **kwargs) -> subprocess.Popen | subprocess.CompletedProcess:
    command = [sys.executable, "-m", "cosim.cli", *map(str, args), "--no-progress"]
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    if kwargs.pop("background", False):
        return subprocess.Popen(command, cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
    return subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, **kwargs)


@pytest.fixture(scope="module")
def reference(fast_protocol, tmp_path_factory) -> Path:
    """An uninterrupted short run."""
    out = tmp_path_factory.mktemp("reference") / "run"
    done = cosim("run", "--protocol", fast_protocol, *SHORT, "--out", out)
    assert done.returncode == 0, done.stderr
    assert not (out / CHECKPOINT_FILE).exists()  # removed once the run is complete
    return out


def datasets(path: Path) -> dict:
    """Every data set of a run file; variable-length strings (the column-name coordinates) as
    fixed-width arrays, whose bytes are their text rather than pointers."""
    with h5py.File(path, "r") as f:
        return {name: np.array(f[name].asstr()[()], dtype=str) if h5py.check_string_dtype(f[name].dtype)
                else f[name][()] for name in f}


def comparable(summary_path: Path) -> dict:
    """A summary without what may differ between two equal runs: wall times, figure paths."""
    summary = json.loads(summary_path.read_text())
    summary.pop("wall_s")
    summary["figures"] = [Path(p).name for p in summary["figures"]]
    return summary


def one_line_error(done: subprocess.CompletedProcess) -> str:
    assert done.returncode == 2, (done.stdout, done.stderr)
    # a killed run's lock file is taken over, which is said first (cosim.core.folder_lock)
    lines = [line for line in done.stderr.strip().splitlines() if "taking over the lock" not in line]
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    return lines[0]


@pytest.fixture(scope="module")
def killed(fast_protocol, tmp_path_factory) -> tuple[Path, float]:
    """A run SIGKILLed at a random moment of its simulation, after its first checkpoint (a
    copy is kept). A kill that came too late (the simulation was over, only figures were left)
    is tried again with a shorter delay, so the resume always has simulation left to do."""
    moment = random.Random().uniform(0.0, 0.8)
    for _attempt in range(4):
        out = tmp_path_factory.mktemp("killed") / "run"
        process = cosim("run", "--protocol", fast_protocol, *SHORT, "--out", out, background=True)
        deadline = time.monotonic() + 60
        while not (out / CHECKPOINT_FILE).exists():
            assert process.poll() is None, "the run ended before its first checkpoint"
            assert time.monotonic() < deadline
            time.sleep(0.02)
        time.sleep(moment)
        process.send_signal(signal.SIGKILL)
        process.wait()
        # the trial's supervised child outlives the kill until its next exchange boundary
        # (cosim.core.plant_watch: it is sent SIGTERM and stops with a checkpoint); it holds the
        # folder's lock until it is gone
        with FolderLock(out, report=lambda line: None):
            pass
        if read_checkpoint(out).position["presentation"] < N_PRESENTATIONS:
            break
        moment /= 3
    else:
        pytest.fail("could not kill the run during its simulation")
    shutil.copytree(out, out.parent / "copy")
    return out, moment


def test_a_killed_run_resumes_bit_identical_to_an_uninterrupted_one(reference, killed,
                                                                     fast_protocol):
    out, moment = killed
    done = cosim("run", "--protocol", fast_protocol, *SHORT, "--out", out, "--resume")
    assert done.returncode == 0, f"killed {moment:.2f} s after the first checkpoint: {done.stderr}"
    expected, got = datasets(reference / "run.h5"), datasets(out / "run.h5")
    assert sorted(got) == sorted(expected)
    for name, values in expected.items():
        assert got[name].shape == values.shape and got[name].tobytes() == values.tobytes(), \
            f"{name} differs after a kill {moment:.2f} s after the first checkpoint"
    assert comparable(out / "summary.json") == comparable(reference / "summary.json")
    assert not (out / CHECKPOINT_FILE).exists()
    with h5py.File(out / "run.h5", "r") as f:
        assert f.attrs["closed"] and "error" not in f.attrs


def test_resume_with_other_arguments_is_refused(killed, fast_protocol):
    copy = killed[0].parent / "copy"
    for extra, named in ((["--seed", "2"], "seed (checkpoint 1, now 2)"),
                         (["--gain", "1.5"], "gain"),
                         (["--config", "static"], "config")):
        line = one_line_error(cosim("run", "--protocol", fast_protocol, *SHORT, "--out", copy,
                                    "--resume", *extra))
        assert "cannot resume" in line and named in line and "--overwrite" in line, line
    line = one_line_error(cosim("run", *SHORT, "--out", copy, "--resume"))  # another protocol
    assert "differs in protocol" in line, line


def test_a_folder_holding_a_run_is_refused_without_resume_or_overwrite(reference, fast_protocol):
    before = (reference / "run.h5").stat().st_mtime_ns
    line = one_line_error(cosim("run", "--protocol", fast_protocol, *SHORT, "--out", reference))
    assert "already holds a run" in line and "--resume" in line and "--overwrite" in line, line
    assert (reference / "run.h5").stat().st_mtime_ns == before
    line = one_line_error(cosim("run", "--protocol", fast_protocol, *SHORT, "--out", reference,
                                "--resume"))
    assert "is complete" in line, line


def test_overwrite_empties_the_folder_first(tmp_path, fast_protocol):
    out = tmp_path / "run"
    out.mkdir()
    (out / "run.h5").write_bytes(b"an older run")
    (out / "fig3_center_out.png").write_bytes(b"an older figure")
    done = cosim("run", "--protocol", fast_protocol, *SHORT, "--center-out-reps", "0",
                 "--out", out, "--overwrite")
    assert done.returncode == 0, done.stderr
    assert not (out / "fig3_center_out.png").exists()  # no figure of another run stays behind
    assert datasets(out / "run.h5")["t"].size == 2000


def test_overwrite_never_empties_the_working_directory(tmp_path, monkeypatch):
    (tmp_path / "summary.json").write_text("{}")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ResultsFolderError, match="working directory"):
        prepare_results_folder(Path("."), resume=False, overwrite=True)
    assert (tmp_path / "summary.json").exists()


def test_a_plant_that_cannot_serialise_its_state_cannot_be_resumed(tmp_path):
    limited = tmp_path / "limited.fmu"
    with zipfile.ZipFile(ensure_fmu()) as source, zipfile.ZipFile(limited, "w") as target:
        for item in source.infolist():
            data = source.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'canSerializeFMUstate="true"', b'canSerializeFMUstate="false"')
            target.writestr(item, data)
    out = tmp_path / "run"
    out.mkdir()
    (out / "run.h5").write_bytes(b"a run killed mid-way")
    line = one_line_error(cosim("run", *SHORT, "--plant", limited, "--out", out, "--resume"))
    assert "cannot resume this plant" in line and "canSerializeFMUstate" in line, line

