"""Benchmark: whole ``cosim`` commands as a user runs them, each in a process of its own.

    python benchmarks/bench_commands.py run   [--repeat 5] [--baseline DIR]
    python benchmarks/bench_commands.py sweep [--seeds 4] [--rounds 3] [--baseline DIR]

``run``: ``cosim run --config spinal --seed 1 --no-progress`` (a full trial: training, center-out,
run.h5 packed, three figures) from the start of the process to its exit; prints every time, the
best and the median, and the peak memory of the runs.

``sweep``: ``cosim sweep --configs spinal --seeds N --no-run-files --no-figures`` on 1 and on 2
workers, alternately, ``--rounds`` times; prints the times and the speed-up of 2 workers over 1
(median over median, and best over best). A round's two sweeps run back to back, so a slower
spell of the machine weighs on both.

``--baseline DIR``: another checkout of the project (e.g. ``git worktree add /tmp/base REV``),
timed in alternation with this one in the same run: before and after on the same machine at the
same time, as the issue asks (this machine's speed drifts by 10 % over an hour). Each checkout runs
``python -m cosim.cli`` with its own folder first on ``PYTHONPATH`` and builds its own FMU if it
has none.

Targets (issue 15): ``cosim run`` <= 3.5 s; a 4-seed sweep >= 1.8x faster on 2 workers than on 1.
"""
from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]


def cosim(checkout: Path, *args: str) -> float:
    """Run ``cosim ARGS`` from ``checkout`` in a new process; its wall time (s). Fails loudly."""
    env = {**os.environ, "PYTHONPATH": str(checkout), "OPENBLAS_NUM_THREADS": "1"}
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "cosim.cli", *args], cwd=checkout, env=env,
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"cosim {' '.join(args)} in {checkout} failed ({done.returncode}): "
                         f"{done.stderr.strip()[-2000:]}")
    return seconds


def checkouts(baseline: str | None) -> dict[str, Path]:
    found = {"this": HERE}
    if baseline is not None:
        path = Path(baseline).resolve()
        if not (path / "cosim" / "cli.py").is_file():
            raise SystemExit(f"--baseline {baseline}: not a checkout of this project (no cosim/cli.py)")
        found = {"baseline": path, **found}
    return found


def summary(times: list[float]) -> str:
    listed = " ".join(f"{t:.2f}" for t in times)
    return f"{listed} s (best {min(times):.2f}, median {statistics.median(times):.2f})"


def bench_run(args, scratch: Path) -> None:
    timed = checkouts(args.baseline)
    times: dict[str, list[float]] = {name: [] for name in timed}
    for _ in range(args.repeat):
        for name, checkout in timed.items():
            out = scratch / f"run_{name}"
            shutil.rmtree(out, ignore_errors=True)
            times[name].append(cosim(checkout, "run", "--config", "spinal", "--seed", "1",
                                     "--out", str(out), "--no-progress"))
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    for name, values in times.items():
        print(f"cosim run, full trial, whole process ({name}): {summary(values)}")
    print(f"peak memory of one process: {peak:.0f} MB (target: <= 3.5 s per run)")


def bench_sweep(args, scratch: Path) -> None:
    timed = checkouts(args.baseline)
    times = {(name, w): [] for name in timed for w in (1, 2)}
    for _ in range(args.rounds):
        for name, checkout in timed.items():
            for workers in (1, 2):
                out = scratch / f"sweep_{name}_{workers}"
                shutil.rmtree(out, ignore_errors=True)
                times[name, workers].append(cosim(
                    checkout, "sweep", "--configs", "spinal", "--seeds", str(args.seeds),
                    "--workers", str(workers), "--no-run-files", "--no-figures", "--out", str(out),
                    "--no-progress"))
    for name in timed:
        one, two = times[name, 1], times[name, 2]
        print(f"cosim sweep, {args.seeds} seeds ({name}): 1 worker {summary(one)}; "
              f"2 workers {summary(two)}")
        print(f"  speed-up of 2 workers: {statistics.median(one) / statistics.median(two):.2f}x "
              f"(medians), {min(one) / min(two):.2f}x (bests); rounds "
              + ", ".join(f"{a / b:.2f}x" for a, b in zip(one, two)) + " (target: >= 1.8x)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", help="time cosim run of a full trial")
    run.add_argument("--repeat", type=int, default=5)
    sweep = commands.add_parser("sweep", help="time cosim sweep on 1 and 2 workers")
    sweep.add_argument("--seeds", type=int, default=4)
    sweep.add_argument("--rounds", type=int, default=3)
    for command in (run, sweep):
        command.add_argument("--baseline", help="another checkout, timed in alternation with this one")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench_commands_") as scratch:
        (bench_run if args.command == "run" else bench_sweep)(args, Path(scratch))


if __name__ == "__main__":
    main()
