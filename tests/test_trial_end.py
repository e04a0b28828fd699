"""The end of a trial: the figures drawn in a forked child (InChildProcess) while the parent
packs the run files and writes the summary; errors of the child surface as they would in-process."""
from __future__ import annotations

import dataclasses
import json
import os
import signal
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


def raise_unpicklable():
    raise Unpicklable("no pickle", 1)


@pytest.fixture
def other_thread():
    """A second thread alive while the test runs: InChildProcess must not fork then."""
    stop = threading.Event()
    thread = threading.Thread(target=stop.wait)
    thread.start()
    yield
    stop.set()
    thread.join()


def call(function, *args):
    """``function(*args)`` through an InChildProcess."""
    child = InChildProcess(function)
    child.submit(*args)
    return child.result()


PREPARED = []


def prepared():
    return list(PREPARED)


def test_the_child_returns_its_value_from_another_process():
    assert threading.active_count() == 1
    assert call(os.getpid) != os.getpid()
    assert call(sorted, [3, 1, 2]) == [1, 2, 3]


def test_prepare_runs_in_the_child_before_the_call_and_its_errors_are_left_to_the_call():
    child = InChildProcess(prepared, prepare=lambda: PREPARED.append("imported"))
    child.submit()
    assert child.result() == ["imported"] and PREPARED == []
    child = InChildProcess(prepared, prepare=lambda: raise_(ImportError("no matplotlib")))
    child.submit()
    assert child.result() == []


def test_an_error_of_the_child_is_raised_with_its_type_and_message():
    error = ResultsFolderError("cannot draw the figures:\n  the folder is full")
    with pytest.raises(ResultsFolderError) as raised:
        call(raise_, error)
    assert _one_line(raised.value) == _one_line(error)
    assert any("raised in a child process" in note for note in raised.value.__notes__)
    with pytest.raises(RuntimeError, match="Unpicklable: no pickle"):
        call(raise_unpicklable)


def test_a_child_that_dies_is_an_error():
    with pytest.raises(RuntimeError, match="exit code 3"):
        call(os._exit, 3)


def test_cancel_stops_the_child_waiting_or_working():
    for submitted in (False, True):
        child = InChildProcess(time.sleep)
        if submitted:
            child.submit(60)
        started = time.monotonic()
        child.cancel()
        assert time.monotonic() - started < 10 and child._child.exitcode is not None
        child.cancel()      # idempotent


def test_ctrl_c_is_left_to_the_parent():
    """The terminal's SIGINT reaches the whole process group: the parent's KeyboardInterrupt
    cancels the child, which itself ignores it (no second traceback)."""
    child = InChildProcess(os.getpid)
    time.sleep(0.5)
    os.kill(child._child.pid, signal.SIGINT)
    time.sleep(0.2)
    assert child._child.is_alive()
    child.submit()
    assert child.result() == child._child.pid


def test_a_child_whose_parent_ends_without_a_call_exits():
    child = InChildProcess(os.getpid)
    child._conn.close()     # what the end of the parent does
    child._child.join(10)
    assert child._child.exitcode == 0


def test_with_other_threads_the_work_is_done_in_process_by_result(other_thread, tmp_path):
    marker = tmp_path / "called"
    child = InChildProcess(marker.write_text)
    child.submit(str(os.getpid()))
    time.sleep(0.2)
    assert not marker.exists()          # not started: done in order, at result()
    child.result()
    assert marker.read_text() == str(os.getpid())


@pytest.fixture(scope="module")
def short_protocol():
    return dataclasses.replace(load_protocol(), training_targets=2, training_presentation_s=10.0,
                               center_out_repetitions=1)


def failing_figures(run, out_dir):
    raise PermissionError(13, "Permission denied", f"{out_dir}/fig2_training.png, pid {os.getpid()}")


@pytest.mark.parametrize("forked", [True, False])
def test_a_figure_error_leaves_the_run_packed_and_summarised_and_is_raised(
        forked, short_protocol, tmp_path, monkeypatch, request):
    """As without a child: the files are packed, summary.json is written, no figure is, the
    checkpoint stays (the run is not complete) and the figures' error is raised."""
    if not forked:
        request.getfixturevalue("other_thread")
    monkeypatch.setattr(cosim.views.figures, "make_figures", failing_figures)
    out = tmp_path / "run"
    with pytest.raises(PermissionError) as raised:
        run_trial("spinal", 1, out, protocol=short_protocol, progress=False)
    path, pid = raised.value.filename.rsplit(", pid ", 1)
    assert path == f"{out}/fig2_training.png" and (int(pid) != os.getpid()) == forked
    assert _one_line(raised.value) == f"{raised.value.filename}: Permission denied"   # the CLI's line
    assert sorted(p.name for p in out.iterdir()) == [CHECKPOINT_FILE, "run.h5", "summary.json"]
    with h5py.File(out / "run.h5", "r") as f:
        assert {f[name].compression for name in RUN_DATASETS} == {"gzip"} and f.attrs["closed"]
    assert "figures" not in json.loads((out / "summary.json").read_text())
