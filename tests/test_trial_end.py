"""The end of a trial: the figures drawn in a forked child (InChildProcess) while the parent
packs the run files and writes the summary; errors of the child surface as they would in-process."""
from __future__ import annotations

import dataclasses
import json
import os
import threading
import time

import h5py
import pytest

import cosim.views.figures
from cosim.cli import _one_line
from cosim.core.checkpoint import CHECKPOINT_FILE, ResultsFolderError
from cosim.core.experiment import InChildProcess, run_trial
from cosim.core.protocols import load_protocol
from cosim.core.record import RUN_DATASETS


class Unpicklable(Exception):
    def __init__(self, message, extra):     # unpickling calls __init__(message) only
        super().__init__(message)
        self.extra = extra


def raise_(error):
    raise error


@pytest.fixture
def other_thread():
    """A second thread alive while the test runs: InChildProcess must not fork then."""
    stop = threading.Event()
    thread = threading.Thread(target=stop.wait)
    thread.start()
    yield
    stop.set()
    thread.join()


def test_the_child_returns_its_value_from_another_process():
    assert threading.active_count() == 1
    assert InChildProcess(os.getpid).result() != os.getpid()
    assert InChildProcess(sorted, [3, 1, 2]).result() == [1, 2, 3]


def test_an_error_of_the_child_is_raised_with_its_type_and_message():
    error = ResultsFolderError("cannot draw the figures:\n  the folder is full")
    with pytest.raises(ResultsFolderError) as raised:
        InChildProcess(raise_, error).result()
    assert _one_line(raised.value) == _one_line(error)
    assert any("raised in a child process" in note for note in raised.value.__notes__)
    with pytest.raises(RuntimeError, match="Unpicklable: no pickle"):
        InChildProcess(raise_, Unpicklable("no pickle", 1)).result()


def test_a_child_that_dies_is_an_error():
    with pytest.raises(RuntimeError, match="exit code 3"):
        InChildProcess(os._exit, 3).result()


def test_cancel_stops_the_child():
    child = InChildProcess(time.sleep, 60)
    started = time.monotonic()
    child.cancel()
    assert time.monotonic() - started < 10 and child._child.exitcode is not None


def test_with_other_threads_the_work_is_done_in_process_by_result(other_thread, tmp_path):
    marker = tmp_path / "called"
    child = InChildProcess(marker.write_text, str(os.getpid()))
    time.sleep(0.2)
    assert not marker.exists()          # not started: done in order, at result()
    child.result()
    assert marker.read_text() == str(os.getpid())


@pytest.fixture(scope="module")
def short_protocol():
    return dataclasses.replace(load_protocol(), training_targets=2, training_presentation_s=10.0,
                               center_out_repetitions=1)


@pytest.mark.parametrize("forked", [True, False])
def test_a_figure_error_leaves_the_run_packed_and_summarised_and_is_raised(
        forked, short_protocol, tmp_path, monkeypatch, request):
    """As without a child: the files are packed, summary.json is written, no figure is, the
    checkpoint stays (the run is not complete) and the figures' error is raised."""
    if not forked:
        request.getfixturevalue("other_thread")
    error = PermissionError(13, "Permission denied", str(tmp_path / "run" / "fig2_training.png"))
    monkeypatch.setattr(cosim.views.figures, "make_figures", lambda run, out: raise_(error))
    with pytest.raises(PermissionError) as raised:
        run_trial("spinal", 1, tmp_path / "run", protocol=short_protocol, progress=False)
    assert _one_line(raised.value) == _one_line(error)
    out = tmp_path / "run"
    assert sorted(p.name for p in out.iterdir()) == [CHECKPOINT_FILE, "run.h5", "summary.json"]
    with h5py.File(out / "run.h5", "r") as f:
        assert {f[name].compression for name in RUN_DATASETS} == {"gzip"} and f.attrs["closed"]
    assert "figures" not in json.loads((out / "summary.json").read_text())
