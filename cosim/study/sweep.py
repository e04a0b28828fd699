"""Independent tasks on Dask distributed, with resume: the runner behind ``cosim sweep`` and
``cosim paper``.

:func:`run_tasks` runs a list of :class:`Task` objects, each a top-level function called in a
worker process that writes its results into a folder and, as its last act, its ``done_file``
(JSON). A task whose ``done_file`` exists is finished: it is read back, not rerun, so rerunning
the same command resumes after a crash or a kill; a task folder without it (killed mid-way) is
removed and the task started again from scratch. By default a local cluster of single-threaded
worker processes is started; ``scheduler`` connects to an existing Dask scheduler instead (its
workers must see the same file system).

``cosim sweep``: each (configuration, seed) pair is one task running
:func:`cosim.trial.run_trial` of a ``TrialSpec``, writing into ``OUT/<config>_seed<N>/``; its done file
``done.json`` (the summary) is written last, atomically, after summary.json, the figures and the
removal of run.h5 (``--no-run-files``), so a trial killed at any moment of its work is redone.
Each call that finds earlier work reports it in one line on stderr: how many tasks were complete
(read back), redone (a folder without its done file) and new.
"""
from __future__ import annotations

import contextlib
import json
import os
import shutil
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from ..core.trial_spec import TrialSpec


class SeedListError(ValueError):
    """A seed list (``--seeds``) that gives no seeds or is not one; the message says why."""


_SEED_FORMS = "use '1-10' (a range), '1,3,5' (a list) or N (seeds 1..N)"


def parse_seeds(text: str, option: str = "--seeds") -> list[int]:
    """'1-10' → [1..10]; '1,4,7' → [1, 4, 7]; '20' → [1..20] (the first N seeds).

    Seeds are integers >= 0; anything else, an empty range ('5-1') or no seeds at all ('0')
    raises :class:`SeedListError` naming ``option``."""
    text = str(text).strip()
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        low, dash, high = part.partition("-")
        try:
            if dash:
                first, last = int(low), int(high)
                if last < first:
                    raise SeedListError(f"{option} {text!r}: the range {part!r} is empty "
                                        f"(write it as {last}-{first})")
                _check_count(option, text, last - first + 1 + len(seeds))
                seeds.extend(range(first, last + 1))
            else:
                seeds.append(int(part))
        except ValueError as error:
            if isinstance(error, SeedListError):
                raise
            raise SeedListError(f"{option} {text!r}: {part!r} is not a seed (an integer >= 0); "
                                f"{_SEED_FORMS}") from None
    if len(seeds) == 1 and "," not in text and "-" not in text:
        if seeds[0] < 1:
            raise SeedListError(f"{option} {text!r} asks for the first {seeds[0]} seeds, none; "
                                f"{_SEED_FORMS}")
        _check_count(option, text, seeds[0])
        seeds = list(range(1, seeds[0] + 1))
    if any(seed < 0 for seed in seeds):
        raise SeedListError(f"{option} {text!r}: seeds are integers >= 0; {_SEED_FORMS}")
    return sorted(set(seeds))


MAX_SEEDS = 100_000     # a list beyond this is a typo (each seed is a trial of seconds)


def _check_count(option: str, text: str, n: int) -> None:
    if n > MAX_SEEDS:
        raise SeedListError(f"{option} {text!r} asks for {n} seeds, more than {MAX_SEEDS}; "
                            f"{_SEED_FORMS}")


def write_done(path, result: dict) -> Path:
    """Write a task's done file (JSON) atomically (``write_text_atomic``: a fsynced temporary
    file, then ``os.replace``), so a kill never leaves a done file that is only half written."""
    from ..core.checkpoint import json_ready, write_text_atomic

    path = Path(path)
    write_text_atomic(path, json.dumps(json_ready(result), indent=2))
    return path


def gain_label(gain) -> str:
    """The gain part of a trial folder's name (:func:`trial_dir`): "auto", or the multiplier as
    ``%g`` ("1" for the configuration's own slopes); ``gain`` as ``--gain`` takes it."""
    from ..linear.gain import parse_gain

    gain = parse_gain(gain)
    return gain if gain == "auto" else f"{gain:g}"


