"""Checkpoints of a running trial and the rules that keep results folders apart.

A checkpoint (``checkpoint.npz`` beside ``run.h5``) holds everything needed to continue a trial
exactly where it stood at a flush: the brain's complete state (``Network.get_state``: arrays,
delay buffers, filters, weights, the noise generator and its pre-drawn batch), the plant FMU's
serialised state (``fmi2SerializeFMUstate``), the closed loop's held signals, the protocol
position (presentation, blocks done within it, noise flag, plant parameters set by stages), the
results files' row, block and presentation counts, and the run's identity (configuration,
seed, protocol, plant, gain, ...) that a resume must match. It is a plain ``.npz`` (arrays plus
one JSON string, loaded without pickle), written to a temporary file, fsynced and moved into
place with ``os.replace``; the checkpoint it replaces is kept as ``checkpoint.prev.npz`` until the
next one is whole. A kill or a crash of the machine at any moment therefore leaves at least one
whole checkpoint, and a damaged (truncated) newest one is recognised on reading and the previous
one used instead (:func:`read_checkpoint`).

:func:`prepare_results_folder` decides what may happen to a results folder: a folder already
holding a run is refused unless the caller resumes it or overwrites it.
"""
from __future__ import annotations

import json
import os
import shutil
import zipfile
import zlib
from pathlib import Path

import numpy as np

from .folder_lock import LOCK_FILE
from .jsonsafe import json_default

CHECKPOINT_FILE = "checkpoint.npz"
PREVIOUS_CHECKPOINT_FILE = "checkpoint.prev.npz"
CHECKPOINT_FORMAT = "cosim-checkpoint"
CHECKPOINT_VERSION = 1
# Files a run writes; their presence means the folder already holds a run.
RUN_MARKERS = ("run.h5", "summary.json", CHECKPOINT_FILE, PREVIOUS_CHECKPOINT_FILE)


class ResultsFolderError(ValueError):
    """A results folder cannot be used as asked (holds a run, is a file, cannot be resumed)."""


class ResultsWriteError(OSError):
    """Writing a result failed (disk full, quota, I/O error, read-only folder). ``str()`` is the
    one line the CLI prints: the file, the reason, the free space and what was kept (exit
    status 1). Raised by :func:`write_failure`."""

    def __init__(self, line: str, errno_: int | None = None):
        super().__init__(errno_, line)
        self.line = line

    def __str__(self) -> str:
        return self.line

    def __reduce__(self):      # pickled across the trial's supervisor (cosim.core.plant_watch)
        return (type(self), (self.line, self.errno))


def free_bytes(path) -> int | None:
    """Free bytes on the file system holding ``path`` (its nearest existing parent), or None."""
    path = Path(path)
    for candidate in (path, *path.parents):
        if candidate.exists():
            try:
                return shutil.disk_usage(candidate).free
            except OSError:
                return None
    return None


def format_bytes(n: int | None) -> str:
    if n is None:
        return "unknown"
    for unit, size in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.1f} {unit}"
    return f"{n} B"


def write_failure(path, error: BaseException, kept: str = "") -> ResultsWriteError:
    """The :class:`ResultsWriteError` for a failed write of ``path``: its reason (the OS error's
    text, found also inside HDF5's messages), the free space, and ``kept`` (what survives)."""
    text = str(error)
    reason = getattr(error, "strerror", None)
    for known in ("No space left on device", "Disk quota exceeded", "Read-only file system",
                  "Input/output error", "File too large", "Permission denied"):
        if known in text:
            reason = known
            break
    number = getattr(error, "errno", None)
    line = (f"cannot write {path}: {reason or ' '.join(text.split())[:160]} "
            f"(free space there: {format_bytes(free_bytes(Path(path).parent))})")
    if kept:
        line += f"; {kept}"
    return ResultsWriteError(line, number if isinstance(number, int) else None)


