"""Seeds x configurations on a 2-worker Dask local cluster, and resume after a partial sweep."""
import json
import re

import pytest

from cosim.core.protocols import load_protocol
from cosim.core.trial_spec import TrialSpec
from cosim.study.sweep import (
    DONE_FILE,
    LOCAL_CLUSTER_CONFIG,
    SeedListError,
    parse_seeds,
    run_sweep,
    seed_table,
    trial_dir,
)

SHORT = dict(training_targets=1, training_presentation_s=2.0, center_out_repetitions=1,
             center_out_hold_s=0.5)


def test_parse_seeds():
    assert parse_seeds("1-3") == [1, 2, 3]
    assert parse_seeds("4,2,2") == [2, 4]
    assert parse_seeds("5") == [1, 2, 3, 4, 5]
    assert parse_seeds("0,2") == [0, 2] and parse_seeds(" 2-3 ") == [2, 3]
    for text, message in (("3-1", "the range '3-1' is empty"), ("abc", "'abc' is not a seed"),
                          ("0", "the first 0 seeds, none"), ("1,x", "'x' is not a seed"),
                          ("", "'' is not a seed"), ("-2", "'-2' is not a seed")):
        with pytest.raises(SeedListError, match=re.escape(message)):
            parse_seeds(text)


def test_sweep_on_local_cluster_and_resume(tmp_path, capsys):
    spec = TrialSpec(protocol_overrides=SHORT, figures=False, progress=False)
    out = tmp_path / "sweep"
    first = run_sweep(["static"], [1], out, spec=spec, workers=2)
    assert [(s["config"], s["seed"]) for s in first] == [("static", 1)]
    marker = trial_dir(out, "static", 1) / DONE_FILE
    stamp = marker.stat().st_mtime_ns
    assert capsys.readouterr().err == ""                # a fresh sweep has nothing to report
    # a killed trial leaves a folder without its done file: it must be rerun from scratch
    killed = trial_dir(out, "spinal", 2)
    killed.mkdir(parents=True)
    (killed / "run.h5").write_bytes(b"partial")
    # killed while drawing its figures: summary.json is there, the completion marker is not
    drawing = trial_dir(out, "static", 2)
    drawing.mkdir(parents=True)
    (drawing / "summary.json").write_text(json.dumps({"config": "static", "seed": 2}))
    both = run_sweep(["static", "spinal"], [1, 2], out, spec=spec.replace(keep_run_files=False), workers=2)
    assert sorted((s["config"], s["seed"]) for s in both) == [
        ("spinal", 1), ("spinal", 2), ("static", 1), ("static", 2)]
    assert marker.stat().st_mtime_ns == stamp          # finished trial skipped, not rerun
    assert capsys.readouterr().err.strip().splitlines() == [
        "trials: 1 complete (read back), 2 redone (no completion marker), 1 new"]
    assert json.loads((drawing / DONE_FILE).read_text())["simulated_s"] == pytest.approx(10)
    assert not (killed / "run.h5").exists()             # run files removed on request
    summary = json.loads((killed / "summary.json").read_text())
    assert summary["seed"] == 2 and summary["simulated_s"] == pytest.approx(2 + 8)
    table = seed_table(both)
    assert "| spinal | 2 |" in table and "| static | 2 |" in table
    # what the trials ran on, above the tables, and each configuration's gain in the second one
    lines = table.splitlines()
    assert lines[0].startswith("plant ") and "arm6.fmu" in lines[0]
    assert lines[1] == "calibration: none (the reference plant, or a map used as it is)"
    assert lines[-1].startswith("| static | 2 | ") and lines[-1].endswith(" 1 |")


def test_the_sweep_table_names_the_calibration_and_the_chosen_gains():
    base = {"learned": True, "error_last4_m": 0.05, "failed_reaches": 0, "center_out_error_cm": 3.0,
            "wall_s": 3.0, "plant": "models/arm26.fmu", "port_map": "cal.toml", "plant_parameters": {},
            "calibration": {"version": 3, "fmu_sha256": "x", "motor_factor": 1.2095,
                            "balance_factors": [0.94, 1.05, 0.93, 0.98, 0.95, 1.17], "seconds": 2.6}}
    rows = [{**base, "config": "cortical", "seed": 1,
             "gain": {"multiplier": 1.25, "mode": "auto", "confirmed": False, "seconds": 21.4}},
            {**base, "config": "spinal", "seed": 1, "gain": {"multiplier": 1.0, "mode": "fixed"}}]
    lines = seed_table(rows).splitlines()
    assert lines[1] == ("calibration: algorithm 3; motor factor 1.2095; torque balance 0.940, 1.050, 0.930, "
                        "0.980, 0.950, 1.170; computed in 2.6 s")
    assert lines[-2].endswith("| 1.25 (auto, not confirmed, 21 s) |") and lines[-1].endswith("| 1 |")


