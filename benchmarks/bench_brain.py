"""Cost of the brain per simulated second, for every configuration (plasticity and noise on).

    python benchmarks/bench_brain.py [--seconds 20] [--repeats 3] [--ten-ms]

Drives each network with the recorded afferent table of the fidelity test data, one
``step_block`` per 10 ms as the co-simulation master does, and prints the best of
``--repeats`` runs in ms of wall time per simulated second (single core). The default timing is
the original's (0.625 ms substeps, 5 ms plasticity interval); ``--ten-ms`` also times the cheaper
10 ms plasticity interval (docs/brain.md, "Timing").
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from brain import Network, load_config  # noqa: E402
from brain.config import CONFIG_NAMES, with_overrides  # noqa: E402

DATA = np.load(ROOT / "tests" / "data" / "original_open_loop.npz")


def cost_ms_per_s(cfg, seconds: float, repeats: int) -> float:
    table = DATA["aff_table"]
    best = np.inf
    for _ in range(repeats):
        net = Network(cfg, seed=1)
        net.set_sp_target(DATA["B2_SP"])
        for k in range(20):  # first call compiles or loads the numba cache
            net.step_block(table[k])
        n = int(round(seconds / net.block_dt))
        start = time.perf_counter()
        for k in range(n):
            net.step_block(table[k % len(table)])
        best = min(best, (time.perf_counter() - start) / seconds * 1e3)
    return best


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated s per run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--ten-ms", action="store_true",
                        help="also time the 10 ms plasticity interval option")
    args = parser.parse_args(argv)
    timings = [("default", {})]
    if args.ten_ms:
        timings.append(("10ms", dict(timing__plasticity_interval=0.010)))
    print(f"{'configuration':<14} {'timing':<9} {'substep':>8} {'plasticity':>10} "
          f"{'ms per simulated s':>19}")
    for name in CONFIG_NAMES:
        for label, override in timings:
            cfg = with_overrides(load_config(name), **override) if override else load_config(name)
            t = cfg.values["timing"]
            ms = cost_ms_per_s(cfg, args.seconds, args.repeats)
            print(f"{cfg.number} {name:<12} {label:<9} {1e3 * t['substep']:>6.3f}ms "
                  f"{1e3 * t['plasticity_interval']:>8.1f}ms {ms:>19.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
