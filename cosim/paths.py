"""Where the project's data lives: the models folder (configurations, protocols, port maps) and
the folder of the built FMUs. The one place that resolves them, for brain/, plant_fmu/ and cosim/.

Standard library only and imports nothing of cosim, so brain/ (no FMI code) and plant_fmu/ (no
brain) import it without pulling in the master.

* Models folder (:func:`models_dir`): ``$COSIM_MODELS_DIR`` if set; else, in an installed wheel,
  the data shipped inside the package (``cosim/models/``); else the checkout's ``models/``.
* FMU folder (:func:`fmu_dir`): ``$COSIM_FMU_DIR`` if set; else the models folder when it is
  ``$COSIM_MODELS_DIR`` or a checkout's ``models/`` and writable (a git checkout: ``models/arm6.fmu``
  and the others, as always); else the user cache, ``$COSIM_CACHE_DIR/fmu``, else
  ``$XDG_CACHE_HOME/cosim/fmu``, else ``~/.cache/cosim/fmu`` (never inside site-packages).

Environment variables are read when a module first asks (the module constants of brain.config,
plant_fmu.build, cosim.core.portmap and cosim.core.protocols are fixed at import).
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
REPO_ROOT = PACKAGE_DIR.parent
#: Where a wheel puts the checkout's ``models/`` data (pyproject.toml / setup.py: ``cosim.models``).
INSTALLED_MODELS_DIR = PACKAGE_DIR / "models"
CHECKOUT_MODELS_DIR = REPO_ROOT / "models"


def in_checkout() -> bool:
    """True when the packages run from a source tree (editable install or PYTHONPATH), not a wheel."""
    return (not INSTALLED_MODELS_DIR.is_dir() and (REPO_ROOT / "pyproject.toml").is_file()
            and (CHECKOUT_MODELS_DIR / "configs").is_dir())


def cache_dir() -> Path:
    """The user cache: ``$COSIM_CACHE_DIR``, else ``$XDG_CACHE_HOME/cosim``, else ``~/.cache/cosim``."""
    root = os.environ.get("COSIM_CACHE_DIR")
    if root:
        return Path(root)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "cosim"


def use_numba_cache() -> None:
    """Let numba cache compiled functions across processes in the user cache
    (``cache_dir() / "numba"``), not in the source tree or site-packages; an explicit
    ``NUMBA_CACHE_DIR`` wins. Call before a module's first ``@njit(cache=True)``. Set in the
    environment (numba re-reads it) and in numba's config, which it read when first imported."""
    os.environ.setdefault("NUMBA_CACHE_DIR", str(cache_dir() / "numba"))
    from numba.core import config  # only when asked: this module stays standard library only

    config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]


def models_dir() -> Path:
    """The folder with ``configs/``, ``protocols/`` and ``portmaps/``."""
    given = os.environ.get("COSIM_MODELS_DIR")
    if given:
        return Path(given)
    if INSTALLED_MODELS_DIR.is_dir():
        return INSTALLED_MODELS_DIR
    return CHECKOUT_MODELS_DIR


def _writable(folder: Path) -> bool:
    while not folder.exists() and folder.parent != folder:
        folder = folder.parent
    return os.access(folder, os.W_OK)


def fmu_dir() -> Path:
    """Where the project's own FMUs (``arm6.fmu``, ``arm6_alt.fmu``, ``arm26.fmu``) are built."""
    given = os.environ.get("COSIM_FMU_DIR")
    if given:
        return Path(given)
    given = os.environ.get("COSIM_MODELS_DIR")
    if given and _writable(Path(given)):
        return Path(given)
    if not given and in_checkout() and _writable(CHECKOUT_MODELS_DIR):
        return CHECKOUT_MODELS_DIR
    return cache_dir() / "fmu"


def build_dir() -> Path:
    """Scratch folders and the lock of FMU builds: ``plant_fmu/build/`` in a checkout, else
    ``<cache>/build``."""
    checkout_build = REPO_ROOT / "plant_fmu" / "build"
    if in_checkout() and _writable(checkout_build):
        return checkout_build
    return cache_dir() / "build"


MODELS_DIR = models_dir()


def file_sha256(path) -> str:
    """SHA-256 of a file's bytes, read in 1 MiB blocks (cache keys of FMUs: the gain choice, the calibration)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
