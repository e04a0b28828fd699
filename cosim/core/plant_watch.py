"""A plant FMU that crashes or hangs ends its trial with one line, not the process.

A crash inside the FMU's C code (SIGSEGV, SIGABRT, SIGBUS, SIGFPE) cannot be caught in the
process it happens in, and a call that never returns cannot be interrupted there. So
:func:`supervised` runs a trial in a forked child process and waits for it: the child sends its
result (or its exception) back through a pipe; the parent watches a few numbers the child keeps
in memory shared between the two (:data:`WATCH`: which FMI call the child is in, the plant's
simulated time, an exchange counter that the compiled loop advances at every exchange).

- The child dies by a signal: :class:`PlantCrashed`, naming the FMU, the FMI call it was in and
  the simulated time ("the plant models/x.fmu crashed (SIGSEGV, segmentation fault) in
  fmi2DoStep at t = 2.010 s").
- The child is inside an FMI call whose counter has not moved for the bound (``timeout``:
  ``--plant-timeout``, default :data:`DEFAULT_TIMEOUT_S` or 100x the slowest exchange seen,
  whichever is longer): the child is killed and :class:`PlantHung` names the call and time.
- A SIGTERM or SIGINT to the parent is passed to the child, which stops cleanly
  (``cosim.core.stopping``); its ``StopRequested`` comes back like any exception.

The fork costs about 16 ms for a process of this size, and the child pays page faults where the
parent would have reused its freed memory: 3 % of a full trial, 9 % of a tune-sized one
(``benchmarks/bench_supervision.py``); the watching costs three stores per exchange. So the
project's own plants, built here and memchecked, run in-process (:func:`supervision_enabled`);
every other FMU is watched. ``COSIM_SUPERVISE=1`` watches all, ``0`` none; where ``fork`` is
unavailable nothing is watched.
"""
from __future__ import annotations

import contextlib
import mmap
import os
import pickle
import select
import signal
import sys
import time
import traceback

import numpy as np

from .portmap import PlantError

DEFAULT_TIMEOUT_S = 10.0
# WATCH slots
CALL, T, EXCHANGES = 0, 1, 2
# call codes (WATCH[CALL]); 0: in no FMI call
FMI_CALLS = {1: "fmi2Instantiate", 2: "fmi2SetupExperiment/fmi2EnterInitializationMode",
             3: "fmi2DoStep", 4: "fmi2GetReal", 5: "fmi2SetReal", 6: "fmi2SerializeFMUstate",
             7: "fmi2DeSerializeFMUstate", 8: "fmi2Terminate/fmi2FreeInstance",
             9: "fmi2GetFMUstate/fmi2SetFMUstate", 10: "fmi2Set* (parameters)"}
CALL_CODES = {name: code for code, name in FMI_CALLS.items()}

# The watch of this process: private until a supervised child gets a shared one.
WATCH = np.zeros(4)
_INHERITED = {"timeout": None}     # the bound of the supervision this process runs under


class PlantCrashed(PlantError):
    """The plant FMU's code crashed the trial's process; the message names FMU, call and time."""


class TrialKilled(RuntimeError):
    """The trial's process was killed by a signal that is not a crash (SIGKILL, ...)."""


CRASH_SIGNALS = frozenset({signal.SIGSEGV, signal.SIGBUS, signal.SIGFPE, signal.SIGILL, signal.SIGABRT})


class PlantHung(PlantError):
    """A call into the plant FMU did not return within the bound; the child was killed."""


@contextlib.contextmanager
def in_call(name: str, t: float = float("nan")):
    """Mark the process as inside the FMI call ``name`` at simulated time ``t``."""
    watch = WATCH
    previous = watch[CALL]
    watch[CALL] = CALL_CODES[name]
    if t == t:
        watch[T] = t
    watch[EXCHANGES] += 1
    try:
        yield
    finally:
        watch[CALL] = previous


