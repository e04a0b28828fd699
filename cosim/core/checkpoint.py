"""Checkpoints of a running trial and the rules that keep results folders apart.

A checkpoint (``checkpoint.npz`` beside ``run.h5``) holds everything needed to continue a trial
exactly where it stood at a flush: the brain's complete state (``Network.get_state``: arrays,
delay buffers, filters, weights, the noise generator and its pre-drawn batch), the plant FMU's
serialised state (``fmi2SerializeFMUstate``), the closed loop's held signals, the protocol
position (presentation, blocks done within it, noise flag, plant parameters set by stages), the
results files' row, block and presentation counts, and the run's identity (configuration,
seed, protocol, plant, gain, ...) that a resume must match. It is a plain ``.npz`` (arrays plus
one JSON string, loaded without pickle), written to a temporary file and moved into place with
``os.replace``, so a kill at any moment leaves either the previous checkpoint or the new one.

:func:`prepare_results_folder` decides what may happen to a results folder: a folder already
holding a run is refused unless the caller resumes it or overwrites it.
"""
from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np

CHECKPOINT_FILE = "checkpoint.npz"
CHECKPOINT_FORMAT = "cosim-checkpoint"
CHECKPOINT_VERSION = 1
# Files a run writes; their presence means the folder already holds a run.
RUN_MARKERS = ("run.h5", "summary.json", CHECKPOINT_FILE)


class ResultsFolderError(ValueError):
    """A results folder cannot be used as asked (holds a run, is a file, cannot be resumed)."""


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
    from .record import _json_default

    return json.loads(json.dumps(value, default=_json_default))


def write_checkpoint(folder: Path, *, identity: dict, position: dict, brain_state: dict,
                     plant_state: bytes, loop_signals: dict, spa_to_m: dict) -> None:
    """Write the checkpoint atomically (temporary file, then ``os.replace``)."""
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
    with open(temporary, "wb") as handle:
        np.savez(handle, **arrays)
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
        except (OSError, ValueError, KeyError) as exc:
            raise ResultsFolderError(f"cannot read the checkpoint {path} ({exc}); rerun with "
                                     "--overwrite to start again") from None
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


def read_checkpoint(folder: Path) -> Checkpoint | None:
    """The folder's checkpoint, or None when it has none."""
    path = folder / CHECKPOINT_FILE
    return Checkpoint(path) if path.is_file() else None