def test_a_configuration_given_as_a_file_runs_under_its_own_name(tmp_path):
    overlay = tmp_path / "mine.toml"
    overlay.write_text('base = "static"\nname = "static_mine"\n[plant]\nlegacy_forearm_velocity = true\n')
    short = TrialSpec(protocol_overrides=SHORT, figures=False, progress=False)
    summaries = run_sweep([str(overlay)], [1], tmp_path / "sweep", spec=short, workers=1)
    assert [(s["config"], s["seed"]) for s in summaries] == [("static_mine", 1)]
    assert (trial_dir(tmp_path / "sweep", "static_mine", 1) / DONE_FILE).is_file()
    clash = tmp_path / "clash.toml"
    clash.write_text('base = "static"\nname = "static"\n')
    with pytest.raises(ValueError, match="named 'static', like a shipped one"):
        run_sweep([str(clash)], [1], tmp_path / "sweep2", spec=short, workers=1)


def test_run_tasks_keeps_going_past_a_failed_task(tmp_path):
    from dataclasses import asdict

    from cosim.study.direction_fields import condition_task
    from cosim.study.sweep import Task, run_tasks

    fields = asdict(load_protocol(fields_grid_points=2, fields_duration_s=0.1))

    def task(key, sites):
        out = tmp_path / f"{key}.json"
        return Task(key, condition_task, ("static", sites, str(out), fields, None, None, 1), out)

    tasks = [task("rest", ()), task("bad", (7,)), task("s1", (1,))]
    outcome = run_tasks(tasks, workers=2, progress=False)
    assert sorted(outcome.ran) == ["rest", "s1"] and list(outcome.failed) == ["bad"]
    assert "distinct integers in 0..5" in outcome.failed["bad"]
    assert outcome.results["s1"]["sites"] == [1] and (tmp_path / "s1.json").is_file()
    again = run_tasks(tasks[::2], progress=False)          # finished: read back, no cluster
    assert again.ran == [] and sorted(again.skipped) == ["rest", "s1"]
    with pytest.raises(ValueError, match="unique"):
        run_tasks([tasks[0], tasks[0]], progress=False)


def test_workers_must_be_at_least_one(tmp_path):
    from cosim.study.sweep import Task, run_tasks

    task = Task("t", dict, (), tmp_path / "t.json")
    for workers in (0, -1):
        with pytest.raises(ValueError, match="workers must be an integer >= 1"):
            run_tasks([task], workers=workers, progress=False)


def _worker_settings() -> dict:
    import dask

    return {key: dask.config.get(key) for key in LOCAL_CLUSTER_CONFIG}


def test_the_local_cluster_runs_with_its_settings_and_leaves_the_callers(tmp_path):
    """The workers of the local cluster have the dashboard's samplers slowed down (the profiler
    off); the caller's Dask settings are as they were afterwards."""
    import dask

    from cosim.study.sweep import Task, run_tasks

    before = {key: dask.config.get(key) for key in LOCAL_CLUSTER_CONFIG}
    outcome = run_tasks([Task("settings", _worker_settings, (), tmp_path / "settings.json")],
                        workers=1, progress=False)
    assert outcome.results["settings"] == LOCAL_CLUSTER_CONFIG != before
    assert {key: dask.config.get(key) for key in LOCAL_CLUSTER_CONFIG} == before


def test_the_local_workers_log_no_heartbeat_errors_while_the_cluster_closes():
    """dask/distributed#7105: a heartbeat meeting the closed scheduler logs an ERROR traceback
    at the end of a sweep that succeeded; before closing, their heartbeat logger is silenced."""
    import logging

    from dask.distributed import Client, LocalCluster

    from cosim.study.sweep import _quiet_closing_workers

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster, \
            Client(cluster) as client:
        def level():
            return logging.getLogger("distributed.worker").getEffectiveLevel()

        assert list(client.run(level).values()) != [logging.CRITICAL]
        _quiet_closing_workers(client)
        assert list(client.run(level).values()) == [logging.CRITICAL]


