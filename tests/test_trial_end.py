"""The end of a trial: the figures drawn in a forked child (InChildProcess) while the parent
packs the run files and writes the summary; errors of the child surface as they would in-process.

The checks of the forked path run each in a fresh interpreter: pytest's own process may hold
other threads (Dask's offload thread, once tests/test_sweep.py has run), and InChildProcess then
rightly does not fork.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import h5py
import pytest

import cosim.views.figures
from cosim.cli import _one_line
from cosim.core.checkpoint import CHECKPOINT_FILE, ResultsFolderError
from cosim.core.forked import InChildProcess
from cosim.core.record import RUN_DATASETS
from cosim.core.trial_spec import TrialSpec
from cosim.trial import run_trial

HERE = Path(__file__).resolve().parent


class Unpicklable(Exception):
    def __init__(self, message, extra):     # unpickling calls __init__(message) only
        super().__init__(message)
        self.extra = extra


def raise_(error):
    raise error


def raise_or_write(error, path):
    if error is not None:
        raise error
    if path != "first":
        Path(path).write_text("called")


def raise_unpicklable():
    raise Unpicklable("no pickle", 1)


def call(function, *args):
    """``function(*args)`` through an InChildProcess."""
    child = InChildProcess(function)
    assert child._child is not None, "did not fork"
    child.submit(*args)
    (value,) = child.result()
    return value


PREPARED = []


def prepared():
    return list(PREPARED)


def short_spec() -> TrialSpec:
    return TrialSpec(protocol_overrides={"training_targets": 2, "training_presentation_s": 10.0,
                                         "center_out_repetitions": 1}, progress=False)


def failing_figures(run, out_dir, names=None, **options):
    raise PermissionError(13, "Permission denied", f"{out_dir}/fig2_training.png, pid {os.getpid()}")


def check_a_figure_error(out: Path, *, forked: bool) -> None:
    """As without a child: the files are packed, summary.json is written, no figure is, the
    checkpoint stays (the run is not complete) and the figures' error is raised."""
    with pytest.raises(PermissionError) as raised:    # in this process: its pid is the trial's
        run_trial(short_spec(), out, supervise=False)
    path, pid = raised.value.filename.rsplit(", pid ", 1)
    assert path == f"{out}/fig2_training.png" and (int(pid) != os.getpid()) == forked
    assert _one_line(raised.value) == f"{raised.value.filename}: Permission denied"   # the CLI's line
    assert sorted(p.name for p in out.iterdir()) == [CHECKPOINT_FILE, "run.h5", "summary.json"]
    with h5py.File(out / "run.h5", "r") as f:
        assert {f[name].compression for name in RUN_DATASETS} == {"gzip"} and f.attrs["closed"]
    assert "figures" not in json.loads((out / "summary.json").read_text())


# --- the forked path, each check in a fresh interpreter (test_forked below) -------------------

def check_the_child_returns_its_value_from_another_process(tmp: Path) -> None:
    assert call(os.getpid) != os.getpid()
    assert call(sorted, [3, 1, 2]) == [1, 2, 3]


def check_prepare_runs_in_the_child_before_the_call_and_its_errors_are_left_to_it(tmp: Path):
    child = InChildProcess(prepared, prepare=lambda: PREPARED.append("imported"))
    child.submit()
    assert child.result() == [["imported"]] and PREPARED == []
    child = InChildProcess(prepared, prepare=lambda: raise_(ImportError("no matplotlib")))
    child.submit()
    assert child.result() == [[]]


def check_each_submit_is_a_call_in_order_and_the_first_error_ends_them(tmp: Path) -> None:
    child = InChildProcess(sorted)
    for values in ([3, 1], [2, 0], []):
        child.submit(values)
    assert child.result() == [[1, 3], [0, 2], []]
    marker = tmp / "called"
    child = InChildProcess(raise_or_write)
    for args in ((None, "first"), (ValueError("second fails"), ""), (None, str(marker))):
        child.submit(*args)
    with pytest.raises(ValueError, match="second fails"):
        child.result()
    assert not marker.exists()      # the call after the failed one was not made


def check_the_child_runs_at_the_niceness_asked(tmp: Path) -> None:
    child = InChildProcess(os.nice, nice=7)
    child.submit(0)
    assert child.result() == [os.nice(0) + 7]
    assert call(os.nice, 0) == os.nice(0)


def check_an_error_of_the_child_is_raised_with_its_type_and_message(tmp: Path) -> None:
    error = ResultsFolderError("cannot draw the figures:\n  the folder is full")
    with pytest.raises(ResultsFolderError) as raised:
        call(raise_, error)
    assert _one_line(raised.value) == _one_line(error)
    assert any("raised in a child process" in note for note in raised.value.__notes__)
    with pytest.raises(RuntimeError, match="Unpicklable: no pickle"):
        call(raise_unpicklable)


def check_a_child_that_dies_is_an_error(tmp: Path) -> None:
    with pytest.raises(RuntimeError, match="exit code 3"):
        call(os._exit, 3)


def check_cancel_stops_the_child_waiting_or_working(tmp: Path) -> None:
    for submitted in (False, True):
        child = InChildProcess(time.sleep)
        if submitted:
            child.submit(60)
        started = time.monotonic()
        child.cancel()
        assert time.monotonic() - started < 10 and child._child.exitcode is not None
        child.cancel()      # idempotent


def check_ctrl_c_is_left_to_the_parent(tmp: Path) -> None:
    """The terminal's SIGINT reaches the whole process group: the parent's KeyboardInterrupt
    cancels the child, which itself ignores it (no second traceback)."""
    child = InChildProcess(os.getpid)
    time.sleep(0.5)
    os.kill(child._child.pid, signal.SIGINT)
    time.sleep(0.2)
    assert child._child.is_alive()
    child.submit()
    assert child.result() == [child._child.pid]


