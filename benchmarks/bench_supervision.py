"""Benchmark: the cost of running a trial in a supervised child (``cosim.core.plant_watch``).

    python benchmarks/bench_supervision.py [--pairs 3] [--config spinal] [--short]

Each pair runs the same trial (the paper's protocol, or with ``--short`` 2 training targets of
5 s and one center-out round: the size of a ``cosim tune`` evaluation) once supervised and once
in-process (``supervise=False``), alternating which goes first, in this one process (compiled
kernels warm after a first, unmeasured trial), without figures or progress bar, each into a
fresh folder. ``COSIM_SUPERVISE=1`` is set: the project's own plants are not supervised by
default (``cosim.core.plant_watch.supervision_enabled``), other FMUs are. Printed: every wall
time, the means, and the overhead in per cent; the last line ``supervision overhead: X.X % (mean
of N pairs)``.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ["COSIM_SUPERVISE"] = "1"     # the default plant is otherwise run in-process

from cosim.core.trial_spec import TrialSpec  # noqa: E402
from cosim.trial import run_trial  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=3)
    parser.add_argument("--config", default="spinal")
    parser.add_argument("--short", action="store_true", help="a tune-sized trial instead of the paper's")
    args = parser.parse_args()
    overrides = ({"training_targets": 2, "training_presentation_s": 5.0, "center_out_repetitions": 1}
                 if args.short else {})
    spec = TrialSpec(config=args.config, protocol_overrides=overrides, progress=False, figures=False)
    with tempfile.TemporaryDirectory() as tmp:
        count = iter(range(10 ** 6))

        def trial(supervise: bool) -> float:
            start = time.perf_counter()
            run_trial(spec, Path(tmp) / f"t{next(count)}", supervise=supervise, helper_threads=False)
            return time.perf_counter() - start

        trial(False)        # compile / load the kernels once
        walls = {True: [], False: []}
        for i in range(args.pairs):
            for supervise in ((True, False) if i % 2 == 0 else (False, True)):
                walls[supervise].append(trial(supervise))
                print(f"pair {i + 1}: {'supervised' if supervise else 'in-process'} "
                      f"{walls[supervise][-1]:.3f} s", flush=True)
    on, off = statistics.mean(walls[True]), statistics.mean(walls[False])
    print(f"supervised {on:.3f} s, in-process {off:.3f} s ({'short' if args.short else 'full'} "
          f"{args.config} trial)")
    print(f"supervision overhead: {100 * (on - off) / off:.1f} % (mean of {args.pairs} pairs)")


if __name__ == "__main__":
    main()