def trial_dir(out_dir: Path, config: str, seed: int, ablate=(), gain="1") -> Path:
    """``OUT/<config>[_no-<ablation>...][_gain-<K|auto>]_seed<N>``: trials at another gain than
    the configuration's own slopes get folders of their own, so a resumed sweep never mixes them."""
    suffix = "".join(f"_no-{a}" for a in sorted(ablate))
    if str(gain) not in ("1", "1.0"):
        suffix += f"_gain-{gain}"
    return Path(out_dir) / f"{config}{suffix}_seed{seed}"


@dataclass(frozen=True)
class Task:
    """One independent unit of work for :func:`run_tasks`.

    ``function(*args)`` runs in a worker (it must be importable there: a module-level function)
    and returns a JSON-ready dict; it writes ``done_file`` last. ``folder``: the task's own output
    folder, removed before a rerun when ``done_file`` is missing. ``key``: unique name (the Dask
    key, and the label in progress messages).
    """
    key: str
    function: Callable[..., dict]
    args: tuple = ()
    done_file: Path = field(default=Path())
    folder: Path | None = None


@dataclass
class TaskRun:
    """What :func:`run_tasks` did: every finished task's result (done file or return value)
    by key, which keys ran now and which were skipped as finished, which of those to run were
    redone (their folder existed without a done file) or new, and the errors of failed ones;
    results, ``ran`` and ``failed`` in the order of the tasks, not the order they finished in."""
    results: dict = field(default_factory=dict)
    ran: list = field(default_factory=list)
    skipped: list = field(default_factory=list)
    redone: list = field(default_factory=list)
    new: list = field(default_factory=list)
    failed: dict = field(default_factory=dict)

    def resume_line(self, what: str = "tasks") -> str:
        """``trials: 3 complete (read back), 1 redone (no completion marker), 2 new``."""
        return (f"{what}: {len(self.skipped)} complete (read back), {len(self.redone)} redone "
                f"(no completion marker), {len(self.new)} new")


class TaskError(RuntimeError):
    """Some tasks failed; the message lists them (their folders stay for inspection)."""


def read_done(task: Task) -> dict | None:
    """The finished task's result from its done file, or None when it has not finished."""
    path = Path(task.done_file)
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        # written atomically, so damaged after the fact (a truncated copy): the task runs again
        print(f"cosim: {path} is damaged; its task runs again", file=sys.stderr)
        return None


@contextlib.contextmanager
def task_client(scheduler: str | None = None, workers: int = 2):
    """A Dask client for :func:`run_tasks`: a local cluster of ``workers`` single-threaded worker
    processes (forked from the forkserver, ``start_worker_forkserver``), or the existing scheduler
    at ``scheduler``; closed, cluster and settings with it, on leaving. ``cosim tune`` holds one for
    the whole search, so its workers keep their compiled kernels from one generation to the next."""
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if scheduler is None:   # first: the server imports the workers' modules while Dask is imported here
        start_method = start_worker_forkserver()
    import dask
    from dask.distributed import Client, LocalCluster

    with contextlib.ExitStack() as cleanup:     # closed in reverse: client, cluster, settings
        if scheduler is None:
            cleanup.enter_context(dask.config.set({**LOCAL_CLUSTER_CONFIG,   # the workers get it too
                                                   "distributed.worker.multiprocessing-method": start_method}))
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=":0",   # any free port: never 8787's clash
                                   env=dict(os.environ))     # now's (a forked one has the server's)
            cleanup.callback(cluster.close)
            client = Client(cluster)
        else:
            client = Client(scheduler)
        cleanup.callback(client.close)
        if scheduler is None:   # runs first: a heartbeat racing the close logs a traceback
            cleanup.callback(_quiet_closing_workers, client)
        yield client


