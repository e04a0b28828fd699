"""What lanes (issue 27: B trials per kernel call) could give at best: an upper bound, measured.

    python benchmarks/bench_lanes_floor.py [--config spinal] [--seconds S]

A lane kernel would run B trials of one configuration together, each lane with its own plant
instance, noise stream and results file. This script measures, on this machine:

1. one trial as the study runners' workers run it (``bench_trial.trial_split``, one thread): the
   cost per 10 ms exchange of the brain kernel, the plant (set, doStep, get, record), the noise
   draws, the recording and the Python around them;
2. the arithmetic floor of a lane kernel's three widest loops, on the configuration's own sizes
   and delays, with the lane index innermost (``(rows, B)`` arrays, B contiguous): the input sums
   (one multiply-add per synapse read and substep, from the activity history), eq:sig for every
   sigmoid unit and substep (``kernel._sigmoid_all``, the kernel's own exp), and the forward-Euler
   recursion of ``kernel._units``.

The bound counts, per lane-exchange, what lanes cannot share (the plant's C step, the lane's own
noise and recording) plus only that floor: the rest of the brain (log and ACT units, history
writes, filters, the plastic synapses) and the Python around the calls are taken as free. The
speed-up it prints is therefore more than a lane kernel could reach. Its last line:
``best B = N: at most X.XX× trials per core-second against B = 1``.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit, uint64

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_trial import trial_split  # noqa: E402

from brain import Network, kernel, load_config  # noqa: E402

LANES = (1, 2, 4, 8, 16)


@njit(boundscheck=False)
def _lane_sums(out, hist, src, dst, w, n_sub, lanes):
    """out[(dst_s + j) B + b] += w_s hist[(src_s + j) B + b]: the input sums of every synapse
    read over the substeps of one interval, for B lanes side by side (flat arrays)."""
    lanes, n_sub = uint64(lanes), uint64(n_sub)
    for s in range(uint64(src.size)):
        ws, r, d = w[s], uint64(src[s]) * lanes, uint64(dst[s]) * lanes
        for k in range(n_sub * lanes):
            out[d + k] += ws * hist[r + k]


@njit(error_model="numpy")
def _lane_euler(act, dt_rtau, target, kick):
    """x += dt/tau (target - x) + kick over the substeps (rows of ``target``), every unit of every
    lane in the inner loop: kernel._units' recursion on (substeps, units * B)."""
    for j in range(target.shape[0]):
        for u in range(act.size):
            x = act[u] + dt_rtau[u] * (target[j, u] - act[u]) + kick[j, u]
            act[u] = x
            target[j, u] = x


def _best(function, *args, calls: int = 2000) -> float:
    """Seconds per call, best of 5 runs of ``calls`` (the first call compiles)."""
    function(*args)
    best = np.inf
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(calls):
            function(*args)
        best = min(best, (time.perf_counter() - start) / calls)
    return best


def floor_per_lane_exchange(config: str, lanes: int) -> dict:
    """Seconds per lane and exchange of the three loops on ``config``'s sizes at B = ``lanes``."""
    net = Network(load_config(config), seed=1)
    ints, _, ih, _ = net.kernel_arrays()

    def seg(k):
        return ints[ih[2 * int(k)]: ih[2 * int(k)] + ih[2 * int(k) + 1]]

    scalars = seg(kernel.IntSeg.SCALARS)
    hist_len, n_sub = int(scalars[kernel.IntScalar.HIST_LEN]), int(scalars[kernel.IntScalar.SUBSTEPS])
    intervals = int(scalars[kernel.IntScalar.INTERVALS_PER_BLOCK])
    n_units, n_sig = seg(kernel.IntSeg.MODEL).size, seg(kernel.IntSeg.SIG_UNITS).size
    src = np.concatenate([seg(kernel.IntSeg.DRIVE_SRC), seg(kernel.IntSeg.MON_SRC)]).astype(np.int64)
    rng = np.random.default_rng(0)
    dst = rng.integers(0, n_units, src.size).astype(np.int64) * n_sub
    weights = rng.random(src.size)
    hist = rng.random((n_units * 2 * hist_len + n_sub) * lanes)
    out = np.zeros(n_units * n_sub * lanes)
    arg = rng.standard_normal(n_sig * n_sub * lanes)
    val = np.empty_like(arg)
    act, rate = rng.random(n_units * lanes), 0.1 * rng.random(n_units * lanes)
    target = rng.random((n_sub, n_units * lanes))
    kick = np.zeros_like(target)
    per_interval = {
        "input sums": _best(_lane_sums, out, hist, src, dst, weights, n_sub, lanes),
        "sigmoid": _best(kernel._sigmoid_all, arg, val),
        "euler": _best(_lane_euler, act, rate, target, kick),
    }
    return {"sizes": dict(units=n_units, sigmoid=n_sig, synapse_reads=int(src.size), substeps=n_sub,
                          intervals=intervals),
            "per_lane_exchange": {k: v * intervals / lanes for k, v in per_interval.items()}}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="spinal")
    parser.add_argument("--seconds", type=float, default=None,
                        help="simulate only this long of the timed trial (default: the whole protocol)")
    args = parser.parse_args(argv)

    trial = trial_split(args.config, 1, args.seconds, threads=False)
    split = trial["per_exchange"]
    total = trial["wall_s"] / trial["exchanges"]
    fixed = split["plant"] + split["noise"] + split["recording"]
    print(f"configuration {args.config}: one trial, one thread, {1e6 * total:.1f} us per exchange: brain kernel "
          f"{1e6 * split['brain kernel']:.1f}, plant {1e6 * split['plant']:.1f}, noise {1e6 * split['noise']:.1f}, "
          f"recording {1e6 * split['recording']:.1f}, rest {1e6 * split['master loop, rest']:.1f} us")
    print(f"per lane whatever B (plant + noise + recording): {1e6 * fixed:.1f} us")
    best_lanes, best_speedup = 1, 0.0
    for lanes in LANES:
        floor = floor_per_lane_exchange(args.config, lanes)
        parts = floor["per_lane_exchange"]
        brain_floor = sum(parts.values())
        speedup = total / (fixed + brain_floor)
        if speedup > best_speedup:
            best_lanes, best_speedup = lanes, speedup
        print(f"B = {lanes:2d}: brain floor per lane-exchange {1e6 * brain_floor:.2f} us ("
              + ", ".join(f"{k} {1e6 * v:.2f}" for k, v in parts.items())
              + f"); at most {speedup:.2f}x trials per core-second")
    print(f"(with a brain that costs nothing: at most {total / fixed:.2f}x)")
    print(f"best B = {best_lanes}: at most {best_speedup:.2f}x trials per core-second against B = 1")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