def check_folder_path(path, what: str = "--out") -> Path:
    """``path`` as a Path, if it is (or can become) a folder: not a file, not inside a file."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ResultsFolderError(f"{what} {path} is a file, not a folder; choose another {what}")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ResultsFolderError(f"{what} {path} lies inside the file {parent}; "
                                         f"choose another {what}")
            break
    return path


def holds_run(folder: Path) -> list[str]:
    """The run files (run.h5, summary.json, checkpoint, ``<stage>.h5``) already in ``folder``."""
    if not folder.is_dir():
        return []
    return sorted(p.name for p in folder.iterdir()
                  if p.name in RUN_MARKERS or (p.suffix == ".h5" and p.is_file()))


def prepare_results_folder(folder, *, resume: bool, overwrite: bool) -> Path:
    """Check ``folder`` for a new run (``resume`` False) or a resumed one.

    A folder that already holds a run is refused unless ``overwrite`` (its contents are then
    removed) or ``resume``. The folder itself is not created here: a run that fails before it
    writes anything leaves nothing behind.
    """
    if resume and overwrite:
        raise ResultsFolderError("--resume and --overwrite exclude each other")
    folder = check_folder_path(folder)
    existing = holds_run(folder)
    if not existing or resume:
        return folder
    if not overwrite:
        raise ResultsFolderError(
            f"{folder} already holds a run ({', '.join(existing)}); pass --resume to continue it, "
            f"--overwrite to replace it, or choose another --out")
    _refuse_dangerous_overwrite(folder)
    for entry in folder.iterdir():
        if entry.name == LOCK_FILE:      # held by this process (cosim.core.folder_lock)
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        else:
            entry.unlink()
    return folder


def _refuse_dangerous_overwrite(folder: Path) -> None:
    """Emptying the working directory, one of its parents or the home folder is never meant."""
    resolved = folder.resolve()
    cwd = Path.cwd().resolve()
    if resolved == cwd or resolved in cwd.parents or resolved == Path.home().resolve():
        raise ResultsFolderError(f"--overwrite would empty {resolved} (the working directory, a "
                                 "parent of it or the home folder); choose a results folder")


def json_ready(value):
    """``value`` as JSON would give it back (tuples → lists, numpy scalars → numbers), so that
    identities built now compare equal to identities read from a checkpoint."""
    return json.loads(json.dumps(value, default=json_default))


def write_checkpoint(folder: Path, *, identity: dict, position: dict, brain_state: dict,
                     plant_state: bytes, loop_signals: dict, spa_to_m: dict,
                     kept: str = "the previous checkpoint is kept") -> None:
    """Write the checkpoint atomically: a temporary file, fsynced; the current checkpoint
    becomes ``checkpoint.prev.npz``; the new one is renamed into place and the folder fsynced.
    A failed write (disk full) removes the temporary file, leaves the checkpoints as they were
    and raises :class:`ResultsWriteError`."""
    noise, noise_next = brain_state["noise"]
    lr_scale, gain, noise_enabled = brain_state["settings"]
    meta = {
        "format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION,
        "identity": identity, "position": position,
        "brain": {"rng": brain_state["rng"], "noise_next": int(noise_next),
                  "has_noise_batch": noise is not None,
                  "settings": [float(lr_scale), [float(g) for g in gain], bool(noise_enabled)],
                  "config": brain_state["config"], "n_units": int(brain_state["n_units"])},
        "spa_to_m_stages": list(spa_to_m),
    }
    arrays = {
        "meta_json": np.array(json.dumps(meta, default=_plain)),
        "brain_ints": brain_state["ints"], "brain_int_header": brain_state["int_header"],
        "brain_summed": brain_state["summed"], "brain_floats": brain_state["floats"],
        "plant_state": np.frombuffer(plant_state, dtype=np.uint8),
        "loop_alpha": loop_signals["alpha"], "loop_afferents": loop_signals["afferents"],
    }
    if noise is not None:
        arrays["brain_noise"] = noise
    for i, stage in enumerate(spa_to_m):
        arrays[f"spa_to_m_{i}"] = spa_to_m[stage]
    path = folder / CHECKPOINT_FILE
    temporary = folder / (CHECKPOINT_FILE + ".tmp")
    try:
        with open(temporary, "wb") as handle:
            np.savez(handle, **arrays)
            handle.flush()
            os.fsync(handle.fileno())
    except OSError as error:
        temporary.unlink(missing_ok=True)
        raise write_failure(temporary, error, kept) from None
    if path.exists():
        os.replace(path, folder / PREVIOUS_CHECKPOINT_FILE)
    os.replace(temporary, path)
    _fsync_folder(folder)


def _fsync_folder(folder: Path) -> None:
    """Make the renames in ``folder`` durable (a no-op where folders cannot be opened)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_text_atomic(path, text: str) -> None:
    """Write ``text`` to ``path`` through a fsynced temporary file renamed over it, so that
    ``path`` is either the old whole file or the new whole file (summary.json, done files)."""
    path = Path(path)
    temporary = path.with_name(path.name + ".tmp")
    try:
        with open(temporary, "w") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
    except OSError as error:
        temporary.unlink(missing_ok=True)
        raise write_failure(path, error) from None
    os.replace(temporary, path)


