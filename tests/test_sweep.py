"""Seeds x configurations on a 2-worker Dask local cluster, and resume after a partial sweep."""
import json

import pytest

from cosim.protocols import load_protocol
from cosim.sweep import parse_seeds, run_sweep, seed_table, trial_dir

SHORT = dict(training_targets=1, training_presentation_s=2.0, center_out_repetitions=1,
             center_out_hold_s=0.5)


def test_parse_seeds():
    assert parse_seeds("1-3") == [1, 2, 3]
    assert parse_seeds("4,2,2") == [2, 4]
    assert parse_seeds("5") == [1, 2, 3, 4, 5]
    with pytest.raises(ValueError):
        parse_seeds("3-1")


def test_sweep_on_local_cluster_and_resume(tmp_path):
    protocol = load_protocol(**SHORT)
    out = tmp_path / "sweep"
    first = run_sweep(["static"], [1], out, protocol=protocol, workers=2, figures=False,
                      progress=False)
    assert [(s["config"], s["seed"]) for s in first] == [("static", 1)]
    marker = trial_dir(out, "static", 1) / "summary.json"
    stamp = marker.stat().st_mtime_ns
    # a killed trial leaves a folder without summary.json: it must be rerun from scratch
    killed = trial_dir(out, "spinal", 2)
    killed.mkdir(parents=True)
    (killed / "run.h5").write_bytes(b"partial")
    both = run_sweep(["static", "spinal"], [1, 2], out, protocol=protocol, workers=2,
                     figures=False, progress=False, keep_run_files=False)
    assert sorted((s["config"], s["seed"]) for s in both) == [
        ("spinal", 1), ("spinal", 2), ("static", 1), ("static", 2)]
    assert marker.stat().st_mtime_ns == stamp          # finished trial skipped, not rerun
    assert not (killed / "run.h5").exists()             # run files removed on request
    summary = json.loads((killed / "summary.json").read_text())
    assert summary["seed"] == 2 and summary["simulated_s"] == pytest.approx(2 + 8)
    table = seed_table(both)
    assert "| spinal | 2 |" in table and "| static | 2 |" in table


def test_run_tasks_keeps_going_past_a_failed_task(tmp_path):
    from dataclasses import asdict

    from cosim.direction_fields import condition_task
    from cosim.sweep import Task, run_tasks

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
