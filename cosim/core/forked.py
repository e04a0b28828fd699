"""Work handed to a forked child process: ``cosim run`` draws its figures in one, forked when
the trial starts, so that matplotlib is imported and Fig. 2 drawn on the other core while the
simulation goes on; that child draws Figs. 3 and 4 side by side in children of its own
(``cosim.views.figures.make_figures(parallel=True)``).
"""
from __future__ import annotations

import contextlib
import multiprocessing
import multiprocessing.util
import os
import pickle
import signal
import threading
import traceback


class InChildProcess:
    """``function`` called in a forked child process: forked at once (it runs ``prepare()``
    then waits), called with the arguments of each :meth:`submit` (pickled) as they come, and
    the list of its return values taken by :meth:`result`, which raises the first exception
    instead (the same type and message, so a user error is the same one-line error; the child's
    traceback is a note; later calls are not made). Where fork is unsafe or unavailable (other
    threads, whose held locks the child would inherit, e.g. a Dask worker; a daemonic process;
    no fork on the platform), :meth:`result` makes the calls itself, so the work is done in the
    same order as without a child.

    ``nice``: the child's niceness increment (``os.nice``). ``cosim run``'s figure child runs
    at 10: where it competes for a core with the simulation's helper threads (the writer's,
    the noise's), the scheduler runs them first rather than moving them onto the simulation's
    core (a full trial's loop: 2.75 s instead of 3.1 s, 3 interleaved pairs).

    The child is not a daemon, so it may fork children of its own. It never outlives its work:
    :meth:`result` and :meth:`cancel` join it, and where neither is called (a caller that drops
    the object, or exits) the parent's end of the pipe is closed when the object is collected
    or the process exits, which ends a child still waiting for a call.
    """

    def __init__(self, function, *, prepare=None, nice: int = 0):
        self._function = function
        self._calls = []
        self._child = None
        if ("fork" in multiprocessing.get_all_start_methods() and threading.active_count() == 1
                and not multiprocessing.current_process().daemon):
            context = multiprocessing.get_context("fork")
            self._conn, child_conn = context.Pipe()
            self._child = context.Process(target=_serve_calls, daemon=False,
                                          args=(child_conn, self._conn, function, prepare, nice))
            self._child.start()
            child_conn.close()
            # before multiprocessing's exit joins the child (exitpriority >= 0 runs first)
            multiprocessing.util.Finalize(self, self._conn.close, exitpriority=10)

    def submit(self, *args) -> None:
        if self._child is None:
            self._calls.append(args)
            return
        try:
            self._conn.send_bytes(pickle.dumps(args))
        except OSError:
            pass        # the child is gone: result() says so

    def result(self) -> list:
        if self._child is None:
            return [self._function(*args) for args in self._calls]
        try:
            with contextlib.suppress(OSError):
                self._conn.send_bytes(_NO_MORE_CALLS)
            payload = self._conn.recv_bytes()
        except (EOFError, ConnectionResetError):
            self._child.join()
            raise RuntimeError(f"the child process of {_name(self._function)} ended with "
                               f"exit code {self._child.exitcode} before returning") from None
        finally:
            self._conn.close()
        self._child.join()
        returned, value = pickle.loads(payload)
        if returned:
            return value
        raise value

    def cancel(self) -> None:
        """Stop the child (an error in this process ended the work); idempotent."""
        if self._child is not None:
            self._child.terminate()
            self._child.join()
            self._conn.close()


def _name(function) -> str:
    """A callable's name for messages (that of the function a ``functools.partial`` wraps)."""
    function = getattr(function, "func", function)
    return getattr(function, "__qualname__", repr(function))


_NO_MORE_CALLS = b"end"      # not a pickle


def _serve_calls(conn, parent_conn, function, prepare, nice=0) -> None:
    """In the child of ``InChildProcess``: ``os.nice(nice)``, ``prepare()``, then a call of ``function`` with each
    set of arguments received until ``_NO_MORE_CALLS``, answered with ``(True, [values])`` or
    ``(False, exception)`` of the first that failed, pickled (an exception that does not pickle
    goes as a RuntimeError of its text)."""
    parent_conn.close()     # so that the parent's end closing (it ended) reads here as EOF
    # a process this one forks (make_figures(parallel=True)) does not hold this end open: the
    # parent sees this child's end as soon as it ends, not when the last of those does
    multiprocessing.util.register_after_fork(conn, type(conn).close)
    signal.signal(signal.SIGINT, signal.SIG_IGN)    # Ctrl-C is the parent's: it cancels this
    # and SIGTERM ends it (cancel), whatever handler the parent had (cosim.core.stopping's)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if nice:
        with contextlib.suppress(OSError):
            os.nice(nice)
    if prepare is not None:
        with contextlib.suppress(Exception):
            prepare()       # an error here recurs in the call, which reports it
    values, outcome = [], None
    while True:
        try:
            message = conn.recv_bytes()
        except EOFError:
            return          # the parent ended without asking for the results
        if message == _NO_MORE_CALLS:
            break
        if outcome is not None:
            continue        # a call failed: the later ones are not made
        try:
            values.append(function(*pickle.loads(message)))
        except BaseException as error:
            error.add_note(f"raised in a child process:\n{traceback.format_exc()}")
            outcome = (False, error)
    outcome = outcome or (True, values)
    try:
        payload = pickle.dumps(outcome)
        pickle.loads(payload)
    except Exception:
        value = outcome[1]
        payload = pickle.dumps((False, RuntimeError(f"{type(value).__name__}: {value}")))
    with contextlib.suppress(OSError):      # the parent is gone (killed): nobody to tell
        conn.send_bytes(payload)
    conn.close()
