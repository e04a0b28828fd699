"""One trial's simulation: the protocol's presentations through the closed loop into the results
files, with checkpoints, resume, the summary and ``summary.json``.

:func:`simulate_trial` runs a :class:`~cosim.core.trial_spec.TrialSpec` in its results folder:
training, then center-out, in one continuous simulation, optionally followed by the PD-drift and
mass-change stages (``cosim.core.protocols.STAGES``). ``run.h5`` holds training and center-out;
each later stage is recorded in a file of its own, ``<stage>.h5`` (same layout, time running on),
so every results file holds center-out phases of one kind only and
``cosim.core.metrics.summarize`` applies to each.

What a trial makes beside its files and its summary (figures, analyses, clips) is not the core's
business: the caller hands in :class:`TrialOutputs`, whose hooks the simulation calls at fixed
points (``cosim.trial.run_trial`` hands in the figures and analyses of ``cosim.views`` and
``cosim.study``). ``cosim.linear.gain``'s calibration trials hand in none.

The steps, in order (each a function or method below):

1. :func:`simulate_trial`: the folder locked (one writer per folder), the trial supervised where
   its plant is not one of the project's own (``cosim.core.plant_watch``);
2. :func:`_set_up`: the configuration, the protocol and the port map of the spec;
3. :class:`_Simulation`: the plant, the brain, the schedule and the S_P targets, the metadata and
   the resume identity; a checkpoint restored with ``resume``;
4. :meth:`_Simulation.run`: each results file, each stage, each presentation
   (:func:`_present`), flushed and checkpointed as the wall-time clock allows;
5. :func:`_finish`: the files packed, the summary written, the outputs' own work, the results
   files removed unless kept, the checkpoint removed last (the run is complete).
"""
from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path

import numpy as np

from brain import load_config

from . import plant_watch, stopping
from .checkpoint import (
    CHECKPOINT_FILE,
    PREVIOUS_CHECKPOINT_FILE,
    ResultsFolderError,
    ResultsWriteError,
    check_folder_path,
    holds_run,
    json_ready,
    prepare_results_folder,
    read_checkpoint,
    write_checkpoint,
    write_text_atomic,
)
from .folder_lock import FolderLock
from .loop import ClosedLoop
from .plant import Plant
from .portmap import config_port_map, port_map_toml
from .protocols import DEFAULT_STAGES, build_schedule
from .trial_setup import (
    START_POSE,
    default_out_dir,
    loop_config,
    package_versions,
    spa_to_m_matrix,
    spec_port_map,
    target_patterns,
    trial_network,
)
from .trial_spec import TrialSpec


