"""One trial of the paper's protocol: training, then center-out, in one continuous simulation,
optionally followed by the PD-drift and mass-change stages (``cosim.core.protocols.STAGES``).

``run_trial`` is the main job behind ``cosim run``: it writes ``run.h5`` (incrementally),
``summary.json`` and the figures into the results folder. Each stage after center-out is
recorded in a file of its own, ``<stage>.h5`` (same layout, time running on), so every results
file holds center-out phases of one kind only and ``cosim.core.metrics.summarize`` applies to each.
With ``analyse=True`` the per-trial analyses of ``cosim.study.trial_analysis`` are written to
``analysis.json``.
"""
from __future__ import annotations

import json
import math
import platform
import sys
import time
from functools import partial
from importlib import metadata
from pathlib import Path

import numpy as np

from brain import Network, load_config
from brain.config import with_overrides

from . import plant_watch, stopping
from .calibration import auto_calibrated, calibration_table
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
from .forked import InChildProcess
from .loop import ClosedLoop, exchange_hold_compensation
from .plant import Plant, rest_afferents
from .portmap import config_port_map, port_map_toml
from .protocols import DEFAULT_STAGES, Protocol, build_schedule, check_stages, load_protocol

START_POSE = (0.0, math.pi / 2)


def _stderr_line(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def package_versions() -> dict[str, str]:
    """Versions of Python and of the packages whose behaviour the results depend on."""
    versions = {"python": platform.python_version()}
    for name in ("cosim", "numpy", "scipy", "numba", "fmpy", "h5py", "control", "matplotlib"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def target_patterns(net, schedule, plant, plant_parameters=None) -> dict:
    """S_P pattern of every distinct target of the schedule (notes §3.8).

    The pose comes from the plant's own kinematics and the II afferents at rest with the hand on
    the target from the plant FMU itself (instantiated at that pose), so a swapped plant gets
    patterns consistent with its own geometry; the brain maps them through A and S_A.
    """
    patterns = {}
    for pres in schedule:
        key = pres.target_xy
        if key not in patterns:
            patterns[key] = target_pattern(net, plant, key, plant_parameters)
    return patterns


def target_pattern(net, plant, target_xy, plant_parameters=None) -> np.ndarray:
    """S_P pattern of one hand target (x, y): ``net.sp_pattern_from_II`` of the II afferents of
    the plant at rest with the hand on the target (see ``target_patterns``)."""
    pose = plant.inverse_kinematics(*target_xy)
    afferents = rest_afferents(pose, plant.fmu_path, parameters=plant_parameters,
                               port_map=plant.port_map)
    return np.asarray(net.sp_pattern_from_II(afferents[12:18]), dtype=float)


def loop_config(cfg, block_dt: float | None = None):
    """The brain configuration with its plant-side delays shortened by the exchange's hold.

    ``delays.afferent`` and ``delays.motor`` in the configuration are the paper's transmission
    delays (20 ms). Across the 10 ms exchange each signal is also held for one interval, which adds
    h/2 on average; the brain applies the rest (see ``cosim.core.loop``).
    """
    h = cfg["timing"]["block"] if block_dt is None else block_dt
    delays = cfg["delays"]
    return with_overrides(cfg, delays__afferent=exchange_hold_compensation(delays["afferent"], h),
                          delays__motor=exchange_hold_compensation(delays["motor"], h))


def trial_network(cfg, seed: int, *, ablate=frozenset(), gain: float = 1.0,
                  noise_ahead: bool = True) -> Network:
    """The brain of a trial: ``Network(cfg, seed)`` with the slope multiplier k of M and S_A
    (``Network.set_gain(k, k)``). ``cfg`` is the ``loop_config`` of the configuration."""
    net = Network(cfg, seed=seed, ablate=ablate, noise_ahead=noise_ahead)
    net.set_gain(gain, gain)
    return net


def default_out_dir(config_name: str, seed: int) -> Path:
    return Path("results") / f"{config_name}_seed{seed}"


def stage_file(stage: str) -> str:
    """Results file of a stage: ``run.h5`` for training and center-out, else ``<stage>.h5``."""
    return "run.h5" if stage in DEFAULT_STAGES else f"{stage}.h5"


def spa_to_m_matrix(net) -> np.ndarray:
    """The realised S_PA -> M weights W[j, s] (M unit j, S_PA unit s) of a network, (n_M, n_SPA).

    Read from ``Network.synapse_table`` and ``Network.weights`` (current values, so the learned
    weights of configuration 2); pairs without a synapse are 0.
    """
    m_units = [net.unit_names[i] for i in net.populations["M"]]
    spa_units = [net.unit_names[i] for i in net.populations["S_PA"]]
    row = {name: j for j, name in enumerate(m_units)}
    col = {name: s for s, name in enumerate(spa_units)}
    table = net.synapse_table()
    w = np.zeros((len(m_units), len(spa_units)))
    for pre, post, value in zip(table["pre"], table["post"], net.weights):
        if pre in col and post in row:
            w[row[post], col[pre]] += value
    return w


def kept_columns(unit_names, *, figures: bool) -> dict:
    """The columns a trial's writers keep in memory (``RunWriter`` ``keep``): those the summary
    reads (``cosim.core.metrics.SUMMARY_COLUMNS``) and, with ``figures``, those ``make_figures``
    draws (``cosim.views.figures.figure_columns``)."""
    from .metrics import SUMMARY_COLUMNS

    keep = {name: list(columns) for name, columns in SUMMARY_COLUMNS.items()}
    if figures:
        from ..views.figures import figure_columns

        for name, columns in figure_columns(unit_names).items():
            if columns is None:
                keep[name] = None
            else:
                keep[name] = list(dict.fromkeys([*keep.get(name, []), *columns]))
    return keep


def gain_identity(gain_record: dict) -> dict:
    """What of a run's gain record a resume must match: the multiplier, the mode and the
    choice's cache key (``cosim.linear.gain``) — not whether the choice was read from the cache this
    time, nor how long it took."""
    return {"multiplier": gain_record["multiplier"], "mode": gain_record["mode"],
            "key": gain_record.get("key")}


def run_trial(config="spinal", seed: int = 1, out_dir=None, *, plant_path=None, port_map=None,
              protocol: Protocol | None = None, progress: bool = True, figures: bool = True,
              ablate=frozenset(), plant_parameters=None, stages=DEFAULT_STAGES,
              analyse: bool = False, gain: float = 1.0, gain_choice: dict | None = None,
              resume: bool = False, overwrite: bool = False, helper_threads: bool = True,
              calibrate: bool = True, plant_timeout: float | None = None,
              supervise: bool = True) -> dict:
    """Run the ``stages`` of the protocol for one configuration and seed; return the summary.

    Default: training + center-out (``cosim run``). Later stages (``drift``, ``light``,
    ``heavy``) continue the same simulation and are recorded in ``<stage>.h5``; their summaries
    (``cosim.core.metrics.summarize`` of each file's rows) are under ``summary["stages"]``. The
    summaries and figures take the columns they read from memory (``kept_columns``, kept by
    each ``RunWriter`` as it writes), not from the files, except for the files of a resumed run;
    the figures are drawn in a child process forked at the start (``InChildProcess``: it
    imports matplotlib during the simulation and draws Fig. 2 once training has ended,
    ``cosim.views.figures.FIGURES_AFTER``) while this one packs the files and summarises.
    Exploration noise follows each presentation's ``noise`` flag and the mass change sets the
    plant's parameters when its stage begins. With ``analyse`` the per-trial analyses (``cosim.study.trial_analysis``)
    go to ``analysis.json``.

    ``helper_threads``: the results file written (``RunWriter(background=...)``) and the next
    noise batch drawn (``Network(noise_ahead=...)``) in threads beside the simulation, for a
    process with a core to spare (``cosim run``: 0.35 s of a 2.7 s trial); the study runners,
    one single-threaded worker per core, turn them off: where every core is busy they gain
    nothing (a 4-seed sweep on 2 workers: 8.7 s without, 9.0 s with them, means of 3
    interleaved runs) and only add GIL hand-overs.

    ``calibrate``: a plant other than the reference (arm6) whose port map carries no calibration
    for it runs through its calibrated map (``cosim.core.calibration.auto_calibrated``, cached);
    False uses the map as it is.

    ``gain``: the slope multiplier k of M and S_A (``Network.set_gain(k, k)``, the paper's gain
    knob; S_P's target patterns follow it), 1 = the configuration's own slopes. ``gain_choice``:
    how k was chosen (``cosim.linear.gain.GainChoice.as_dict``), stored in the metadata and summary.

    Everything random (initial weights, heterogeneity, noise, targets) derives from ``seed``.
    Results go to ``out_dir`` (default ``results/<config>_seed<seed>``). A folder that already
    holds a run is refused (``cosim.core.checkpoint.ResultsFolderError``) unless ``overwrite`` (it is
    emptied first) or ``resume``: the run then continues from its last checkpoint
    (``checkpoint.npz``, written at every flush when the plant can serialise its state) and
    ends bit-identical to an uninterrupted run; the arguments must be those of the checkpointed
    run. The checkpoint is removed once summary, figures and analyses are written.

    Never losing a result (docs/results.md): the folder is locked for this process
    (``cosim.core.folder_lock``; a second writer is refused at once); SIGTERM and SIGINT stop the
    trial at its next exchange boundary with a checkpoint (``cosim.core.stopping.StopRequested``);
    a failed write (disk full) raises ``ResultsWriteError`` saying which checkpoint is kept.
    ``supervise``: the trial runs in a forked child watched by this process
    (``cosim.core.plant_watch``), so that a plant FMU that crashes, or whose call does not return
    within ``plant_timeout`` seconds (default: 10 s or 100x its slowest call), ends the trial
    with ``PlantCrashed`` / ``PlantHung`` naming the FMU, the call and the simulated time.
    """
    out_dir = check_folder_path(Path(out_dir) if out_dir is not None else
                                default_out_dir(_config_name(config), seed))
    if resume and overwrite:
        raise ResultsFolderError("--resume and --overwrite exclude each other")
    if plant_timeout is not None and not (isinstance(plant_timeout, (int, float))
                                          and math.isfinite(plant_timeout) and plant_timeout > 0):
        raise ValueError(f"--plant-timeout must be a number of seconds > 0, got {plant_timeout!r}")
    # the folders the lock creates (out_dir and any missing parents): removed again if the run
    # fails before it writes anything
    created = [p for p in (out_dir, *out_dir.parents) if not p.exists()]
    body = partial(_locked_trial, config, seed, out_dir, plant_path=plant_path, port_map=port_map,
                   protocol=protocol, progress=progress, figures=figures, ablate=ablate,
                   plant_parameters=plant_parameters, stages=stages, analyse=analyse, gain=gain,
                   gain_choice=gain_choice, resume=resume, overwrite=overwrite,
                   helper_threads=helper_threads, calibrate=calibrate)
    try:
        with FolderLock(out_dir):
            try:
                if supervise and plant_watch.supervision_enabled(plant_path):
                    warm_kernels()
                    _import_before_fork(figures=figures, analyse=analyse)
                    return plant_watch.supervised(body, fmu=plant_path, timeout=plant_timeout)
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


_WARMED: list[bool] = []


def warm_kernels() -> None:
    """Load the compiled loop and the brain's kernels into this process (once): a trial's
    supervised child inherits them, where it would otherwise load them from numba's cache itself,
    every trial (~1-3 s each in a sweep worker or a notebook calling ``run_trial`` repeatedly).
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


def _import_before_fork(*, figures: bool, analyse: bool) -> None:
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
    if figures:
        from ..views import figures as views

        views.import_matplotlib()
    if analyse:
        from ..study import trial_analysis  # noqa: F401


def _config_name(config) -> str:
    """The configuration's name for the default folder, without loading it twice."""
    if isinstance(config, (str, Path)) and Path(str(config)).suffix == ".toml":
        return Path(str(config)).stem
    return getattr(config, "name", None) or str(config)


def _locked_trial(config, seed, out_dir: Path, *, plant_path, port_map, protocol, progress,
                  figures, ablate, plant_parameters, stages, analyse, gain, gain_choice, resume,
                  overwrite, helper_threads, calibrate) -> dict:
    """:func:`run_trial`'s work, in the folder it holds the lock of (in the supervised child)."""
    with stopping.stop_requests("flag"):
        return _prepared_trial(config, seed, out_dir, plant_path=plant_path, port_map=port_map,
                               protocol=protocol, progress=progress, figures=figures,
                               ablate=ablate, plant_parameters=plant_parameters, stages=stages,
                               analyse=analyse, gain=gain, gain_choice=gain_choice,
                               resume=resume, overwrite=overwrite,
                               helper_threads=helper_threads, calibrate=calibrate)


def _prepared_trial(config, seed, out_dir: Path, *, plant_path, port_map, protocol, progress,
                    figures, ablate, plant_parameters, stages, analyse, gain, gain_choice, resume,
                    overwrite, helper_threads, calibrate) -> dict:
    wall_start = time.perf_counter()
    stages = check_stages(stages)
    cfg = loop_config(load_config(config))
    # the configuration's own plant parameters (e.g. configuration 4's muscle gains), then the caller's
    plant_parameters = {**cfg.values.get("plant", {}), **(plant_parameters or {})}
    protocol = protocol or load_protocol()
    # a plant whose map carries no calibration for it gets its calibrated map (cached; the reference
    # plant arm6 never needs one): cosim.core.calibration
    if calibrate:
        port_map = auto_calibrated(plant_path, port_map, plant_parameters, protocol,
                                   report=_stderr_line if progress else None)
    port_map = config_port_map(cfg, port_map, plant_path)
    out_dir = prepare_results_folder(out_dir, resume=resume, overwrite=overwrite)
    drawing = None
    if figures:
        from ..views import figures as views

        # forked now, it imports matplotlib on the other core while this process simulates;
        # niced, so that the simulation's helper threads come first there
        drawing = InChildProcess(partial(views.make_figures, parallel=True),
                                 prepare=views.import_matplotlib, nice=10)
    try:
        return _run_trial(cfg, seed, out_dir, plant_path=plant_path, port_map=port_map,
                          protocol=protocol, progress=progress, drawing=drawing,
                          ablate=frozenset(ablate), plant_parameters=plant_parameters,
                          stages=stages, analyse=analyse, gain=gain, gain_choice=gain_choice,
                          resume=resume, wall_start=wall_start, helper_threads=helper_threads)
    except BaseException:
        if drawing is not None:
            drawing.cancel()
        raise


def _run_trial(cfg, seed, out_dir: Path, *, plant_path, port_map, protocol, progress, drawing,
               ablate, plant_parameters, stages, analyse, gain, gain_choice, resume,
               wall_start, helper_threads) -> dict:
    from .metrics import summarize
    from .record import RunFileError, RunWriter, load_run

    figures = drawing is not None
    drawn_early: set[str] = set()    # figures submitted during the simulation
    if figures:
        from ..views import figures as views

    plant = Plant(plant_path, port_map, start_pose=START_POSE, parameters=plant_parameters)
    net = None
    try:
        fmu_path = plant.fmu_path
        link_lengths = plant.require_link_lengths()
        net = trial_network(cfg, seed, ablate=ablate, gain=gain, noise_ahead=helper_threads)
        gain_record = {"multiplier": float(gain), "mode": "fixed", **(gain_choice or {})}
        rng = np.random.default_rng([seed, 0x7A46E7])  # protocol stream, independent of the brain's
        schedule = build_schedule(protocol, rng, link_lengths=link_lengths, stages=stages)
        patterns = target_patterns(net, schedule, plant, plant_parameters)

        meta = {
            "config": cfg.name,
            "config_toml": cfg.source_text,
            "seed": seed,
            "ablate": sorted(ablate),
            "protocol_toml": protocol.source,
            "protocol": {k: v for k, v in protocol.__dict__.items() if k != "source"},
            "fmu": str(fmu_path),
            "port_map": plant.port_map.source,
            "port_map_toml": port_map_toml(plant.port_map),
            "link_lengths": plant.link_lengths,
            "plant_parameters": plant.parameters,
            "versions": package_versions(),
            "geometry": plant.geometry(),
            "block_dt": net.block_dt,
            "gain": gain_record,
        }
        if stages != DEFAULT_STAGES:
            meta["stages"] = list(stages)
        identity = json_ready({
            "config": cfg.name, "config_toml": cfg.source_text, "seed": seed,
            "ablate": sorted(ablate), "protocol": meta["protocol"],
            "plant": str(Path(fmu_path).resolve()), "plant_guid": plant.model_description.guid,
            "port_map": str(plant.port_map.source), "plant_parameters": plant.parameters,
            "gain": gain_identity(gain_record), "stages": list(stages)})
        checkpoint = _checkpoint_to_resume(out_dir, plant, identity, files=list(dict.fromkeys(
            stage_file(stage) for stage in stages))) if resume else None
        loop = ClosedLoop(plant, net)
        files = list(dict.fromkeys(stage_file(stage) for stage in stages))
        kept: dict[str, object] = {}    # file -> its Run of the kept columns (RunWriter.kept_run)
        closed = []                     # the writers of the files, closed and still to pack
        position = {"file_index": 0, "presentation": 0, "blocks_done": 0, "t_start": 0.0,
                    "noise_on": True,   # a new network's noise is on (the "noise" ablation is
                    "stage_plant_parameters": {}, "wall_s": 0.0}   # kept by set_noise)
        spa_to_m: dict[str, np.ndarray] = {}     # the realised S_PA -> M weights at each stage's end
        if checkpoint is not None:
            position = dict(checkpoint.position)
            net.set_state(checkpoint.brain_state)
            plant.deserialize_state(checkpoint.plant_state)
            if position["stage_plant_parameters"]:
                plant.set_parameters(**position["stage_plant_parameters"])
            loop.restore(checkpoint.loop_alpha, checkpoint.loop_afferents, position["loop_blocks"])
            spa_to_m.update(checkpoint.spa_to_m)
        can_checkpoint = plant.capabilities.can_serialize_state
        wall_before = position["wall_s"]     # wall time of the runs this one continues
        saved = {"t": loop.t if checkpoint is not None else None}    # the last checkpoint's time

        def save_checkpoint(file_index: int, presentation: int, blocks_done: int,
                            t_start: float, *, writer) -> None:
            """Checkpoint after a flush: ``blocks_done`` of presentation ``presentation`` are
            simulated (-1: all of them, so a resume starts with the next presentation)."""
            if not can_checkpoint:
                return
            if blocks_done < 0:
                presentation, blocks_done = presentation + 1, 0
            counts = writer.counts() if writer is not None else None
            position.update(file_index=file_index, presentation=presentation,
                            blocks_done=blocks_done, t_start=t_start, loop_blocks=loop.blocks,
                            writer=counts, wall_s=wall_before + time.perf_counter() - wall_start)
            write_checkpoint(out_dir, identity=identity, position=position,
                             brain_state=net.get_state(), plant_state=plant.serialize_state(),
                             loop_signals=loop.signals(), spa_to_m=spa_to_m)
            saved["t"] = loop.t

        def kept_line() -> str:
            """What a stopped or failed run keeps, and how to continue it."""
            if not can_checkpoint:
                return (f"no checkpoint ({plant.fmu_path} cannot serialise its state): run it "
                        "again with --overwrite")
            if saved["t"] is None:
                return "no checkpoint yet (--resume starts it again from t = 0)"
            return f"checkpoint at t = {saved['t']:.1f} s kept"

        n_total = sum(round(p.duration_s / net.block_dt) for p in schedule)
        flush_blocks = max(1, round(protocol.flush_every_s / net.block_dt))
        weights_every = max(1, round(protocol.weights_every_s / net.block_dt))
        labels = progress_labels(schedule)
        out_dir.mkdir(parents=True, exist_ok=True)
        bar = _progress_bar(n_total, net.block_dt, enabled=progress, done=loop.blocks)
        clock = FlushClock(protocol.checkpoint_every_wall_s)
        resume_file, resume_presentation = position["file_index"], position["presentation"]
        resume_blocks, resume_t_start = position["blocks_done"], position["t_start"]
        try:
            for file_index, file in enumerate(files):
                if file_index < resume_file:
                    continue
                file_stages = [stage for stage in stages if stage_file(stage) == file]
                file_meta = meta if file == "run.h5" else {**meta, "stage": file_stages[0]}
                if checkpoint is not None and file_index == resume_file:
                    counts = position["writer"]
                    try:
                        writer = RunWriter.reopen(out_dir / file, **counts, background=helper_threads)
                    except RunFileError as error:   # e.g. killed in the middle of an HDF5 write
                        raise ResultsFolderError(f"cannot resume {out_dir}: {error}; use "
                                                 "--overwrite to run it again") from None
                else:
                    writer = RunWriter(out_dir / file, meta=file_meta,
                                       unit_names=list(net.unit_names),
                                       weight_names=[f"{pre}->{post}"
                                                     for pre, post, *_ in net.plastic_synapses],
                                       plant_signal_names=list(plant.RECORDED_OUTPUT_NAMES),
                                       sample_every=protocol.sample_every, block_dt=net.block_dt,
                                       weights_every=weights_every,
                                       keep=kept_columns(net.unit_names,
                                                         figures=figures and file == "run.h5"),
                                       background=helper_threads,
                                       **_compression(protocol))
                with writer:
                    loop.writer = writer
                    for stage in file_stages:
                        for number, pres in enumerate(schedule):
                            if pres.stage != stage or number < resume_presentation:
                                continue
                            resumed = number == resume_presentation and resume_blocks > 0
                            if not resumed:
                                if pres.noise != position["noise_on"]:
                                    net.set_noise(pres.noise)
                                    position["noise_on"] = pres.noise
                                if pres.plant_parameters:
                                    plant.set_parameters(**dict(pres.plant_parameters))
                                    position["stage_plant_parameters"].update(pres.plant_parameters)
                            _present(loop, writer, pres, patterns[pres.target_xy], flush_blocks,
                                     bar, labels[number],
                                     blocks_done=resume_blocks if resumed else 0,
                                     t_start=resume_t_start if resumed else loop.t,
                                     on_flush=partial(save_checkpoint, file_index, number,
                                                      writer=writer), clock=clock,
                                     kept_line=kept_line)
                        if stage not in spa_to_m:     # restored ones were taken at their stage's end
                            spa_to_m[stage] = spa_to_m_matrix(net)
                        early = views.FIGURES_AFTER.get(stage, ()) if figures and file == "run.h5" else ()
                        if early and writer.kept_run() is not None:
                            # its figures are drawn while the simulation goes on
                            writer.flush()
                            drawing.submit(writer.kept_run(), out_dir, list(early))
                            drawn_early.update(early)
                    writer.close(pack=False)    # packed after the simulation, beside the figures
                loop.writer = None
                kept[file] = writer.kept_run()      # None for a reopened (resumed) file
                closed.append(writer)
            # the simulation is over: a resume from here only redoes summary, figures, analyses
            save_checkpoint(len(files), len(schedule), 0, loop.t, writer=None)
        except ResultsWriteError as error:
            raise ResultsWriteError(f"{error.line}; {kept_line()}"
                                    + ("; free space and rerun with --resume" if can_checkpoint
                                       else ""), error.errno) from None
        finally:
            if bar is not None:
                bar.close()
    finally:
        plant.close()
        if net is not None:
            net.close()     # its noise thread: none outlives the trial

    # The summary and figures take the columns the writers kept in memory; a file this process
    # did not write from its first row (a resumed run) is read back, lazily: the summary reads t
    # and the plant signals, the figures the columns they draw, and nothing the weights.
    runs = {file: kept[file] if kept.get(file) is not None else load_run(out_dir / file)
            for file in files}
    run = runs["run.h5"]
    extra = {stage: runs[stage_file(stage)] for stage in stages if stage_file(stage) != "run.h5"}
    if drawing is not None:   # drawn while this process packs and summarises
        drawing.submit(run, out_dir, [name for name in views.FIGURES if name not in drawn_early])
    for writer in closed:
        writer.pack()
    summary = summarize(run)
    summary.update(config=cfg.name, seed=seed, ablate=sorted(ablate), gain=gain_record,
                   plant=str(fmu_path), port_map=str(plant.port_map.source),
                   plant_parameters=meta["plant_parameters"],
                   calibration=calibration_table(plant.port_map),
                   wall_s=wall_before + time.perf_counter() - wall_start, versions=meta["versions"])
    if extra:
        summary["stages"] = {stage: summarize(stage_run) for stage, stage_run in extra.items()}
        summary["simulated_s"] += sum(s["simulated_s"] for s in summary["stages"].values())
    write_text_atomic(out_dir / "summary.json", json.dumps(summary, indent=2))
    if drawing is not None:
        summary["figures"] = sorted(str(p) for paths in drawing.result() for p in paths)
        write_text_atomic(out_dir / "summary.json", json.dumps(summary, indent=2))
    if analyse:
        from ..study.trial_analysis import analyse_trial, write_analysis

        # the analyses read other columns: the files, lazily
        run = load_run(out_dir / "run.h5")
        extra = {stage: load_run(out_dir / stage_file(stage)) for stage in extra}
        analysis = analyse_trial({"center_out": run, **extra}, protocol, spa_to_m=spa_to_m,
                                 seed=seed, link_lengths=link_lengths, fmu_path=fmu_path,
                                 port_map=plant.port_map, plant_parameters=plant_parameters,
                                 summary=summary)
        analysis.update(config=cfg.name, seed=seed, ablate=sorted(ablate), stages=list(stages))
        write_analysis(analysis, out_dir / "analysis.json")
        summary["wall_s"] = wall_before + time.perf_counter() - wall_start
        write_text_atomic(out_dir / "summary.json", json.dumps(summary, indent=2))
    (out_dir / CHECKPOINT_FILE).unlink(missing_ok=True)    # last: the run is complete
    (out_dir / PREVIOUS_CHECKPOINT_FILE).unlink(missing_ok=True)
    return summary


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
