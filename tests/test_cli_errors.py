"""Every mistake a user can type ends in one line on stderr, a non-zero exit and no traceback.

Most rows run ``cosim.cli.main`` in this process (an exception escaping it would be the
traceback a user sees, and fails the test); the last tests run ``python -m cosim.cli`` in a
subprocess to cover the real entry point and the closed-pipe case.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from cosim.cli import main
from plant_fmu.build import ensure_fmu

ROOT = Path(__file__).resolve().parents[1]
SHORT = ["--train-targets", "1", "--presentation-s", "1", "--center-out-reps", "0"]


def broken_fmus(folder: Path) -> dict[str, Path]:
    """Third-party FMUs broken in four ways: not a zip, no model description, unreadable XML,
    a shared library that does not load."""
    folder.mkdir(exist_ok=True)
    fmus = {name: folder / f"{name}.fmu" for name in ("text", "no_description", "bad_xml",
                                                        "bad_binary")}
    fmus["text"].write_text("not an FMU")
    with zipfile.ZipFile(fmus["no_description"], "w") as archive:
        archive.writestr("readme.txt", "nothing here")
    with zipfile.ZipFile(ensure_fmu()) as source:
        for name, edit in (("bad_xml", lambda item, data: b"<fmiModelDescription"
                            if item == "modelDescription.xml" else data),
                           ("bad_binary", lambda item, data: b"garbage"
                            if item.endswith(".so") else data)):
            with zipfile.ZipFile(fmus[name], "w") as target:
                for item in source.namelist():
                    target.writestr(item, edit(item, source.read(item)))
    return fmus


def _rows():
    """(id, argv builder(tmp) -> argv, substrings the message must hold, ones it must not)."""
    def in_file(tmp):
        (tmp / "a_file").write_text("x")
        return tmp / "a_file"

    def holding_run(tmp):
        (tmp / "old").mkdir()
        (tmp / "old" / "summary.json").write_text("{}")
        return tmp / "old"

    rows = [
        ("run --out FILE", lambda t: ["run", "--out", in_file(t)], ["is a file, not a folder"], []),
        ("run --out FILE/sub", lambda t: ["run", "--out", in_file(t) / "sub"],
         ["lies inside the file"], []),
        ("sweep --out FILE/sub", lambda t: ["sweep", "--out", in_file(t) / "sub"],
         ["lies inside the file"], []),
        ("paper --out FILE", lambda t: ["paper", "--out", in_file(t)], ["is a file"], []),
        ("demo --out FILE", lambda t: ["demo", "--out", in_file(t)], ["is a file"], []),
        ("run into a folder holding a run", lambda t: ["run", "--out", holding_run(t)],
         ["already holds a run", "--resume", "--overwrite"], []),
        ("run --resume --overwrite", lambda t: ["run", "--resume", "--overwrite"],
         ["not allowed with argument"], []),
        ("run --seed abc", lambda t: ["run", "--seed", "abc"], ["--seed", "'abc' is not an integer"],
         ["_positive_int", "count value"]),
        ("run --seed -1", lambda t: ["run", "--seed", "-1"], ["--seed", "must be >= 0"], []),
        ("run --train-targets x", lambda t: ["run", "--train-targets", "x"], ["--train-targets"], []),
        ("sweep --seeds abc", lambda t: ["sweep", "--seeds", "abc"], ["--seeds", "not a seed"], []),
        ("sweep --seeds 5-1", lambda t: ["sweep", "--seeds", "5-1"], ["range '5-1' is empty"], []),
        ("sweep --seeds 0", lambda t: ["sweep", "--seeds", "0"], ["first 0 seeds, none"], []),
        ("sweep --workers 0", lambda t: ["sweep", "--workers", "0"], ["--workers", ">= 1"], []),
        ("sweep --workers -1", lambda t: ["sweep", "--workers", "-1"], ["--workers"], []),
        ("paper --workers 0", lambda t: ["paper", "--workers", "0"], ["--workers", ">= 1"], []),
        ("paper --seeds 5-1", lambda t: ["paper", "--seeds", "5-1"], ["range '5-1' is empty"], []),
        ("run --config unknown", lambda t: ["run", "--config", "nosuch"],
         ["unknown configuration 'nosuch'"], []),
        ("info --config unknown", lambda t: ["info", "--config", "nosuch"],
         ["unknown configuration"], []),
        ("run --protocol missing", lambda t: ["run", "--protocol", t / "none.toml"], ["none.toml"], []),
        ("unknown command", lambda t: ["frobnicate"], ["invalid choice"], []),
    ]
    for name, hint in (("text", "not an FMU (zip) archive"), ("no_description", "no modelDescription.xml"),
                       ("bad_xml", "modelDescription.xml: cannot be read"),
                       ("bad_binary", "cannot load its binary")):
        rows.append((f"run --plant third-party FMU ({name})",
                     lambda t, name=name: ["run", "--plant", broken_fmus(t / "fmus")[name],
                                           "--out", t / "results", *SHORT],
                     [hint], ["build-fmu", "arm6-fmu-", "Traceback"]))
    return rows


ROWS = _rows()


@pytest.mark.parametrize("build, expected, forbidden", [row[1:] for row in ROWS],
                         ids=[row[0] for row in ROWS])
def test_a_user_error_is_one_line(build, expected, forbidden, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)      # default results folders land in the test's own folder
    argv = [str(a) for a in build(tmp_path)]
    try:
        status = main(argv)
    except SystemExit as exit_:       # argparse's usage errors
        status = exit_.code
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert status not in (0, None), captured
    assert len(lines) == 1, captured.err
    for text in expected:
        assert text in lines[0], lines[0]
    for text in forbidden:
        assert text not in lines[0], lines[0]
    assert lines[0].startswith("cosim"), lines[0]
    assert not (tmp_path / "results").exists()       # a failed run leaves no folder behind


def test_the_hint_for_our_own_fmu_is_to_rebuild_it():
    from cosim.core.plant import _fmu_hint

    assert "cosim build-fmu --force" in _fmu_hint(ensure_fmu())
    assert "build-fmu" not in _fmu_hint(Path("elsewhere/arm6.fmu"))


def cosim(*args, **kwargs):
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    return subprocess.Popen([sys.executable, "-m", "cosim.cli", *map(str, args)], cwd=ROOT,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kwargs)


def test_the_entry_point_reports_in_one_line_without_traceback(tmp_path):
    fmu = broken_fmus(tmp_path / "fmus")["bad_binary"]
    for argv in (["sweep", "--seeds", "abc"],
                 ["run", "--plant", fmu, "--out", tmp_path / "results", *SHORT]):
        process = cosim(*argv)
        out, err = process.communicate(timeout=120)
        assert process.returncode == 2, err
        assert len(err.decode().strip().splitlines()) == 1 and b"Traceback" not in err, err
    assert not (tmp_path / "results").exists()


def test_a_closed_pipe_ends_quietly():
    """``cosim info --json | head``: the reader closes the pipe before cosim writes."""
    process = cosim("info", "--config", "synergistic", "--json")
    process.stdout.close()
    err = process.stderr.read()
    assert process.wait(timeout=60) == 141 and err == b"", err


def test_ctrl_c_ends_a_run_in_one_line_and_resume_finishes_it(tmp_path):
    """SIGINT (Ctrl-C) during the simulation: one line naming --resume, status 130, no packed
    copy left behind; --resume then completes the run."""
    import signal
    import time

    out = tmp_path / "run"
    process = cosim("run", "--out", out, "--no-progress", "--train-targets", "4", "--presentation-s", "20")
    deadline = time.monotonic() + 120
    while not (out / "run.h5").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 130, err
    lines = err.decode().strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cosim run: stopped by SIGINT at t = "), err
    assert "checkpoint at t = " in lines[0] and lines[0].endswith("--presentation-s 20 --resume"), err
    assert not (out / "run.h5.packing").exists()
    resumed = cosim("run", "--out", out, "--no-progress", "--train-targets", "4", "--presentation-s", "20",
                    "--resume")
    _, err = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, err
    assert (out / "summary.json").exists() and not (out / "checkpoint.npz").exists()


def test_the_entry_point_exits_with_the_status_and_all_its_output():
    """console_main skips the interpreter's teardown: stdout is flushed first (a pipe gets the
    whole JSON), and the status is the command's."""
    process = cosim("info", "--config", "spinal", "--json")
    out, err = process.communicate(timeout=60)
    assert process.returncode == 0, err
    assert json.loads(out)["config"] == "spinal"


def test_the_entry_point_runs_the_exit_functions_and_waits_for_threads(tmp_path):
    """What a normal exit does that matters is still done: the atexit functions run (with the
    status kept), and a thread that is not a daemon is waited for (then the exit is the normal
    one)."""
    registered, threaded = tmp_path / "atexit", tmp_path / "thread"
    commands = {
        "with_exit_function": (f"atexit.register(lambda: open({str(registered)!r}, 'w').write('ran'))\n"
                               f"    return 3", registered, 3),
        "with_thread": (f"threading.Thread(target=lambda: (time.sleep(0.5), "
                        f"open({str(threaded)!r}, 'w').write('ran'))).start()\n"
                        f"    return 4", threaded, 4),
    }
    for name, (body, marker, status) in commands.items():
        code = (f"import atexit, threading, time, cosim.cli as cli\n"
                f"def {name}():\n    {body}\n"
                f"cli.main = {name}\n"
                f"cli.console_main()\n")
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
        assert done.returncode == status, done.stderr
        assert marker.read_text() == "ran", name
