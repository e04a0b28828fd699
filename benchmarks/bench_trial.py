"""Benchmark: one full trial of the paper's protocol (1,120 simulated s) for one configuration.

Prints the wall time, the real-time factor and the split per 10 ms exchange: the compiled loop
(``cosim.core.loop._exchange_blocks``: brain kernel and FMU calls together), the noise draws
(``Network.noise_blocks``), recording (``RunWriter.append_blocks`` and the flushes, as often as
``cosim run`` makes them: every 20 simulated s if 2 s of wall time have passed; rows and
weights sampled as the protocol's ``[record]`` says, as ``cosim run`` does, without compression) and the rest
(the Python around the compiled calls, S_P switching). The compiled loop's share is then split by
timing its two halves alone in the same process: the brain kernel (``kernel.step_block`` over the
same number of blocks, noise on) and the plant (``fmi_exchange`` + ``fmi_record``, the α walking).

    python benchmarks/bench_trial.py [--config spinal] [--seed 1] [--seconds 1120]
                                     [--plasticity-interval 0.010] [--no-helper-threads]

The noise is drawn and the full row buffers are written in threads of their own, beside the
simulation (``Network(noise_ahead=True)``, ``RunWriter(background=True)``: what ``cosim run``
does, on a second core); ``--no-helper-threads`` times it all in one thread.

Target (issue 15): >= 450x real time for configuration 1 (<= 2.49 s wall).
"""
from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import numpy as np
from numba import njit

import cosim.core.loop as loop_module
from brain import Network, kernel, load_config
from brain.config import with_overrides
from cosim.core.fmi_compiled import fmi_exchange, fmi_record
from cosim.core.loop import ClosedLoop
from cosim.core.plant import Plant
from cosim.core.protocols import build_schedule, load_protocol
from cosim.core.record import RunWriter
from cosim.core.simulation import FlushClock
from cosim.core.trial_setup import START_POSE, loop_config, target_patterns


class Timed:
    """Wrap a callable, accumulating its wall time."""

    def __init__(self, method):
        self.method, self.seconds = method, 0.0

    def __call__(self, *args, **kwargs):
        start = time.perf_counter()
        result = self.method(*args, **kwargs)
        self.seconds += time.perf_counter() - start
        return result


# not cached: numba's cache would not see a change in the kernel or FMI calls they inline
@njit
def _brain_alone(ints, floats, ih, fh, noise, afferents, n):
    for k in range(n):
        kernel.step_block(ints, floats, ih, fh, noise[k % noise.shape[0]], afferents)


@njit
def _plant_alone(fmi_ints, fmi_vrs, fmi_floats, alphas, h):
    t = 0.0
    for k in range(alphas.shape[0]):
        if fmi_exchange(fmi_ints, fmi_vrs, fmi_floats, alphas[k], t, h) or fmi_record(fmi_ints, fmi_vrs, fmi_floats):
            return -1.0
        t += h
    return t


def split_of_the_compiled_loop(cfg, seed: int, n: int, plant_parameters) -> tuple[float, float]:
    """Seconds per exchange of the brain kernel alone and of the plant alone (best of 3)."""
    net = Network(cfg, seed=seed)
    noise = np.random.default_rng(seed).standard_normal((100, *net.noise_blocks()[0].shape[1:]))
    afferents = np.full(18, 0.2)
    _brain_alone(*net.kernel_arrays(), noise, afferents, 10)
    brain = math.inf
    for _ in range(3):
        start = time.perf_counter()
        _brain_alone(*net.kernel_arrays(), noise, afferents, n)
        brain = min(brain, (time.perf_counter() - start) / n)
    rng = np.random.default_rng(seed)
    alphas = np.clip(0.15 + 0.01 * np.cumsum(rng.normal(0.0, 1.0, (n, 6)), axis=0), 0.0, 0.5)
    plant = math.inf
    for _ in range(3):
        with Plant(start_pose=START_POSE, parameters=plant_parameters) as p:
            start = time.perf_counter()
            _plant_alone(*p.fmi_arrays, alphas, 0.01)
            plant = min(plant, (time.perf_counter() - start) / n)
    return brain, plant