def run_tasks(tasks, *, scheduler: str | None = None, workers: int = 2, progress: bool = True,
              desc: str = "tasks", describe: Callable[[Task, dict], str] | None = None,
              report: bool = True, client=None,
              on_result: Callable[[Task, dict | None, str | None], None] | None = None) -> TaskRun:
    """Run every task whose done file is missing, on Dask distributed; collect all results.

    Finished tasks are read back, not rerun. A failing task does not stop the others: its error
    is kept in ``TaskRun.failed`` (and the next call runs it again). ``describe(task, result)``
    gives the progress bar's postfix after each task. With ``report``, a call that finds earlier
    work (complete or half-done tasks) says so in one line on stderr (``TaskRun.resume_line``).
    ``client``: a client of :func:`task_client` to run on (else one is made for this call, from
    ``scheduler`` and ``workers``). ``on_result(task, result, error)`` is called in this process as
    each task ends (``cosim tune`` journals each evaluation then).
    """
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    tasks = list(tasks)
    keys = [t.key for t in tasks]
    if len(set(keys)) != len(keys):
        repeated = sorted({k for k in keys if keys.count(k) > 1})
        raise ValueError(f"task keys must be unique; repeated: {repeated}")
    outcome = TaskRun()
    todo = []
    for task in tasks:
        result = read_done(task)
        if result is not None:
            outcome.results[task.key] = result
            outcome.skipped.append(task.key)
            continue
        if task.folder is not None and Path(task.folder).exists():
            shutil.rmtree(task.folder)
            outcome.redone.append(task.key)
        else:
            outcome.new.append(task.key)
        todo.append(task)
    if report and (outcome.skipped or outcome.redone):
        print(outcome.resume_line(desc), file=sys.stderr)
    if not todo:
        return outcome

    from dask.distributed import as_completed

    from ..core.stopping import StopRequested, stop_requests

    try:
        with stop_requests("raise"):
            _run_todo(todo, outcome, scheduler=scheduler, workers=workers, progress=progress, desc=desc,
                      describe=describe, client=client, on_result=on_result, as_completed=as_completed)
    except StopRequested as stop:
        # the workers are gone with the client; what finished is in its done files (and the
        # caller's journal), what was running starts again from scratch next time
        done = len(outcome.skipped) + len(outcome.ran) + len(outcome.failed)
        raise StopRequested(stop.signum, f"{stop}: {done} of {len(tasks)} {desc} done and kept, "
                                         f"{len(tasks) - done} to run") from None
    # in the tasks' order, not the order they finished in: what is made of them is the same every time
    order = {task.key: i for i, task in enumerate(tasks)}
    outcome.results = dict(sorted(outcome.results.items(), key=lambda item: order[item[0]]))
    outcome.failed = dict(sorted(outcome.failed.items(), key=lambda item: order[item[0]]))
    outcome.ran.sort(key=order.__getitem__)
    return outcome


def _run_todo(todo, outcome: TaskRun, *, scheduler, workers, progress, desc, describe, client,
              on_result, as_completed) -> None:
    """Submit ``todo`` and collect each result into ``outcome`` as it ends."""
    with contextlib.ExitStack() as cleanup:
        if client is None:
            client = cleanup.enter_context(task_client(scheduler, workers))
        futures = {client.submit(task.function, *task.args, key=task.key, pure=False): task
                   for task in todo}
        if progress:
            from tqdm import tqdm
            bar = cleanup.enter_context(tqdm(total=len(futures), desc=desc, unit="task",
                                             dynamic_ncols=True))
        cleanup.callback(_quiet_if_stopped)      # first of the closing: before the cluster's
        for future in as_completed(futures):
            task = futures[future]
            try:
                result = future.result()
            except Exception as error:  # noqa: BLE001 - reported with the task's key
                outcome.failed[task.key] = f"{type(error).__name__}: {_one_line(error)}"
                result = None
            else:
                outcome.results[task.key] = result
                outcome.ran.append(task.key)
            if on_result is not None:
                on_result(task, result, outcome.failed.get(task.key))
            if progress:
                text = (f"{task.key} FAILED" if result is None
                        else describe(task, result) if describe is not None else task.key)
                bar.set_postfix_str(text, refresh=False)
                bar.update(1)


def _quiet_if_stopped() -> None:
    """After a stop (SIGTERM / SIGINT) the cluster closes while its workers still run trials: the
    nannies then log "Worker process still alive ..., killing" before they kill them, which is
    what a stop means; not worth a line on the terminal."""
    import logging

    from ..core.stopping import requested

    if requested() is None:
        return
    for name in ("distributed.nanny", "distributed.worker", "distributed.scheduler"):
        logging.getLogger(name).setLevel(logging.CRITICAL)