def supervision_enabled(fmu=None) -> bool:
    """Whether calls on the plant ``fmu`` run supervised: for every FMU but the project's own
    plants (``models/arm6.fmu``, ``arm6_alt.fmu``, ``arm26.fmu``, built here from plant_fmu/ and
    checked by the memcheck and fuzz tests), whose trials skip the fork's cost (16 ms and the
    child's page faults: 3 % of a full trial, 9 % of a tune-sized one; benchmarks/
    bench_supervision.py). ``COSIM_SUPERVISE=1`` supervises those too, ``0`` none."""
    if not hasattr(os, "fork"):
        return False
    setting = os.environ.get("COSIM_SUPERVISE", "auto")
    if setting in ("0", "1"):
        return setting == "1"
    if fmu is None:
        return False        # the default plant, arm6
    from plant_fmu.build import built_variant

    return built_variant(fmu) is None


def supervised(function, *, fmu, timeout: float | None = None, poll_s: float = 0.1):
    """``function()`` in a forked child, its result or exception returned or raised here
    (module docstring); in this process where :func:`supervision_enabled` says no. ``fmu``: the
    plant's path (None: the default plant) for the messages; ``timeout``: the bound on one FMI
    call (s), None for the default."""
    global WATCH
    if not supervision_enabled(fmu):
        return function()
    # a supervised call inside a supervised child (the trial's calibration) keeps the trial's bound
    given = timeout if timeout is not None else _INHERITED["timeout"]
    shared = mmap.mmap(-1, mmap.PAGESIZE)
    watch = np.frombuffer(shared, dtype=np.float64, count=4)
    read_end, write_end = os.pipe()
    sys.stdout.flush()
    sys.stderr.flush()
    previous_watch = WATCH
    WATCH = watch
    parent = os.getpid()
    child = {"pid": None, "pending": []}
    forwarded = _forward_signals(child)     # before the fork: no signal falls between
    pid = os.fork()
    if pid == 0:     # the child: run, send back, leave without the parent's exit handlers
        os.close(read_end)
        forwarded()
        _INHERITED["timeout"] = given
        _child(function, write_end, parent)
    child["pid"] = pid
    for signum in child["pending"]:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signum)
    WATCH = previous_watch
    os.close(write_end)
    try:
        data, status, hung = _wait(pid, read_end, watch, given, poll_s)
    finally:
        forwarded()
        os.close(read_end)
    fmu = str(fmu) if fmu is not None else "models/arm6.fmu"
    call = FMI_CALLS.get(int(watch[CALL]), "")
    where = f"in {call} " if call else ""
    t = float(watch[T])
    if hung is not None:
        raise PlantHung(f"the plant {fmu} did not return from {call or 'an FMI call'} within "
                        f"{hung:g} s at t = {t:.3f} s and was stopped (bound: "
                        "--plant-timeout)")
    if data:
        try:
            kind, value, child_traceback = pickle.loads(data)
        except Exception:   # noqa: BLE001 - a result that does not unpickle is a bug to show
            raise RuntimeError("the trial's process sent back a result that does not unpickle") from None
        if kind == "ok":
            return value
        if child_traceback and not isinstance(value, (PlantError, ValueError, OSError, KeyboardInterrupt)):
            value.add_note("in the trial's process:\n" + child_traceback)
        raise value
    if os.WIFSIGNALED(status):
        signum = os.WTERMSIG(status)
        name = signal.Signals(signum).name if signum in signal.Signals._value2member_map_ else str(signum)
        described = signal.strsignal(signum) or name
        if signum not in CRASH_SIGNALS:     # killed from outside (the OOM killer, kill -9)
            raise TrialKilled(f"the trial's process was killed ({name}) at t = {t:.3f} s, by another "
                              "process or for lack of memory; its last checkpoint is kept (--resume)")
        raise PlantCrashed(f"the plant {fmu} crashed ({name}, {described.lower()}) {where}"
                           f"at t = {t:.3f} s" if call else
                           f"the trial's process died ({name}, {described.lower()}) at t = {t:.3f} s"
                           " outside the plant's calls")
    raise RuntimeError(f"the trial's process ended (exit status {os.WEXITSTATUS(status)}) "
                       "without a result")


