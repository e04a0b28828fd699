"""Benchmark: what sits in front of a trial with ``--gain auto`` — the loop's operating point,
its margins, the oscillation onset and the multiplier for the target disk phase margin, for one
configuration and plant — and, separately, a whole ``cosim.linear.gain.choose_gain`` (margins plus
calibration trials, no cache).

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_linear.py [--config static] [--plant FMU]
        [--margin 10] [--choose]

Prints each stage's wall time and the number of linearisations. Target (issue 11 §2):
operating point + onset + margins for one configuration and plant in <= 20 s on this 2-core
machine.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
import warnings


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="static")
    parser.add_argument("--plant", default=None)
    parser.add_argument("--margin", type=float, default=10.0)
    parser.add_argument("--choose", action="store_true",
                        help="also time a full choose_gain (calibration trials included)")
    args = parser.parse_args()
    warnings.simplefilter("ignore", UserWarning)

    from cosim.linear.analysis import GainSearch, margins_report
    from cosim.linear.operating import new_loop

    t0 = time.perf_counter()
    start = new_loop(args.config, 1, plant_path=args.plant)
    search = GainSearch(start, target_xy=(0.3, 0.3))
    t1 = time.perf_counter()
    model = search.model(1.0)
    t2 = time.perf_counter()
    margins_report(model)
    t3 = time.perf_counter()
    onset = search.onset(1.0)
    t4 = time.perf_counter()
    proposal = search.multiplier_for_phase_margin(args.margin, onset["onset_multiplier"])
    t5 = time.perf_counter()
    start.plant.close()
    print(f"configuration {args.config}, plant {args.plant or 'models/arm6.fmu'}")
    print(f"  set-up (brain, FMU)                      {t1 - t0:6.2f} s")
    print(f"  operating point + linearisation at k = 1 {t2 - t1:6.2f} s")
    print(f"  margins report                           {t3 - t2:6.2f} s")
    print(f"  onset k* = {onset['onset_multiplier']:.4f} ({onset['onset_frequency_hz']:.3f} Hz)"
          f"     {t4 - t3:6.2f} s")
    print(f"  k for {args.margin:g} deg disk PM = {proposal['multiplier']:.4f}            "
          f"{t5 - t4:6.2f} s")
    print(f"  total {t5 - t0:.2f} s, {len(search.models)} linearisations "
          f"({(t5 - t1) / len(search.models):.2f} s each)")
    if args.choose:
        from cosim.linear.gain import choose_gain

        with tempfile.TemporaryDirectory() as cache:
            os.environ["COSIM_CACHE_DIR"] = cache
            t6 = time.perf_counter()
            choice = choose_gain(args.config, plant_path=args.plant, margin_deg=args.margin)
            t7 = time.perf_counter()
            again = choose_gain(args.config, plant_path=args.plant, margin_deg=args.margin)
            t8 = time.perf_counter()
        print(f"  choose_gain: k = {choice.multiplier:.4f} after {len(choice.calibration)} "
              f"calibration tr{'y' if len(choice.calibration) == 1 else 'ies'}: {t7 - t6:.2f} s; "
              f"from the cache: {t8 - t7:.3f} s (hit: {again.cache['hit']})")


if __name__ == "__main__":
    main()
