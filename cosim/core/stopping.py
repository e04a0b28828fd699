"""SIGTERM and SIGINT as requests to stop cleanly.

A cluster scheduler, ``timeout`` and ``kill`` send SIGTERM; Ctrl-C sends SIGINT. Inside
:func:`stop_requests`, the first such signal is recorded (``requested()``) instead of killing the
process: a trial checks it at its next exchange boundary (a flush segment, at most 20 simulated
seconds, a few tens of milliseconds of wall time), writes a checkpoint and raises
:class:`StopRequested`, which the CLI reports in one line with the shell's status for that
signal (143 for SIGTERM, 130 for SIGINT). ``mode="raise"`` (the sweep, paper and tune parents,
which wait on their workers) raises :class:`StopRequested` at once instead.

The same signal again within ``REPEAT_WINDOW_S`` is ignored (a terminal's Ctrl-C reaches the
whole process group, and ``timeout`` signals the process and then its group); one after that
stops the process the hard way (KeyboardInterrupt, or the default action of SIGTERM).
Handlers can only be installed in the main thread; elsewhere (a Dask worker's task thread)
:func:`stop_requests` does nothing and the process's own handling applies.
"""
from __future__ import annotations

import contextlib
import signal
import threading
import time

REPEAT_WINDOW_S = 1.0
SIGNAL_NAMES = {signal.SIGTERM: "SIGTERM", signal.SIGINT: "SIGINT"}


class StopRequested(Exception):
    """A SIGTERM or SIGINT asked the run to stop; ``exit_status`` is the shell's (128 + signal).

    ``kept``: what was kept ("checkpoint at t = 412.3 s"), ``resume``: the command that continues
    it, or None; both set by whoever stopped."""

    def __init__(self, signum: int, message: str | None = None):
        self.signum = int(signum)
        self.message = message or f"stopped by {SIGNAL_NAMES.get(self.signum, self.signum)}"
        super().__init__(self.signum, self.message)

    @property
    def exit_status(self) -> int:
        return 128 + self.signum

    def __str__(self) -> str:
        return self.message


_state = {"signum": None, "at": 0.0, "mode": None, "depth": 0}


def requested() -> int | None:
    """The signal that asked to stop, or None."""
    return _state["signum"]


def _handler(signum, frame):
    now = time.monotonic()
    if _state["signum"] is not None:
        if now - _state["at"] < REPEAT_WINDOW_S:
            return                     # the same request reaching us twice
        if signum == signal.SIGINT:    # asked again: stop now
            raise KeyboardInterrupt
        signal.signal(signum, signal.SIG_DFL)
        signal.raise_signal(signum)
        return
    _state["signum"], _state["at"] = signum, now
    if _state["mode"] == "raise":
        raise StopRequested(signum)


@contextlib.contextmanager
def stop_requests(mode: str = "flag"):
    """Within it, SIGTERM and SIGINT request a stop (module docstring). Nested uses share the
    outermost's handlers; ``mode`` "flag" (checked by the trial) or "raise"."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    if _state["depth"]:
        outer_mode, _state["mode"] = _state["mode"], mode
        _state["depth"] += 1
        try:
            yield
        finally:
            _state["depth"] -= 1
            _state["mode"] = outer_mode
        return
    previous = {s: signal.getsignal(s) for s in SIGNAL_NAMES}
    _state.update(signum=None, at=0.0, mode=mode, depth=1)
    for s in SIGNAL_NAMES:
        signal.signal(s, _handler)
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        _state.update(signum=None, mode=None, depth=0)


def reset_after_fork() -> None:
    """In a forked child: no stop requested yet (the parent's record is not the child's)."""
    _state.update(signum=None, at=0.0)