def _child(function, write_end: int, parent: int) -> None:
    from . import stopping

    stopping.reset_after_fork()
    _end_with_parent(parent)
    code = 0
    try:
        try:
            payload = ("ok", function(), "")
        except BaseException as exc:   # noqa: BLE001 - everything goes back to the parent
            payload = ("error", _picklable(exc), traceback.format_exc())
        try:
            data = pickle.dumps(payload)
        except Exception as exc:   # noqa: BLE001
            data = pickle.dumps(("error", RuntimeError(f"the trial's result does not pickle: {exc}"), ""))
        with open(write_end, "wb", closefd=True) as pipe:
            pipe.write(data)
        sys.stdout.flush()
        sys.stderr.flush()
    except BaseException:   # noqa: BLE001 - never return into the parent's code
        code = 1
    finally:
        os._exit(code)


def _end_with_parent(parent: int) -> None:
    """Have the kernel send this child SIGTERM when its parent dies (Linux), so that a worker
    killed by its scheduler does not leave its trial running: the trial stops with a checkpoint."""
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM))   # PR_SET_PDEATHSIG
    if os.getppid() != parent:      # it died before that took effect
        os.kill(os.getpid(), signal.SIGTERM)


def _picklable(exc: BaseException) -> BaseException:
    """``exc`` if it survives pickling with its message, else an exception of its nearest
    project or builtin base class holding the same one-line message."""
    try:
        back = pickle.loads(pickle.dumps(exc))
        if str(back) == str(exc):
            return exc
    except Exception:   # noqa: BLE001
        pass
    one_line = getattr(exc, "one_line", None)
    text = one_line() if callable(one_line) else str(exc)
    for base in (PlantError, ValueError, OSError, RuntimeError):
        if isinstance(exc, base):
            return base(text)
    return RuntimeError(f"{type(exc).__name__}: {text}")


def _forward_signals(child: dict):
    """Pass SIGTERM and SIGINT on to the child (``child["pid"]``; kept in ``child["pending"]``
    until it is known) while it runs; returns the undo."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    previous = {}

    def forward(signum, frame):
        if child["pid"] is None:
            child["pending"].append(signum)
            return
        with contextlib.suppress(ProcessLookupError):
            os.kill(child["pid"], signum)

    for s in (signal.SIGTERM, signal.SIGINT):
        previous[s] = signal.signal(s, forward)

    def undo():
        for s, handler in previous.items():
            signal.signal(s, handler)
    return undo


def _wait(pid: int, read_end: int, watch, given: float | None, poll_s: float):
    """Read the child's pipe to its end while watching for a hung call; reap the child.
    Returns (data, wait status, the bound that was exceeded or None). The bound: ``given``, else
    the longer of DEFAULT_TIMEOUT_S and 100x the mean wall time of an exchange so far."""
    chunks = []
    last = (watch[CALL], watch[EXCHANGES])
    since = started = time.monotonic()
    while True:
        ready, _, _ = select.select([read_end], [], [], poll_s)
        if ready:
            chunk = os.read(read_end, 1 << 16)
            if not chunk:
                break
            chunks.append(chunk)
            continue
        now = time.monotonic()
        state = (watch[CALL], watch[EXCHANGES])
        if state != last:
            last, since = state, now
        elif state[0]:
            bound = (float(given) if given is not None else
                     max(DEFAULT_TIMEOUT_S, 100 * (since - started) / max(state[1], 1.0)))
            if now - since > bound:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
                return b"", 0, bound
    _, status = os.waitpid(pid, 0)
    return b"".join(chunks), status, None