def check_a_child_whose_parent_ends_without_a_call_exits(tmp: Path) -> None:
    child = InChildProcess(os.getpid)
    child._conn.close()     # what the end of the parent does
    child._child.join(10)
    assert child._child.exitcode == 0


def check_a_figure_error_in_the_child(tmp: Path) -> None:
    cosim.views.figures.make_figures = failing_figures      # a fresh interpreter of its own
    check_a_figure_error(tmp / "run", forked=True)


def _logged_write_figure(log: Path):
    """cosim.views.figures._write_figure, appending "<figure> <pid>" to ``log`` first."""
    write = cosim.views.figures._write_figure

    def logged(run, out_dir, filename):
        with open(log, "a") as f:
            f.write(f"{filename} {os.getpid()}\n")
        return write(run, out_dir, filename)
    return logged


def check_figures_drawn_side_by_side_equal_those_drawn_in_turn(tmp: Path) -> None:
    """make_figures(parallel=True): the first figure here, each other one in a forked process
    of its own; the same files, pixel for pixel, in the same order."""
    import matplotlib.image
    from test_figures import synthetic_run

    run = synthetic_run(tmp / "run.h5")
    in_turn = cosim.views.figures.make_figures(run, tmp / "in_turn")
    log = tmp / "drawn_by"
    cosim.views.figures._write_figure = _logged_write_figure(log)
    side_by_side = cosim.views.figures.make_figures(run, tmp / "side_by_side", parallel=True)
    assert [p.name for p in side_by_side] == [p.name for p in in_turn] == list(cosim.views.figures.FIGURES)
    for a, b in zip(in_turn, side_by_side):
        assert (matplotlib.image.imread(a) == matplotlib.image.imread(b)).all(), a.name
    drawers = dict(line.split() for line in log.read_text().splitlines())
    assert drawers[in_turn[0].name] == str(os.getpid()) and len(set(drawers.values())) == len(in_turn)
    assert not [p for p in (tmp / "side_by_side").iterdir() if p.suffix != ".png"]


def check_an_error_of_a_figure_drawn_beside_is_raised(tmp: Path) -> None:
    """A figure that fails in its own process: its error is raised here with its type; one
    skipped there is left out with its warning, as in turn."""
    from test_figures import synthetic_run

    run = synthetic_run(tmp / "run.h5")
    figures = cosim.views.figures.FIGURES
    drawn = dict(figures)
    figures["fig4_reach_profiles.png"] = lambda run: raise_(PermissionError(13, "Permission denied", "fig4"))
    with pytest.raises(PermissionError, match="Permission denied"):
        cosim.views.figures.make_figures(run, tmp / "failed", parallel=True)
    figures["fig4_reach_profiles.png"] = lambda run: raise_(cosim.views.figures.FigureSkipped("no reaches"))
    written = cosim.views.figures.make_figures(run, tmp / "skipped", parallel=True)
    assert [p.name for p in written] == ["fig2_training.png", "fig3_center_out.png"]
    figures.update(drawn)


def _fork_a_sleeper_then_die():
    sleeper = InChildProcess(time.sleep)
    sleeper.submit(6)
    os._exit(3)


def check_a_child_that_dies_is_seen_at_once_though_its_own_children_live_on(tmp: Path) -> None:
    """A process the child forks (as make_figures(parallel=True) does) does not hold the
    child's end of the pipe open: its death is seen at once, not when that process ends."""
    started = time.monotonic()
    with pytest.raises(RuntimeError, match="exit code 3"):
        call(_fork_a_sleeper_then_die)
    assert time.monotonic() - started < 4       # the sleeper lives 6 s


def check_a_child_left_without_result_or_cancel_does_not_hold_up_the_exit(tmp: Path) -> None:
    """The child is not a daemon (it may fork children of its own); a parent that exits
    without result() or cancel() still exits at once, and the child with it."""
    script = (f"import os, sys; sys.path.insert(0, {str(HERE.parent)!r}); "
              f"from cosim.core.forked import InChildProcess; "
              f"child = InChildProcess(os.getpid); print(child._child.pid, flush=True)")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    pid = int(done.stdout)
    deadline = time.monotonic() + 10
    while Path(f"/proc/{pid}").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not Path(f"/proc/{pid}").exists()


@pytest.mark.parametrize("check", sorted(name for name in dir(sys.modules[__name__])
                                         if name.startswith("check_") and name != "check_a_figure_error"))
def test_forked(check, tmp_path):
    script = (f"import sys, threading; sys.path.insert(0, {str(HERE)!r}); import test_trial_end; "
              f"assert threading.active_count() == 1; "
              f"test_trial_end.{check}(test_trial_end.Path({str(tmp_path)!r}))")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    assert done.returncode == 0, done.stderr[-3000:]


# --- with other threads: no fork, the work done by result() ----------------------------------

@pytest.fixture
def other_thread():
    """A second thread alive while the test runs: InChildProcess must not fork then."""
    stop = threading.Event()
    thread = threading.Thread(target=stop.wait)
    thread.start()
    yield
    stop.set()
    thread.join()


def test_with_other_threads_the_work_is_done_in_process_by_result(other_thread, tmp_path):
    marker = tmp_path / "called"
    child = InChildProcess(marker.write_text)
    child.submit(str(os.getpid()))
    time.sleep(0.2)
    assert not marker.exists()          # not started: done in order, at result()
    child.result()
    assert marker.read_text() == str(os.getpid())


def test_a_figure_error_in_process(other_thread, tmp_path, monkeypatch):
    monkeypatch.setattr(cosim.views.figures, "make_figures", failing_figures)
    check_a_figure_error(tmp_path / "run", forked=False)