def _stderr_line(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def stage_file(stage: str) -> str:
    """Results file of a stage: ``run.h5`` for training and center-out, else ``<stage>.h5``."""
    return "run.h5" if stage in DEFAULT_STAGES else f"{stage}.h5"


def gain_identity(gain_record: dict) -> dict:
    """What of a run's gain record a resume must match: the multiplier, the mode and the
    choice's cache key (``cosim.linear.gain``) — not whether the choice was read from the cache this
    time, nor how long it took."""
    return {"multiplier": gain_record["multiplier"], "mode": gain_record["mode"],
            "key": gain_record.get("key")}


def kept_columns(unit_names, extra: dict) -> dict:
    """The columns a results file's writer keeps in memory (``RunWriter`` ``keep``): those the
    summary reads (``cosim.core.metrics.SUMMARY_COLUMNS``) and the ``extra`` ones its outputs draw
    (:meth:`TrialOutputs.columns`; None: the whole data set)."""
    from .metrics import SUMMARY_COLUMNS

    keep = {name: list(columns) for name, columns in SUMMARY_COLUMNS.items()}
    for name, columns in extra.items():
        keep[name] = None if columns is None else list(dict.fromkeys([*keep.get(name, []), *columns]))
    return keep


# --- what a trial makes beside its files ----------------------------------------------------------

@dataclass
class FinishedTrial:
    """A trial whose simulation is over and whose summary is written: what
    :meth:`TrialOutputs.finish` may use (the per-trial analyses read all of it)."""
    spec: TrialSpec
    out_dir: Path
    protocol: object
    fmu_path: Path
    port_map: object                 # the PortMap the plant ran through
    plant_parameters: dict
    link_lengths: tuple
    spa_to_m: dict                   # stage -> the realised S_PA -> M weights at its end
    summary: dict


class TrialOutputs:
    """What a trial makes beside its results files and its summary (figures, analyses, clips).

    :func:`simulate_trial` calls these hooks at fixed points of the trial; this base class makes
    nothing (a calibration trial of ``--gain auto``). ``cosim.trial.TrialFigures`` is the one the
    command line and the API use.
    """

    def columns(self, unit_names) -> dict:
        """Columns of run.h5 to keep in memory besides the summary's (``RunWriter`` ``keep``)."""
        return {}

    def before_fork(self) -> None:
        """Import what the trial will import, before a supervised child is forked."""

    def start(self, out_dir: Path) -> None:
        """The results folder is ready and the simulation about to start."""

    def stage_ended(self, stage: str, writer, out_dir: Path) -> None:
        """A stage of run.h5 is simulated (``writer``: its RunWriter, still open)."""

    def simulated(self, run, out_dir: Path) -> None:
        """The simulation is over: ``run`` holds run.h5's kept (or read-back) columns; the files are
        packed next."""

    def finish(self, trial: FinishedTrial) -> dict | None:
        """The summary is written; return what to add to it ({} when only its wall time is to be
        brought up to date), or None when nothing was done."""
        return None

    def cancel(self) -> None:
        """The trial failed: stop any work still going on."""


# --- the trial ------------------------------------------------------------------------------------

def simulate_trial(spec: TrialSpec, out_dir=None, *, outputs: TrialOutputs | None = None,
                   resume: bool = False, overwrite: bool = False, helper_threads: bool = True,
                   supervise: bool = True) -> dict:
    """Run the trial ``spec`` into ``out_dir`` (default ``results/<config>_seed<seed>``); return
    its summary (also written to ``summary.json``, with ``"spec"``: ``spec.to_dict()``).

    The default stages are training + center-out (``cosim run``). Later stages (``drift``,
    ``light``, ``heavy``) continue the same simulation and are recorded in ``<stage>.h5``; their
    summaries (``cosim.core.metrics.summarize`` of each file's rows) are under
    ``summary["stages"]``. The summary takes the columns it reads from memory (kept by each
    ``RunWriter`` as it writes), not from the files, except for the files of a resumed run.
    Exploration noise follows each presentation's ``noise`` flag and the mass change sets the
    plant's parameters when its stage begins. ``outputs``: what else the trial makes
    (:class:`TrialOutputs`).

    A folder that already holds a run is refused (``cosim.core.checkpoint.ResultsFolderError``)
    unless ``overwrite`` (it is emptied first) or ``resume``: the run then continues from its last
    checkpoint (``checkpoint.npz``, written at a flush when the plant can serialise its state)
    and ends bit-identical to an uninterrupted run; the spec must be that of the checkpointed run.
    The checkpoint is removed once the summary and the outputs are written.

    ``helper_threads``: the results file written (``RunWriter(background=...)``) and the next
    noise batch drawn (``Network(noise_ahead=...)``) in threads beside the simulation, for a
    process with a core to spare (``cosim run``: 0.35 s of a 2.7 s trial); the study runners,
    one single-threaded worker per core, turn them off: where every core is busy they gain
    nothing (a 4-seed sweep on 2 workers: 8.7 s without, 9.0 s with them, means of 3
    interleaved runs) and only add GIL hand-overs.

    Never losing a result (docs/results.md): the folder is locked for this process
    (``cosim.core.folder_lock``; a second writer is refused at once); SIGTERM and SIGINT stop the
    trial at its next exchange boundary with a checkpoint (``cosim.core.stopping.StopRequested``);
    a failed write (disk full) raises ``ResultsWriteError`` saying which checkpoint is kept.
    ``supervise``: the trial runs in a forked child watched by this process
    (``cosim.core.plant_watch``), so that a plant FMU that crashes, or whose call does not return
    within ``spec.plant_timeout`` seconds (default: 10 s or 100x its slowest call), ends the trial
    with ``PlantCrashed`` / ``PlantHung`` naming the FMU, the call and the simulated time.
    """
    if not isinstance(spec, TrialSpec):
        raise TypeError(f"simulate_trial takes a TrialSpec, got {type(spec).__name__}")
    out_dir = check_folder_path(Path(out_dir) if out_dir is not None else default_out_dir(spec.config, spec.seed))
    if resume and overwrite:
        raise ResultsFolderError("--resume and --overwrite exclude each other")
    outputs = outputs or TrialOutputs()
    # the folders the lock creates (out_dir and any missing parents): removed again if the run
    # fails before it writes anything
    created = [p for p in (out_dir, *out_dir.parents) if not p.exists()]
    body = partial(_trial_in_folder, spec, out_dir, outputs, resume=resume, overwrite=overwrite,
                   helper_threads=helper_threads)
    try:
        with FolderLock(out_dir):
            if spec.progress:
                _say_if_compiling()
            try:
                if supervise and plant_watch.supervision_enabled(spec.plant):
                    warm_kernels()
                    _import_before_fork(outputs)
                    return plant_watch.supervised(body, fmu=spec.plant, timeout=spec.plant_timeout)
                return body()
            except plant_watch.PlantError:
                # a child that died leaves its temporary files: the packed copy, a checkpoint's
                # .tmp (run.h5 stays, its "closed" attribute false: incomplete)
                for leftover in (*out_dir.glob("*.packing"), *out_dir.glob("*.tmp")):
                    leftover.unlink(missing_ok=True)
                raise
    finally:
        for folder in created:      # innermost first; a run that wrote nothing leaves no folder
            if not folder.is_dir() or any(folder.iterdir()):
                break
            folder.rmdir()


def _say_if_compiling() -> None:
    """One line on stderr where numba's cache lacks the kernels this trial needs
    (``cosim.core.jit_cache``): the first trial compiles them before its progress bar moves."""
    from . import jit_cache

    if jit_cache.is_warm() is False:
        _stderr_line(f"compiling the network kernels (first run only, about {jit_cache.COMPILE_S} s)")


_WARMED: list[bool] = []


def warm_kernels() -> None:
    """Load the compiled loop and the brain's kernels into this process (once): a trial's
    supervised child inherits them, where it would otherwise load them from numba's cache itself,
    every trial (~1-3 s each in a sweep worker or a notebook calling ``cosim.run`` repeatedly).
    Two exchanges of configuration 1 on the reference plant, which is never the user's possibly
    faulty one; a failure here is left to the trial, which reports it."""
    if _WARMED:
        return
    _WARMED.append(True)
    try:
        net = trial_network(loop_config(load_config("spinal")), 1, noise_ahead=False)
        try:
            with Plant(None, None, start_pose=START_POSE) as plant:
                ClosedLoop(plant, net).run(2)
        finally:
            net.close()
    except Exception:   # noqa: BLE001 - the trial meets the same problem and names it
        pass


def _import_before_fork(outputs: TrialOutputs) -> None:
    """Import here, before the supervised child is forked, every module the trial imports later:
    where this process has other threads (a Dask worker's event loop), one of them may be
    importing a module at the moment of the fork, and the child, which inherits that module's
    import lock held by a thread it does not have, would wait on it forever (seen: a sweep worker's
    trial stuck importing ``cosim.analysis``). Modules already imported need no lock. A process
    without other threads (``cosim run``) has no such risk and keeps its imports where they are
    (matplotlib in the figures' child, beside the simulation)."""
    import threading

    if threading.active_count() == 1:
        return
    import h5py  # noqa: F401

    from . import calibration, metrics, record  # noqa: F401
    outputs.before_fork()


@dataclass(frozen=True)
class _Setup:
    """What a spec stands for in this process: the loop's configuration, the protocol, the port map
    the plant runs through and the configuration's plant parameters."""
    cfg: object
    protocol: object
    port_map: object
    plant_parameters: dict = field(default_factory=dict)


def _set_up(spec: TrialSpec) -> _Setup:
    """Step 2: the configuration (``loop_config``), the protocol (``spec.load_protocol``), the
    configuration's own plant parameters (e.g. configuration 4's muscle gains) and the port map
    (``spec_port_map``, then the configuration's ``[motor] alpha_scale``)."""
    cfg = loop_config(load_config(spec.config))
    plant_parameters = dict(cfg.values.get("plant", {}))
    protocol = spec.load_protocol()
    if not spec.keep_run_files:      # packing a full trial's run.h5 costs ~0.9 s; the results are the same
        protocol = replace(protocol, compression="none")
    port_map = spec_port_map(spec, protocol, plant_parameters, report=_stderr_line if spec.progress else None)
    return _Setup(cfg, protocol, config_port_map(cfg, port_map, spec.plant), plant_parameters)


def _trial_in_folder(spec: TrialSpec, out_dir: Path, outputs: TrialOutputs, *, resume: bool,
                     overwrite: bool, helper_threads: bool) -> dict:
    """:func:`simulate_trial`'s work, in the folder it holds the lock of (in the supervised child)."""
    with stopping.stop_requests("flag"):
        wall_start = time.perf_counter()
        setup = _set_up(spec)
        out_dir = prepare_results_folder(out_dir, resume=resume, overwrite=overwrite)
        outputs.start(out_dir)
        try:
            simulation = _Simulation(spec, setup, out_dir, helper_threads=helper_threads,
                                     wall_start=wall_start)
            try:
                checkpoint = simulation.checkpoint_to_resume() if resume else None
                runs = simulation.run(checkpoint, outputs)
            finally:
                simulation.close()
            return _finish(simulation, runs, outputs)
        except BaseException:
            outputs.cancel()
            raise


class _Simulation:
    """Step 3 and 4: a trial's plant, brain, loop and schedule, its metadata and resume identity,
    where it stands (``position``: which file, presentation and block) and its checkpoints."""

    def __init__(self, spec: TrialSpec, setup: _Setup, out_dir: Path, *, helper_threads: bool,
                 wall_start: float):
        self.spec, self.setup, self.out_dir = spec, setup, out_dir
        self.protocol = setup.protocol
        self.helper_threads, self.wall_start = helper_threads, wall_start
        self.plant = Plant(spec.plant, setup.port_map, start_pose=START_POSE, parameters=setup.plant_parameters)
        self.net = None
        try:
            self._build()
        except BaseException:
            self.close()
            raise

    def _build(self) -> None:
        spec, cfg, plant, protocol = self.spec, self.setup.cfg, self.plant, self.protocol
        self.fmu_path = plant.fmu_path
        self.link_lengths = plant.require_link_lengths()
        self.net = net = trial_network(cfg, spec.seed, ablate=frozenset(spec.ablate), gain=spec.gain,
                                       noise_ahead=self.helper_threads)
        self.gain_record = {"multiplier": spec.gain, "mode": "fixed", **(spec.gain_choice or {})}
        rng = np.random.default_rng([spec.seed, 0x7A46E7])  # protocol stream, independent of the brain's
        self.schedule = build_schedule(protocol, rng, link_lengths=self.link_lengths, stages=spec.stages)
        self.patterns = target_patterns(net, self.schedule, plant, self.setup.plant_parameters)
        self.files = list(dict.fromkeys(stage_file(stage) for stage in spec.stages))
        self.meta = {
            "config": cfg.name,
            "config_toml": cfg.source_text,
            "seed": spec.seed,
            "ablate": list(spec.ablate),
            "protocol_toml": protocol.source,
            "protocol": {k: v for k, v in protocol.__dict__.items() if k != "source"},
            "fmu": str(self.fmu_path),
            "port_map": plant.port_map.source,
            "port_map_toml": port_map_toml(plant.port_map),
            "link_lengths": plant.link_lengths,
            "plant_parameters": plant.parameters,
            "versions": package_versions(),
            "geometry": plant.geometry(),
            "block_dt": net.block_dt,
            "gain": self.gain_record,
        }
        if spec.stages != DEFAULT_STAGES:
            self.meta["stages"] = list(spec.stages)
        self.meta["spec"] = spec.to_dict()
        self.identity = json_ready({
            "config": cfg.name, "config_toml": cfg.source_text, "seed": spec.seed,
            "ablate": list(spec.ablate), "protocol": self.meta["protocol"],
            "plant": str(Path(self.fmu_path).resolve()), "plant_guid": plant.model_description.guid,
            "port_map": str(plant.port_map.source), "plant_parameters": plant.parameters,
            "gain": gain_identity(self.gain_record), "stages": list(spec.stages)})
        self.loop = ClosedLoop(plant, net)
        self.position = {"file_index": 0, "presentation": 0, "blocks_done": 0, "t_start": 0.0,
                         "noise_on": True,   # a new network's noise is on (the "noise" ablation is
                         "stage_plant_parameters": {}, "wall_s": 0.0}   # kept by set_noise)
        self.spa_to_m: dict[str, np.ndarray] = {}   # the realised S_PA -> M weights at each stage's end
        self.can_checkpoint = plant.capabilities.can_serialize_state
        self.wall_before = 0.0          # wall time of the runs this one continues
        self.saved_t = None             # the simulated time of the last checkpoint
        self.kept: dict[str, object] = {}    # file -> its Run of the kept columns (RunWriter.kept_run)
        self.closed = []                # the writers of the files, closed and still to pack

    def close(self) -> None:
        self.plant.close()
        if self.net is not None:
            self.net.close()     # its noise thread: none outlives the trial

    # --- resume and checkpoints ---------------------------------------------------------------
    def checkpoint_to_resume(self):
        """The checkpoint ``--resume`` continues from (restored into the brain, the plant and the
        loop), or None to start afresh (see :func:`_checkpoint_to_resume`)."""
        checkpoint = _checkpoint_to_resume(self.out_dir, self.plant, self.identity, self.files)
        if checkpoint is not None:
            self.position = position = dict(checkpoint.position)
            self.net.set_state(checkpoint.brain_state)
            self.plant.deserialize_state(checkpoint.plant_state)
            if position["stage_plant_parameters"]:
                self.plant.set_parameters(**position["stage_plant_parameters"])
            self.loop.restore(checkpoint.loop_alpha, checkpoint.loop_afferents, position["loop_blocks"])
            self.spa_to_m.update(checkpoint.spa_to_m)
            self.wall_before = position["wall_s"]
            self.saved_t = self.loop.t
        return checkpoint

    def wall_s(self) -> float:
        return self.wall_before + time.perf_counter() - self.wall_start

    def save_checkpoint(self, file_index: int, presentation: int, blocks_done: int, t_start: float,
                        *, writer) -> None:
        """Checkpoint after a flush: ``blocks_done`` of presentation ``presentation`` are
        simulated (-1: all of them, so a resume starts with the next presentation)."""
        if not self.can_checkpoint:
            return
        if blocks_done < 0:
            presentation, blocks_done = presentation + 1, 0
        counts = writer.counts() if writer is not None else None
        self.position.update(file_index=file_index, presentation=presentation, blocks_done=blocks_done,
                             t_start=t_start, loop_blocks=self.loop.blocks, writer=counts,
                             wall_s=self.wall_s())
        write_checkpoint(self.out_dir, identity=self.identity, position=self.position,
                         brain_state=self.net.get_state(), plant_state=self.plant.serialize_state(),
                         loop_signals=self.loop.signals(), spa_to_m=self.spa_to_m)
        self.saved_t = self.loop.t

    def kept_line(self) -> str:
        """What a stopped or failed run keeps, and how to continue it."""
        if not self.can_checkpoint:
            return (f"no checkpoint ({self.plant.fmu_path} cannot serialise its state): run it "
                    "again with --overwrite")
        if self.saved_t is None:
            return "no checkpoint yet (--resume starts it again from t = 0)"
        return f"checkpoint at t = {self.saved_t:.1f} s kept"

    # --- the simulation -------------------------------------------------------------------------
    def run(self, checkpoint, outputs: TrialOutputs) -> dict:
        """Step 4: every results file from where the run stands; returns each file's Run (kept
        columns, or the file read back lazily where this process did not write it whole)."""
        from .record import load_run

        net, protocol = self.net, self.protocol
        n_total = sum(round(p.duration_s / net.block_dt) for p in self.schedule)
        self.flush_blocks = max(1, round(protocol.flush_every_s / net.block_dt))
        self.labels = progress_labels(self.schedule)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        bar = _progress_bar(n_total, net.block_dt, enabled=self.spec.progress, done=self.loop.blocks)
        self.clock = FlushClock(protocol.checkpoint_every_wall_s)
        try:
            resume_file = self.position["file_index"]
            for file_index, file in enumerate(self.files):
                if file_index >= resume_file:
                    self._simulate_file(file_index, file, checkpoint if file_index == resume_file else None,
                                        outputs, bar)
            # the simulation is over: a resume from here only redoes summary and outputs
            self.save_checkpoint(len(self.files), len(self.schedule), 0, self.loop.t, writer=None)
        except ResultsWriteError as error:
            raise ResultsWriteError(f"{error.line}; {self.kept_line()}"
                                    + ("; free space and rerun with --resume" if self.can_checkpoint
                                       else ""), error.errno) from None
        finally:
            if bar is not None:
                bar.close()
        return {file: self.kept[file] if self.kept.get(file) is not None else load_run(self.out_dir / file)
                for file in self.files}

    def _writer(self, file: str, checkpoint, outputs: TrialOutputs):
        """The RunWriter of ``file``: reopened at the checkpoint's counts, or a new file."""
        from .record import RunFileError, RunWriter

        if checkpoint is not None:
            try:
                return RunWriter.reopen(self.out_dir / file, **self.position["writer"],
                                        background=self.helper_threads)
            except RunFileError as error:   # e.g. killed in the middle of an HDF5 write
                raise ResultsFolderError(f"cannot resume {self.out_dir}: {error}; use "
                                         "--overwrite to run it again") from None
        net = self.net
        stages = [stage for stage in self.spec.stages if stage_file(stage) == file]
        meta = self.meta if file == "run.h5" else {**self.meta, "stage": stages[0]}
        keep = kept_columns(net.unit_names, outputs.columns(net.unit_names) if file == "run.h5" else {})
        return RunWriter(self.out_dir / file, meta=meta, unit_names=list(net.unit_names),
                         weight_names=[f"{pre}->{post}" for pre, post, *_ in net.plastic_synapses],
                         plant_signal_names=list(self.plant.RECORDED_OUTPUT_NAMES),
                         sample_every=self.protocol.sample_every, block_dt=net.block_dt,
                         weights_every=max(1, round(self.protocol.weights_every_s / net.block_dt)),
                         keep=keep, background=self.helper_threads, **_compression(self.protocol))

    def _simulate_file(self, file_index: int, file: str, checkpoint, outputs: TrialOutputs, bar) -> None:
        """The stages of one results file, presentation by presentation, from the checkpoint's."""
        position, net, plant = self.position, self.net, self.plant
        first = position["presentation"] if checkpoint is not None else 0
        resume_blocks = position["blocks_done"] if checkpoint is not None else 0
        resume_t_start = position["t_start"]
        writer = self._writer(file, checkpoint, outputs)
        with writer:
            self.loop.writer = writer
            for stage in (s for s in self.spec.stages if stage_file(s) == file):
                for number, pres in enumerate(self.schedule):
                    if pres.stage != stage or number < first:
                        continue
                    resumed = number == first and resume_blocks > 0
                    if not resumed:
                        if pres.noise != position["noise_on"]:
                            net.set_noise(pres.noise)
                            position["noise_on"] = pres.noise
                        if pres.plant_parameters:
                            plant.set_parameters(**dict(pres.plant_parameters))
                            position["stage_plant_parameters"].update(pres.plant_parameters)
                    _present(self.loop, writer, pres, self.patterns[pres.target_xy], self.flush_blocks,
                             bar, self.labels[number], blocks_done=resume_blocks if resumed else 0,
                             t_start=resume_t_start if resumed else self.loop.t,
                             on_flush=partial(self.save_checkpoint, file_index, number, writer=writer),
                             clock=self.clock, kept_line=self.kept_line)
                if stage not in self.spa_to_m:     # restored ones were taken at their stage's end
                    self.spa_to_m[stage] = spa_to_m_matrix(net)
                if file == "run.h5":
                    outputs.stage_ended(stage, writer, self.out_dir)
            writer.close(pack=False)    # packed after the simulation, beside the outputs' work
        self.loop.writer = None
        self.kept[file] = writer.kept_run()      # None for a reopened (resumed) file
        self.closed.append(writer)


def _finish(simulation: _Simulation, runs: dict, outputs: TrialOutputs) -> dict:
    """Step 5: pack, summarise, write summary.json, the outputs' work, then remove the results
    files unless kept and, last, the checkpoint (the run is complete)."""
    from .calibration import calibration_table
    from .metrics import summarize

    spec, out_dir, plant = simulation.spec, simulation.out_dir, simulation.plant
    run = runs["run.h5"]
    extra = {stage: runs[stage_file(stage)] for stage in spec.stages if stage_file(stage) != "run.h5"}
    outputs.simulated(run, out_dir)         # e.g. the figures, drawn while this process packs
    for writer in simulation.closed:
        writer.pack()
    summary = summarize(run)
    summary.update(config=simulation.setup.cfg.name, seed=spec.seed, ablate=list(spec.ablate),
                   gain=simulation.gain_record, plant=str(simulation.fmu_path),
                   port_map=str(plant.port_map.source), plant_parameters=simulation.meta["plant_parameters"],
                   calibration=calibration_table(plant.port_map), wall_s=simulation.wall_s(),
                   versions=simulation.meta["versions"])
    if extra:
        summary["stages"] = {stage: summarize(stage_run) for stage, stage_run in extra.items()}
        summary["simulated_s"] += sum(s["simulated_s"] for s in summary["stages"].values())
    summary["spec"] = simulation.meta["spec"]
    write_text_atomic(out_dir / "summary.json", json.dumps(summary, indent=2))
    added = outputs.finish(FinishedTrial(
        spec=spec, out_dir=out_dir, protocol=simulation.protocol, fmu_path=simulation.fmu_path,
        port_map=plant.port_map, plant_parameters=simulation.setup.plant_parameters,
        link_lengths=simulation.link_lengths, spa_to_m=simulation.spa_to_m,
        summary=summary))
    if added is not None:
        summary.update(added)
        summary["wall_s"] = simulation.wall_s()
        summary["spec"] = summary.pop("spec")       # last, as in a summary without outputs
        write_text_atomic(out_dir / "summary.json", json.dumps(summary, indent=2))
    if not spec.keep_run_files:
        for file in simulation.files:
            (out_dir / file).unlink(missing_ok=True)
    (out_dir / CHECKPOINT_FILE).unlink(missing_ok=True)    # last: the run is complete
    (out_dir / PREVIOUS_CHECKPOINT_FILE).unlink(missing_ok=True)
    return summary


# --- resume and presentations ---------------------------------------------------------------------------------

def _checkpoint_to_resume(out_dir: Path, plant, identity: dict, files: list[str]):
    """The checkpoint ``--resume`` continues from, or None to start afresh; one-line errors for
    a complete run, a plant that cannot serialise its state and a run with other arguments.

    A damaged newest checkpoint falls back to the previous one (``read_checkpoint``). A results
    file the checkpoint continues that is damaged (truncated, unreadable, fewer rows than the
    checkpoint counts) cannot be continued: its rows are lost, so the run starts again from
    t = 0, which gives the same result (everything derives from the seed); the damaged file is
    kept beside as ``<file>.damaged`` and this is said in one line."""
    checkpoint = read_checkpoint(out_dir, report=_stderr_line)
    if checkpoint is not None:
        damaged = _damaged_results(out_dir, checkpoint, files)
        if damaged:
            name, reason = damaged
            _stderr_line(f"cosim: {out_dir / name} is damaged ({reason}); its rows cannot be "
                         "recovered, so the run starts again from t = 0 (same arguments, same "
                         f"result); the damaged file is kept as {name}.damaged")
            for entry in holds_run(out_dir):
                path = out_dir / entry
                if entry == name:
                    path.replace(out_dir / f"{name}.damaged")
                else:
                    path.unlink()
            return None
    existing = holds_run(out_dir)
    if checkpoint is None and "summary.json" in existing:
        raise ResultsFolderError(f"the run in {out_dir} is complete (summary.json, no checkpoint); "
                                 "nothing to resume - use --overwrite to run it again")
    if existing and not plant.capabilities.can_serialize_state:
        raise ResultsFolderError(f"cannot resume this plant: {plant.fmu_path} cannot serialise "
                                 "its state (canSerializeFMUstate=false), so its runs write no "
                                 "checkpoints; use --overwrite to run again from the start")
    if checkpoint is None:
        # killed before its first checkpoint: nothing was saved, starting again gives the same run
        for name in existing:
            (out_dir / name).unlink()
        return None
    checkpoint.check_identity(identity, out_dir)
    return checkpoint


def _damaged_results(out_dir: Path, checkpoint, files: list[str]) -> tuple[str, str] | None:
    """(file, reason) for the first results file a resume from ``checkpoint`` needs that does not
    read back as it must: the files before the checkpoint's whole, its own with at least the
    counts it continues from. None when all are sound."""
    import h5py

    position = checkpoint.position
    file_index = min(int(position.get("file_index", 0)), len(files))
    needed = files[:file_index + 1] if file_index < len(files) else files
    for index, name in enumerate(needed):
        path = out_dir / name
        counts = position.get("writer") if index == file_index else None
        try:
            with h5py.File(path, "r") as f:
                have = {"rows": int(f.attrs["rows_flushed"]), "blocks": int(f.attrs["blocks_flushed"]),
                        "presentations": int(f.attrs["presentations_flushed"]),
                        "weight_rows": int(f.attrs["weight_rows_flushed"])}
                for dataset in ("t", "activities", "plant", "weights"):
                    rows = have["weight_rows" if dataset == "weights" else "rows"]
                    if f[dataset].shape[0] < rows:
                        return name, f"{dataset} holds {f[dataset].shape[0]} of its {rows} rows"
                    if rows:      # the last flushed row reads back (a truncated file does not)
                        f[dataset][rows - 1]
        except FileNotFoundError:
            return name, "missing"
        except (OSError, KeyError, ValueError, RuntimeError) as error:
            return name, " ".join(str(error).split())[:100]
        if counts is not None and any(have[key] < int(value) for key, value in counts.items()):
            return name, f"it holds fewer rows than the checkpoint's {counts}"
    return None


def progress_labels(schedule) -> list[str]:
    """The progress bar's label of each presentation, counted within its phase:
    ``training 4/16``, ``center-out 12/48`` (a hold at the center counts with the reach after
    it), and ``drift center-out 3/40`` etc. for later stages."""
    labels = []
    totals = {}
    for pres in schedule:
        key = (pres.stage, pres.phase == "train")
        totals[key] = totals.get(key, 0) + (pres.phase in ("train", "target"))
    seen: dict = {}
    for pres in schedule:
        key = (pres.stage, pres.phase == "train")
        total = totals[key]
        if pres.phase in ("train", "target"):
            seen[key] = seen.get(key, 0) + 1
            count = seen[key]
        else:
            count = min(seen.get(key, 0) + 1, max(total, 1))
        name = "training" if pres.phase == "train" else "center-out"
        prefix = "" if pres.stage in DEFAULT_STAGES else f"{pres.stage} "
        labels.append(f"{prefix}{name} {count}/{total}")
    return labels


class FlushClock:
    """Whether a flush (and its checkpoint) is due: not before ``min_wall_s`` seconds of wall time
    since the last one (``[record] checkpoint_every_wall_s``). A flush and checkpoint cost ~3 ms
    (0.6 s of a 4 s trial at every 20 simulated s and presentation); where the results land does
    not depend on when they were flushed, and a resume from any checkpoint is bit-identical."""

    def __init__(self, min_wall_s: float):
        self.min_wall_s = float(min_wall_s)
        self.last = time.perf_counter()

    def due(self) -> bool:
        return time.perf_counter() - self.last >= self.min_wall_s

    def mark(self) -> None:
        self.last = time.perf_counter()


def _present(loop, writer, pres, sp, flush_blocks: int, bar, label: str, *, blocks_done: int,
             t_start: float, on_flush, clock: FlushClock, kept_line=None) -> None:
    """Hold one presentation's S_P target for its duration; every ``flush_blocks`` and at its
    end, flush and checkpoint when the ``clock`` says it is due. A SIGTERM or SIGINT
    (``cosim.core.stopping``) flushes and checkpoints at the next ``flush_blocks`` boundary and
    raises ``StopRequested`` saying what is kept (``kept_line()``).

    ``blocks_done``: blocks of it already simulated (a resumed run), which started at
    ``t_start``. ``on_flush(blocks_done, t_start)`` runs after each flush (the checkpoint); at
    the presentation's end it gets ``blocks_done = -1``, meaning "the next presentation"."""
    net, plant = loop.brain, loop.plant
    net.set_sp_target(sp)
    n_blocks = round(pres.duration_s / net.block_dt)
    done = blocks_done
    while done < n_blocks:
        chunk = min(n_blocks - done, flush_blocks)
        loop.run(chunk, target_xy=pres.target_xy, sp=sp)
        done += chunk
        signum = stopping.requested()
        if signum is not None:
            if done < n_blocks:
                writer.flush()
                on_flush(done, t_start)
            else:       # the presentation is whole: the next one is where a resume starts
                writer.add_presentation(index=pres.index, phase=pres.phase, t_start=t_start,
                                        t_end=loop.t, target_xy=pres.target_xy,
                                        target_id=pres.target_id)
                writer.flush()
                on_flush(-1, loop.t)
            raise stopping.StopRequested(signum, f"stopped by {stopping.SIGNAL_NAMES[signum]} at "
                                                 f"t = {loop.t:.1f} s, "
                                                 f"{kept_line() if kept_line else 'nothing kept'}")
        if done < n_blocks and clock.due():
            writer.flush()
            on_flush(done, t_start)
            clock.mark()
        if bar is not None:
            hand = plant.record()[0:2]
            err = math.dist(hand, pres.target_xy)
            bar.set_description_str(f"{label}, error {100 * err:5.1f} cm", refresh=False)
            bar.update(chunk * net.block_dt)
    writer.add_presentation(index=pres.index, phase=pres.phase, t_start=t_start, t_end=loop.t,
                            target_xy=pres.target_xy, target_id=pres.target_id)
    if clock.due():
        writer.flush()
        on_flush(-1, loop.t)
        clock.mark()


def _progress_bar(n_blocks: int, block_dt: float, enabled: bool, done: int = 0):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=n_blocks * block_dt, initial=done * block_dt, dynamic_ncols=True, desc="starting",
                bar_format="{desc} | {n:.0f}/{total:.0f} s simulated |{bar}| "
                           "[{elapsed}<{remaining}]")


def _compression(protocol) -> dict:
    """RunWriter's filter arguments from the protocol's ``[record] compression`` and level."""
    if protocol.compression == "none":
        return {"compression": None}
    level = protocol.compression_level if protocol.compression == "gzip" else None
    return {"compression": protocol.compression, "compression_level": level}