def _one_line(error: BaseException) -> str:
    return " ".join(str(error).split())


def _quiet_closing_workers(client) -> None:
    """Before the local cluster closes: its workers' logger of heartbeats to CRITICAL, for a
    heartbeat that meets the closed scheduler logs an ERROR with a traceback at the end of a
    sweep that succeeded (dask/distributed#7105). Where a worker does not answer, nothing."""
    with contextlib.suppress(Exception):
        client.run(_silence_worker_log, on_error="ignore")


def _silence_worker_log() -> None:
    import logging

    logging.getLogger("distributed.worker").setLevel(logging.CRITICAL)


#: The Dask settings of the local cluster :func:`run_tasks` starts: its tasks are trials of
#: seconds, one per single-threaded worker per core, so what feeds the dashboard runs rarely
#: (every 1-2 s, not every 10-500 ms: the statistical profiler, off, sampled each worker's
#: thread every 10 ms) and takes less of the cores the trials use. The work stealing that
#: evens out tasks of unequal length stays on. A worker holds one task at a time (saturation 1,
#: not 1.1, which queued a second one on it): a task that crashes its worker (a fault in an FMU)
#: takes no other task down with it (Dask fails every task that was on a worker that died as
#: often as ``allowed-failures`` permits).
LOCAL_CLUSTER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.admin.tick.interval": "1s",
    "distributed.scheduler.worker-saturation": 1.0,
}


#: The module the local workers' forkserver imports before forking any worker (``start_worker_forkserver``).
WORKER_PRELOAD = "cosim.study.worker_preload"
#: What Dask's nanny sets before it spawns a worker (the defaults of its
#: ``distributed.nanny.pre-spawn-environ``: one thread for BLAS and OpenMP, whose libraries read it
#: as they load, and glibc's trim threshold; and the hash seed it gives every worker), set for the
#: forkserver, hence for every worker forked from it, where the environment does not set them.
WORKER_ENVIRONMENT = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                      "MALLOC_TRIM_THRESHOLD_": "65536", "PYTHONHASHSEED": "6640"}
_forkserver_started = False


def start_worker_forkserver() -> str:
    """The start method for the local cluster's worker processes, the server started if need be.

    Where the platform has one (Linux, macOS), a forkserver, started once per process: it imports
    ``WORKER_PRELOAD`` (Dask's worker, the trial's modules, numba's compiler initialised: 0.8 s),
    then forks every worker, which therefore starts with all of that done. Started here, it
    imports on another core while this process imports Dask and starts the cluster; a worker
    forked from it also exits without the interpreter's teardown. A 4-seed sweep takes 0.6 s less
    on 1 worker and 0.8 s less on 2 (docs/paper.md). Elsewhere (Windows): "spawn", Dask's
    default, each worker importing all of it itself.

    The server's environment is ``os.environ`` as it was then, with ``WORKER_ENVIRONMENT``:
    what the modules it imported read as they loaded (numba's cache folder, BLAS threads) stays
    as it was for the life of this process. ``run_tasks`` gives each worker the caller's
    environment of the moment on top (the nanny's ``env``).
    """
    global _forkserver_started
    import multiprocessing

    if "forkserver" not in multiprocessing.get_all_start_methods():
        return "spawn"
    if not _forkserver_started:
        from multiprocessing import forkserver

        forkserver.set_forkserver_preload([WORKER_PRELOAD])
        caller = dict(os.environ)
        os.environ.update({k: v for k, v in WORKER_ENVIRONMENT.items() if k not in caller})
        try:
            forkserver.ensure_running()   # the server starts with this environment
        finally:
            os.environ.clear()
            os.environ.update(caller)
        _forkserver_started = True
    return "forkserver"


def _run_task(spec, out: str) -> dict:
    """One trial in a worker process (``cosim.trial.run_trial`` of ``spec``, the helper threads off:
    every core has a worker); returns its summary. Its done file (``DONE_FILE``, the summary) is
    written last, after summary.json, the figures and the run file's removal."""
    from ..trial import run_trial

    summary = run_trial(spec, out, helper_threads=False)
    write_done(Path(out) / DONE_FILE, summary)
    return summary