def _plain(value):
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} {value!r} is not JSON-serialisable")


class Checkpoint:
    """A checkpoint read back: ``identity``, ``position``, and the states to restore."""

    def __init__(self, path: Path):
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {name: data[name] for name in data.files}
            meta = json.loads(str(arrays.pop("meta_json")))
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
            raise DamagedCheckpointError(f"the checkpoint {path} is damaged ({_short(exc)}); rerun "
                                         "with --overwrite to start again") from None
        if meta.get("format") != CHECKPOINT_FORMAT or meta.get("version") != CHECKPOINT_VERSION:
            raise ResultsFolderError(f"{path} is not a cosim checkpoint of version "
                                     f"{CHECKPOINT_VERSION}; rerun with --overwrite")
        self.path = path
        self.identity: dict = meta["identity"]
        self.position: dict = meta["position"]
        brain = meta["brain"]
        self.brain_state = {
            "ints": arrays["brain_ints"], "int_header": arrays["brain_int_header"],
            "summed": arrays["brain_summed"], "floats": arrays["brain_floats"],
            "rng": brain["rng"],
            "noise": (arrays["brain_noise"] if brain["has_noise_batch"] else None,
                      brain["noise_next"]),
            "settings": (brain["settings"][0], tuple(brain["settings"][1]), brain["settings"][2]),
            "config": brain["config"], "n_units": brain["n_units"],
        }
        self.plant_state: bytes = arrays["plant_state"].tobytes()
        self.loop_alpha: np.ndarray = arrays["loop_alpha"]
        self.loop_afferents: np.ndarray = arrays["loop_afferents"]
        self.spa_to_m = {stage: arrays[f"spa_to_m_{i}"]
                         for i, stage in enumerate(meta["spa_to_m_stages"])}

    def check_identity(self, identity: dict, folder: Path) -> None:
        """One-line error naming what differs between the checkpointed run and this one."""
        differs = sorted(key for key in set(identity) | set(self.identity)
                         if identity.get(key) != self.identity.get(key))
        if differs:
            shown = ", ".join(_difference(key, self.identity.get(key), identity.get(key))
                              for key in differs)
            raise ResultsFolderError(
                f"cannot resume {folder}: the run there differs in {shown}; rerun with the same "
                "arguments, or use --overwrite to replace it")


def _difference(key: str, before, now) -> str:
    """``seed (checkpoint 1, now 2)`` for short values, the bare key for long ones (TOML text)."""
    text = f"{before!r}, now {now!r}"
    return f"{key} (checkpoint {text})" if len(text) <= 60 else key


class DamagedCheckpointError(ResultsFolderError):
    """A checkpoint file that does not read back whole (truncated, overwritten, not a checkpoint)."""


def _short(exc: BaseException) -> str:
    return " ".join(str(exc).split())[:120] or type(exc).__name__


def read_checkpoint(folder: Path, report=None) -> Checkpoint | None:
    """The folder's newest whole checkpoint, or None when it has none.

    A damaged ``checkpoint.npz`` (a crash while it was written, a truncated copy) falls back to
    ``checkpoint.prev.npz``, saying so through ``report`` (one line); when neither reads back,
    :class:`DamagedCheckpointError` names the newest."""
    newest, previous = folder / CHECKPOINT_FILE, folder / PREVIOUS_CHECKPOINT_FILE
    if not newest.is_file():
        return Checkpoint(previous) if previous.is_file() else None
    try:
        return Checkpoint(newest)
    except DamagedCheckpointError as damaged:
        if not previous.is_file():
            raise
        try:
            checkpoint = Checkpoint(previous)
        except DamagedCheckpointError:
            raise damaged from None
        if report is not None:
            report(f"cosim: {newest} is damaged; continuing from the previous checkpoint, "
                   f"{previous.name}")
        return checkpoint
