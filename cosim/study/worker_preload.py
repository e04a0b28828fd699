"""Imported by the forkserver the local cluster's workers are forked from (``cosim.study.sweep.
start_worker_forkserver``), once, before any worker exists: Dask's worker, the modules a trial
runs, and numba's compiler initialised (its first dispatch, 0.3 s), so that every worker forked
from it starts its first task with all of that done. Importing it anywhere else is harmless.

Nothing here may stop the server: it forks every worker, and an exception while it starts would
fail them all with "Nanny failed to start". A module that does not import, or a compiled function
that does not load, is left to the task that needs it, which reports it with its own error.
"""
import contextlib

with contextlib.suppress(Exception):
    import distributed  # noqa: F401  (the worker process's own modules)

    from brain import kernel, network  # noqa: F401  (the network a trial builds)

    from .. import trial  # noqa: F401  (a trial: brain, plant, loop, run file, summary)
    from ..core import calibration, metrics, record, simulation  # noqa: F401
    from . import sweep  # noqa: F401  (the tasks' functions)

    kernel.exp(0.0)   # the first call of a compiled function sets up numba's CPU target