def _worker_start() -> dict:
    """What a local worker has before its task imports anything."""
    import os
    import sys

    return {"numba_set_up": "numba.np.arraymath" in sys.modules,   # loaded by numba's first dispatch
            "trial_imported": "cosim.core.simulation" in sys.modules,
            "parent": os.getppid(), "marker": os.environ.get("COSIM_TEST_MARKER"),
            "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS"), "hash_seed": os.environ.get("PYTHONHASHSEED")}


@pytest.mark.skipif("forkserver" not in __import__("multiprocessing").get_all_start_methods(),
                    reason="no forkserver on this platform: the workers are spawned")
def test_local_workers_are_forked_with_the_trials_modules_loaded_and_the_callers_environment(tmp_path, monkeypatch):
    """The workers come from the forkserver (not this process), which imported the trial's modules
    and set up numba before forking them; a variable the caller sets after the server started
    still reaches them; BLAS threads and the hash seed are those Dask gives a spawned worker."""
    import os

    from cosim.study.sweep import Task, run_tasks, start_worker_forkserver

    assert start_worker_forkserver() == "forkserver"
    monkeypatch.setenv("COSIM_TEST_MARKER", "set after the server started")
    tasks = [Task(f"start{k}", _worker_start, (), tmp_path / f"start{k}.json") for k in range(2)]
    outcome = run_tasks(tasks, workers=2, progress=False)
    for start in outcome.results.values():
        assert start["numba_set_up"] and start["trial_imported"]
        assert start["parent"] != os.getpid()
        assert start["marker"] == "set after the server started"
        assert start["blas_threads"] == os.environ.get("OPENBLAS_NUM_THREADS", "1")
        assert start["hash_seed"] == os.environ.get("PYTHONHASHSEED", "6640")


def test_local_workers_are_spawned_where_there_is_no_forkserver(tmp_path, monkeypatch):
    """Without a forkserver (Windows) the workers are spawned by Dask, fresh interpreters that
    import what their task needs."""
    import multiprocessing

    from cosim.study.sweep import Task, run_tasks, start_worker_forkserver

    monkeypatch.setattr(multiprocessing, "get_all_start_methods", lambda: ["spawn"])
    assert start_worker_forkserver() == "spawn"
    outcome = run_tasks([Task("start", _worker_start, (), tmp_path / "start.json")], workers=1, progress=False)
    assert not outcome.results["start"]["numba_set_up"]
    assert not outcome.results["start"]["trial_imported"]


def _die() -> dict:
    import os

    os._exit(3)   # as a crashing FMU takes its worker down


def test_a_task_whose_worker_dies_fails_alone_and_the_others_finish(tmp_path):
    """A worker that dies (a crash in C) is replaced by its nanny (forked again, or spawned): the
    task that killed it fails after Dask's retries, the others run to the end."""
    from cosim.study.sweep import Task, run_tasks

    tasks = [Task("dies", _die, (), tmp_path / "dies.json")]
    tasks += [Task(f"start{k}", _worker_start, (), tmp_path / f"start{k}.json") for k in range(3)]
    outcome = run_tasks(tasks, workers=2, progress=False)
    assert list(outcome.failed) == ["dies"] and "KilledWorker" in outcome.failed["dies"]
    assert sorted(outcome.ran) == ["start0", "start1", "start2"]


def _sleep(seconds: float) -> dict:
    import time

    time.sleep(seconds)
    return {"slept": seconds}


def test_results_come_in_the_order_of_the_tasks_not_the_order_they_finished_in(tmp_path):
    """The first task finishes last; the results, the tasks run and the failures still follow the
    task list (a report made of them reads the same every time)."""
    from cosim.study.sweep import Task, run_tasks

    tasks = [Task(f"t{k}", _sleep, (seconds,), tmp_path / f"t{k}.json")
             for k, seconds in enumerate([1.0, 0.0, 0.0])]
    outcome = run_tasks(tasks, workers=2, progress=False)
    assert list(outcome.results) == ["t0", "t1", "t2"] == outcome.ran