def trial_split(config: str = "spinal", seed: int = 1, seconds: float | None = None,
                plasticity_interval: float | None = None, threads: bool = True) -> dict:
    """Run one trial (the protocol, or its first ``seconds``) as ``cosim run`` does and return its
    wall time and the split per exchange (s): ``compiled loop``, ``noise``, ``recording``,
    ``master loop, rest``, and the compiled loop's parts timed alone (``brain kernel``, ``plant``)."""
    overrides = {} if plasticity_interval is None else {"timing__plasticity_interval": plasticity_interval}
    protocol = load_protocol()
    cfg = loop_config(with_overrides(load_config(config), **overrides))
    parameters = cfg.values.get("plant", {})
    plant = Plant(start_pose=START_POSE, parameters=parameters)
    net = Network(cfg, seed=seed, noise_ahead=threads)
    schedule = build_schedule(protocol, np.random.default_rng([seed, 0x7A46E7]))
    patterns = target_patterns(net, schedule, plant)
    # compile (or load from numba's cache) outside the timed region: one exchange, then undone
    state, plant_state = net.get_state(), plant.get_state()
    ClosedLoop(plant, net).run(1)
    net.set_state(state)
    plant.set_state(plant_state)

    budget = seconds if seconds is not None else protocol.duration_s
    with tempfile.TemporaryDirectory() as tmp:
        writer = RunWriter(Path(tmp) / "run.h5", meta={"bench": True},
                           unit_names=list(net.unit_names),
                           weight_names=[f"w{i}" for i in range(net.plastic_weights.size)],
                           plant_signal_names=list(plant.RECORDED_OUTPUT_NAMES),
                           sample_every=protocol.sample_every, block_dt=net.block_dt,
                           weights_every=max(1, round(protocol.weights_every_s / net.block_dt)),
                           background=threads)
        timers = {"compiled loop": Timed(loop_module._exchange_blocks), "noise": Timed(net.noise_blocks),
                  "recording": Timed(writer.append_blocks)}
        loop_module._exchange_blocks = timers["compiled loop"]
        net.noise_blocks, writer.append_blocks = timers["noise"], timers["recording"]
        loop = ClosedLoop(plant, net, writer)
        flush = Timed(writer.flush)
        clock = FlushClock(protocol.checkpoint_every_wall_s)   # flushes as cosim run makes them
        simulated = 0.0
        start = time.perf_counter()
        try:
            for pres in schedule:
                if simulated >= budget - 1e-9:
                    break
                if pres.phase != "train":
                    net.set_noise(False)
                net.set_sp_target(patterns[pres.target_xy])
                chunk_s = min(pres.duration_s, budget - simulated)
                n_blocks = round(chunk_s / net.block_dt)
                for _ in range(math.ceil(n_blocks / 2000)):
                    chunk = min(2000, n_blocks)
                    loop.run(chunk, target_xy=pres.target_xy, sp=patterns[pres.target_xy])
                    n_blocks -= chunk
                    if clock.due():
                        flush()
                        clock.mark()
                simulated += chunk_s
            wall = time.perf_counter() - start
        finally:
            loop_module._exchange_blocks = timers["compiled loop"].method
        writer.close()
    plant.close()

    exchanges = simulated / net.block_dt
    timers["recording"].seconds += flush.seconds
    split = {name: timer.seconds / exchanges for name, timer in timers.items()}
    split["master loop, rest"] = wall / exchanges - sum(split.values())
    split["brain kernel"], split["plant"] = split_of_the_compiled_loop(cfg, seed, 20000, parameters)
    return {"config": config, "seed": seed, "simulated_s": simulated, "wall_s": wall, "exchanges": exchanges,
            "plasticity_interval": cfg.values["timing"]["plasticity_interval"], "threads": threads,
            "per_exchange": split}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="spinal")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--seconds", type=float, default=None,
                        help="simulate only this long (default: the whole protocol)")
    parser.add_argument("--plasticity-interval", type=float, default=None,
                        help="override the configuration's timing.plasticity_interval [s] (e.g. 0.010)")
    parser.add_argument("--no-helper-threads", action="store_true",
                        help="draw the noise and write the rows in the simulation's thread (as the study "
                             "runners' workers do; default: in threads of their own, as cosim run does)")
    args = parser.parse_args()
    r = trial_split(args.config, args.seed, args.seconds, args.plasticity_interval,
                    threads=not args.no_helper_threads)
    simulated, wall, split, exchanges = r["simulated_s"], r["wall_s"], r["per_exchange"], r["exchanges"]
    print(f"configuration {args.config}, seed {args.seed}, plasticity interval {1e3 * r['plasticity_interval']:g} ms: "
          f"{'helper threads, ' if r['threads'] else 'one thread, '}"
          f"{simulated:.0f} simulated s in {wall:.2f} s wall = {simulated / wall:.0f}x real time "
          f"({1e3 * wall / simulated:.2f} ms per simulated s)")
    for name in ("compiled loop", "noise", "recording", "master loop, rest"):
        seconds = split[name] * exchanges
        print(f"  {name:<18s} {seconds:6.2f} s  {1e6 * split[name]:6.1f} us/exchange"
              f"  {100 * seconds / wall:5.1f} %")
    print(f"  its parts, each timed alone on inputs of its own: brain kernel {1e6 * split['brain kernel']:.1f} us, "
          f"plant (set, doStep, get, record) {1e6 * split['plant']:.1f} us; together "
          f"{1e6 * (split['brain kernel'] + split['plant']):.1f} us, "
          f"against {1e6 * split['compiled loop']:.1f} us per exchange in the loop")

if __name__ == "__main__":
    main()