DONE_FILE = "done.json"
"""A sweep trial's completion marker."""


def ensure_plant(plant_path) -> str:
    """The FMU path as a string, building the default FMU here (once, not in every worker)."""
    if plant_path is not None:
        return str(plant_path)
    from plant_fmu.build import ensure_fmu
    return str(ensure_fmu())


def run_sweep(configs, seeds, out_dir, *, spec: TrialSpec | None = None, scheduler: str | None = None,
              workers: int = 2, gain=None, margin_deg: float | None = None) -> list[dict]:
    """Run every (configuration, seed) trial not already finished; return all their summaries.

    ``spec``: what every trial shares (plant, port map, protocol, ablations, recording options:
    a ``TrialSpec`` whose configuration and seed are replaced per trial; default ``TrialSpec()``).
    Finished trials (``done.json`` present, written last) are read back, not rerun. A trial
    whose folder exists without it (killed mid-way, even while drawing its figures) is started
    again from scratch. The plant is checked, built and its interface calibrated here, once,
    before the trials (``cosim.core.trial_setup.plant_port_map``; the trials find the calibration
    in the cache). ``gain``: a fixed slope multiplier, or "auto" (``cosim.linear.gain.choose_gain``,
    once per configuration here, before the trials, and reused for every seed; cached on disk), or
    None: the plant's default (``resolve_gain``: 1 on arm6 as built, "auto" on another plant or on
    arm6 with other parameters).
    """
    from ..core.folder_lock import FolderLock
    from ..core.stopping import stop_requests

    spec = spec if spec is not None else TrialSpec()
    with FolderLock(out_dir, what="sweep folder"), stop_requests("raise"):
        return _run_sweep(configs, seeds, Path(out_dir), spec=spec, scheduler=scheduler, workers=workers,
                          gain=gain, margin_deg=margin_deg)


def _run_sweep(configs, seeds, out_dir: Path, *, spec: TrialSpec, scheduler, workers, gain,
               margin_deg) -> list[dict]:
    from ..core.trial_setup import spec_port_map
    from ..linear.gain import choose_gain, resolve_gain, stderr_report
    from .configs import config_source, study_config

    names = [study_config(c) for c in configs]  # validate every configuration up front
    protocol = spec.load_protocol()             # a bad protocol: one line here, not in every trial
    trial = spec.replace(progress=False)            # the bar is the sweep's, not each trial's
    say = (lambda line: print(line, file=sys.stderr)) if spec.progress else None
    # a bad --gain fails here, before any calibration
    gain = resolve_gain(gain, spec.plant, spec.calibrate, protocol, plant_parameters=dict(spec.plant_params),
                        port_map=spec.port_map, report=say)
    # each configuration's map resolved here, once (a broken plant fails in one line, not in every
    # trial; the trials find the calibration in the cache)
    maps = {name: spec_port_map(trial.replace(config=config_source(name)), protocol, report=say) for name in names}
    plant = ensure_plant(spec.plant)
    tasks = []
    for name in names:
        chosen = trial.replace(config=config_source(name), gain=gain, gain_choice=None) if gain != "auto" else None
        for seed in seeds:
            folder = trial_dir(out_dir, name, seed, spec.ablate, gain_label(gain))
            if chosen is None and not (folder / DONE_FILE).is_file():
                port_map = str(maps[name]) if maps[name] is not None else None
                picked = choose_gain(config_source(name), plant_path=plant, port_map=port_map, protocol=protocol,
                                     margin_deg=margin_deg, ablate=spec.ablate, report=stderr_report(spec.progress))
                chosen = trial.replace(config=config_source(name), gain=picked.multiplier,
                                       gain_choice=picked.as_dict())
            task_spec = (chosen or trial.replace(config=config_source(name))).replace(seed=seed)
            tasks.append(Task(f"trial-{folder.name}", _run_task, (task_spec, str(folder)), folder / DONE_FILE, folder))
    outcome = run_tasks(tasks, scheduler=scheduler, workers=workers, progress=spec.progress,
                        desc="trials", describe=_describe_trial)
    if outcome.failed:
        raise TaskError(f"{len(outcome.failed)} of {len(tasks)} trials failed: "
                        + "; ".join(f"{k}: {v}" for k, v in outcome.failed.items()))
    return [outcome.results[t.key] for t in tasks]


