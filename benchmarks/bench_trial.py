"""Benchmark: one full trial of the paper's protocol (1,120 simulated s) for one configuration.

Prints the wall time, the real-time factor and the split between plant + exchange (FMU calls
through fmpy), brain (``Network.step_block``), recording (``RunWriter``) and the rest (master
loop, S_P switching, flushes). The split is measured by timing each component's calls inside the
same run, so the parts add up to the total.

    python benchmarks/bench_trial.py [--config spinal] [--seed 1] [--seconds 1120]

Target (issue 4): >= 100x real time on one core for configuration 1 (<= 11.2 s wall).
"""
from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from brain import Network, load_config
from cosim.core.experiment import START_POSE, loop_config, target_patterns
from cosim.core.loop import ClosedLoop
from cosim.core.plant import Plant
from cosim.core.protocols import build_schedule, load_protocol
from cosim.core.record import RunWriter


class TimedPlant:
    """The plant as the loop sees it, with ``exchange`` timed (Plant has __slots__, so its bound
    methods cannot be replaced on the instance); everything else is delegated."""

    def __init__(self, plant, timer):
        self._plant, self.exchange = plant, timer

    def __getattr__(self, name):
        return getattr(self._plant, name)


class Timed:
    """Wrap a bound method, accumulating its wall time."""

    def __init__(self, method):
        self.method, self.seconds = method, 0.0

    def __call__(self, *args, **kwargs):
        start = time.perf_counter()
        result = self.method(*args, **kwargs)
        self.seconds += time.perf_counter() - start
        return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="spinal")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--seconds", type=float, default=None,
                        help="simulate only this long (default: the whole protocol)")
    args = parser.parse_args()

    protocol = load_protocol()
    cfg = loop_config(load_config(args.config))
    plant = Plant(start_pose=START_POSE, parameters=cfg.values.get("plant", {}))
    net = Network(cfg, seed=args.seed)
    schedule = build_schedule(protocol, np.random.default_rng([args.seed, 0x7A46E7]))
    patterns = target_patterns(net, schedule, plant)
    # warm the JIT outside the timed region (numba caches it on disk after the first run anyway)
    state = net.get_state()
    net.step_block(plant.afferents())
    net.set_state(state)

    budget = args.seconds if args.seconds is not None else protocol.duration_s
    with tempfile.TemporaryDirectory() as tmp:
        writer = RunWriter(Path(tmp) / "run.h5", meta={"bench": True},
                           unit_names=list(net.unit_names),
                           weight_names=[f"w{i}" for i in range(net.plastic_weights.size)],
                           plant_signal_names=list(plant.RECORDED_OUTPUT_NAMES))
        timers = {"plant + exchange": Timed(plant.exchange), "brain": Timed(net.step_block),
                  "recording": Timed(writer.append_block)}
        net.step_block, writer.append_block = timers["brain"], timers["recording"]
        loop = ClosedLoop(TimedPlant(plant, timers["plant + exchange"]), net, writer)
        flush = Timed(writer.flush)
        simulated = 0.0
        start = time.perf_counter()
        for pres in schedule:
            if simulated >= budget - 1e-9:
                break
            if pres.phase != "train":
                net.set_noise(False)
            net.set_sp_target(patterns[pres.target_xy])
            seconds = min(pres.duration_s, budget - simulated)
            n_blocks = round(seconds / net.block_dt)
            for _ in range(math.ceil(n_blocks / 2000)):
                chunk = min(2000, n_blocks)
                loop.run(chunk, target_xy=pres.target_xy, sp=patterns[pres.target_xy])
                n_blocks -= chunk
                flush()
            simulated += seconds
        wall = time.perf_counter() - start
        writer.close()
    plant.close()

    timers["recording"].seconds += flush.seconds
    print(f"configuration {args.config}, seed {args.seed}: {simulated:.0f} simulated s "
          f"in {wall:.2f} s wall = {simulated / wall:.0f}x real time "
          f"({1e3 * wall / simulated:.2f} ms per simulated s)")
    accounted = 0.0
    for name, timer in timers.items():
        accounted += timer.seconds
        print(f"  {name:<18s} {timer.seconds:6.2f} s  {1e6 * timer.seconds / (simulated / 0.01):6.1f} us/exchange"
              f"  {100 * timer.seconds / wall:5.1f} %")
    rest = wall - accounted
    print(f"  {'master loop, rest':<18s} {rest:6.2f} s  {1e6 * rest / (simulated / 0.01):6.1f} us/exchange"
          f"  {100 * rest / wall:5.1f} %")


if __name__ == "__main__":
    main()
