"""Benchmark: ``cosim tune`` throughput, evaluations per minute on 1 and on 2 workers.

    python benchmarks/bench_tune.py [--budget 40] [--reaches 4] [--presentation-s 20] [--rounds 1]

Each measurement is a whole ``cosim tune`` process (``--algorithm ga``, seed 1) over a 2-parameter
space of configuration 1 (M.beta, S_A.beta) with the shortened objective given, in a fresh folder;
1 and 2 workers alternate ``--rounds`` times. Printed: the wall time of each search, its
evaluations, evaluations per minute, and the 2-over-1 ratio. The wall time includes the local
cluster's start and the workers' first compile (numba's cache makes it a load), which a long
search pays once.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SPACE = """config = "spinal"
[objective]
reaches = {reaches}
presentation_s = {presentation_s}
center_out_rounds = 0
[[parameter]]
key = "M.beta"
low = 0.5
high = 4.0
log = true
[[parameter]]
key = "S_A.beta"
low = 1.0
high = 8.0
log = true
"""


def one_search(space: Path, out: Path, workers: int, budget: int) -> tuple[float, int]:
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "cosim.cli", "tune", str(space), "--out", str(out),
                           "--budget", str(budget), "--algorithm", "ga", "--workers", str(workers),
                           "--no-progress"], capture_output=True, text=True, check=True)
    wall = time.perf_counter() - started
    return wall, json.loads(done.stdout)["evaluations"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=int, default=40)
    parser.add_argument("--reaches", type=int, default=4)
    parser.add_argument("--presentation-s", type=float, default=20.0)
    parser.add_argument("--rounds", type=int, default=1)
    args = parser.parse_args()
    rates: dict[int, list[float]] = {1: [], 2: []}
    with tempfile.TemporaryDirectory() as tmp:
        space = Path(tmp) / "space.toml"
        space.write_text(SPACE.format(reaches=args.reaches, presentation_s=args.presentation_s))
        for r in range(args.rounds):
            for workers in (1, 2):
                wall, n = one_search(space, Path(tmp) / f"out{r}_{workers}", workers, args.budget)
                rates[workers].append(60 * n / wall)
                print(f"round {r + 1}, {workers} worker(s): {n} evaluations in {wall:.1f} s = "
                      f"{60 * n / wall:.1f} evaluations/min", flush=True)
    one, two = statistics.median(rates[1]), statistics.median(rates[2])
    print(f"objective: {args.reaches} reaches x {args.presentation_s:g} s; median evaluations/min: "
          f"1 worker {one:.1f}, 2 workers {two:.1f} ({two / one:.2f}x)")


if __name__ == "__main__":
    main()