def _describe_trial(task: Task, summary: dict) -> str:
    co = summary.get("center_out_error_cm")
    return (f"{summary.get('config')} seed {summary.get('seed')}: center-out "
            f"{float('nan') if co is None else co:.2f} cm")


def _gain_text(gain) -> str:
    """A summary's ``gain`` record as the per-configuration table shows it: "1", "1.25 (auto, 21 s)"."""
    if not isinstance(gain, dict):
        return "-" if gain is None else f"{float(gain):g}"
    text = f"{float(gain['multiplier']):.4g}"
    if gain.get("mode") == "auto":
        confirmed = "" if gain.get("confirmed") else ", not confirmed"
        text += f" (auto{confirmed}, {float(gain.get('seconds') or 0.0):.0f} s)"
    return text


def _setup_lines(rows: list[dict]) -> list[str]:
    """What the trials ran on, above the tables: the plant, its parameters, the port map and what the
    calibration chose (``[calibration]`` of the map: motor factor, torque balance, seconds)."""
    plants = {(str(s.get("plant")), str(s.get("port_map")), json.dumps(s.get("plant_parameters") or {}, sort_keys=True))
              for s in rows}
    if len(plants) != 1:
        return []
    plant, port_map, parameters = plants.pop()
    lines = [f"plant {plant}; port map {port_map}; plant parameters {parameters}"]
    cal = rows[0].get("calibration") or {}
    if not cal:
        lines.append("calibration: none (the reference plant, or a map used as it is)")
    else:
        chosen = [f"algorithm {cal.get('version')}"]
        if "motor_factor" in cal:
            chosen.append(f"motor factor {float(cal['motor_factor']):.4f}")
        if "balance_factors" in cal:
            chosen.append("torque balance " + ", ".join(f"{float(b):.3f}" for b in cal["balance_factors"]))
        if "seconds" in cal:
            chosen.append(f"computed in {float(cal['seconds']):.1f} s")
        lines.append("calibration: " + "; ".join(chosen))
    return [*lines, ""]


def seed_table(summaries: list[dict]) -> str:
    """A Markdown table: one row per trial, then mean ± sd per configuration; for trials that carry
    their setup (``cosim sweep``'s summaries), the plant and its calibration above, and each
    configuration's slope gain k (and how it was chosen) in the second table."""
    import numpy as np

    rows = sorted(summaries, key=lambda s: (s["config"], s["seed"]))
    with_setup = bool(rows) and all("gain" in s for s in rows)
    lines = _setup_lines(rows) if with_setup else []
    lines += ["| config | seed | learned | last-4 error (cm) | failed reaches | center-out error (cm) | wall (s) |",
              "|---|---|---|---|---|---|---|"]
    for s in rows:
        co = s.get("center_out_error_cm")
        lines.append(f"| {s['config']} | {s['seed']} | {'yes' if s['learned'] else 'NO'} | "
                     f"{100 * s['error_last4_m']:.1f} | {s['failed_reaches']} | "
                     f"{'-' if co is None else f'{co:.2f}'} | {s['wall_s']:.1f} |")
    gain_head, gain_rule = (" gain k |", "---|") if with_setup else ("", "")
    lines += ["", f"| config | n | learned | failed reaches (mean ± sd) | center-out error cm (mean ± sd) |{gain_head}",
              f"|---|---|---|---|---|{gain_rule}"]
    for config in sorted({s["config"] for s in rows}):
        group = [s for s in rows if s["config"] == config]
        fr = np.array([s["failed_reaches"] for s in group], dtype=float)
        co = np.array([s["center_out_error_cm"] for s in group
                       if s.get("center_out_error_cm") is not None], dtype=float)
        co_text = f"{co.mean():.2f} ± {co.std():.2f}" if co.size else "-"
        gain_cell = f" {_gain_text(group[0]['gain'])} |" if with_setup else ""
        lines.append(f"| {config} | {len(group)} | {sum(bool(s['learned']) for s in group)}/{len(group)} | "
                     f"{fr.mean():.1f} ± {fr.std():.1f} | {co_text} |{gain_cell}")
    return "\n".join(lines)
