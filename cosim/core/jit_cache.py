"""Whether numba's on-disk cache already holds a trial's compiled kernels (the brain's
``brain.kernel``, the plant exchange of ``cosim.core.fmi_compiled`` and the master's loop of
``cosim.core.loop``, all ``@njit(cache=True)``), without compiling or loading any of them.

A first trial on a machine (or after an upgrade, or with an empty ``NUMBA_CACHE_DIR``) compiles
them, which takes about :data:`COMPILE_S` seconds; ``cosim run`` says so in one line before its
progress bar, and ``cosim info`` says whether the cache is warm.

How a cold cache is told: numba keeps one index file per cached function
(``<file>.<function>-<line>.py<XY>.nbi`` in its cache folder, ``cosim.paths.use_numba_cache``),
holding the source file's modification time and size and one entry per compiled signature, keyed by
the signature, the machine (``codegen.magic_tuple()``: target triple, CPU name and features) and
hashes of the function's bytecode. A kernel counts as cached when its index is fresh (numba's own
``IndexDataCacheFile._load_index``: it returns nothing for a missing or stale index) and holds an
entry for this machine and this bytecode — exactly what numba checks before it loads one.
"""
from __future__ import annotations

import importlib

#: The modules whose cached kernels a trial compiles.
KERNEL_MODULES = ("brain.kernel", "cosim.core.fmi_compiled", "cosim.core.loop")

COMPILE_S = 35
"""Seconds a first trial spends compiling the kernels into numba's cache: measured on the 2-core
development machine with an empty ``NUMBA_CACHE_DIR`` (``simulation.warm_kernels``: 37.7 s cold,
2.3 s with the cache warm; a short ``cosim run``: 36.2 s against 3.9 s); a faster core takes less."""


def cached_kernels() -> dict[str, object]:
    """Every module-level ``@njit(cache=True)`` dispatcher of :data:`KERNEL_MODULES`, by name, but
    those inlined into their callers (``inline="always"``), which numba never compiles on their own."""
    from numba.core.caching import NullCache
    from numba.core.registry import CPUDispatcher

    found = {}
    for name in KERNEL_MODULES:
        module = importlib.import_module(name)
        for attr, value in vars(module).items():
            if isinstance(value, CPUDispatcher) and value.__module__ == name and \
                    value._cache is not None and not isinstance(value._cache, NullCache) and \
                    value.targetoptions.get("inline", "never") == "never":
                found[f"{name}.{attr}"] = value
    return found


def is_cached(dispatcher) -> bool:
    """Whether numba's cache holds a compiled version of ``dispatcher`` for this machine and its
    current source (see the module docstring)."""
    cache = dispatcher._cache
    index = cache._cache_file._load_index()
    if not index:
        return False
    codegen = dispatcher.targetctx.codegen()
    return any(key[1:] == cache._index_key(key[0], codegen)[1:] for key in index)


def missing_kernels() -> list[str] | None:
    """The kernels a trial would compile now (empty: the cache is warm); None where this numba's
    cache is not laid out as :func:`is_cached` reads it (private numba API, read as numba 0.68 writes it):
    then nobody can tell, and a trial says nothing rather than fail."""
    try:
        return [name for name, dispatcher in cached_kernels().items() if not is_cached(dispatcher)]
    except (AttributeError, TypeError, ImportError):
        return None


def is_warm() -> bool | None:
    """True when a trial loads every kernel from numba's cache instead of compiling it (None:
    unknown, see :func:`missing_kernels`)."""
    missing = missing_kernels()
    return None if missing is None else not missing


def cache_report() -> dict:
    """What ``cosim info`` says of the cache: ``warm`` (None: unknown), the ``folder`` and the
    ``missing`` kernels."""
    from numba.core import config

    from ..paths import use_numba_cache

    use_numba_cache()
    missing = missing_kernels()
    return {"warm": None if missing is None else not missing, "folder": str(config.CACHE_DIR),
            "missing": missing}
