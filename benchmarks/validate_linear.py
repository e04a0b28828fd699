"""Predicted vs simulated oscillation onset (issue 6, section 3).

For one configuration (default: the static network, untrained; ``--train-targets N``: after a
training run of N presentations at the paper's slopes) and plant (``--plant``), this predicts
the slope multiplier k* at which the linearised closed loop loses stability and the frequency
there (``cosim.linear``), then sweeps k in the nonlinear co-simulation holding the center (reach
and hold: amplitude and frequency of the hand's oscillation, with the predicted least stable
pole pairs at each k) and disturbing each equilibrium slightly (local: growth rate against the
predicted ln ρ / h), and reports both (``cosim.linear.validation``).

    OPENBLAS_NUM_THREADS=1 python benchmarks/validate_linear.py [--config static] [--seed 1]
        [--train-targets 0] [--presentation-s 40] [--plant FMU] [--knob both|m|sa]
        [--multipliers 0.7,0.75,...] [--seconds 120] [--local-seconds 60]
        [--out results/linear_validation]

(One BLAS thread: the analysis is a sequence of small LAPACK calls, which OpenBLAS's thread pool
slows down many times over on a loaded 2-core machine.) Targets: onset within 15 %, frequency
within 20 %.
"""
from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np

from cosim.linear.analysis import GainSearch
from cosim.linear.operating import KNOBS, OperatingPointError, new_loop, train
from cosim.linear.validation import continuation, local_onset, simulated_onset


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="static")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--train-targets", type=int, default=0)
    parser.add_argument("--presentation-s", type=float, default=40.0)
    parser.add_argument("--plant", default=None, help="plant FMU (default models/arm6.fmu)")
    parser.add_argument("--knob", choices=tuple(KNOBS), default="both",
                        help="slopes the multiplier scales (default both: M and S_A)")
    parser.add_argument("--multipliers", default=None,
                        help="comma-separated k values (default: 0.7 to 1.4 times the prediction, "
                             "dense at 1 to 1.06)")
    parser.add_argument("--seconds", type=float, default=120.0, help="length of each hold")
    parser.add_argument("--local-seconds", type=float, default=60.0,
                        help="length of each small-disturbance run")
    parser.add_argument("--out", default="results/linear_validation")
    args = parser.parse_args()
    warnings.simplefilter("ignore", UserWarning)

    wall = time.perf_counter()
    start = new_loop(args.config, args.seed, plant_path=args.plant)
    if args.train_targets:
        start = train(start, args.seed, training_targets=args.train_targets,
                      training_presentation_s=args.presentation_s)
    search = GainSearch(start, knob=args.knob)
    predicted = search.onset(1.0)
    k_pred = predicted["onset_multiplier"]
    if args.multipliers:
        ks = [float(x) for x in args.multipliers.split(",")]
    else:
        # dense just above the prediction, where the Hopf law A² ∝ k − k* holds
        ks = list(np.round(k_pred * np.array([0.7, 0.8, 0.9, 0.95, 0.98, 1.0, 1.02, 1.04, 1.06,
                                              1.1, 1.2, 1.4]), 4))
    simulated = simulated_onset(start, ks, seconds=args.seconds, knob=args.knob)
    for row in simulated["sweep"]:
        try:
            row["predicted_pairs"] = search.model(row["multiplier"]).least_stable_pairs(2)
        except OperatingPointError:          # far above the onset even damping may not settle
            row["predicted_pairs"] = []
    local = local_onset(search, np.round(k_pred * np.array([0.9, 0.95, 0.98, 1.02, 1.05, 1.1]), 4),
                        seconds=args.local_seconds)
    # the attractors behind the reach and hold: up from the equilibrium (the branch born at the
    # linear onset), down from the first sustained oscillation of the reach (where it ceases)
    up = continuation(search, np.round(k_pred * np.array(
        [0.98, 1.0, 1.01, 1.02, 1.03, 1.05, 1.07, 1.1, 1.15]), 4), seconds=args.seconds)
    down = []
    if simulated["bracket"] is not None:
        k_first = simulated["bracket"][1]
        down = continuation(search, np.round(k_first * np.array(
            [1.0, 0.995, 0.99, 0.98, 0.97, 0.95, 0.93]), 4), from_equilibrium=False,
            seconds=args.seconds)
    result = {"config": args.config, "seed": args.seed, "train_targets": args.train_targets,
              "plant": str(start.plant.plant.fmu_path), "knob": args.knob,
              "predicted": predicted, "simulated": simulated, "local": local,
              "continuation_up": up, "continuation_down": down,
              "wall_s": time.perf_counter() - wall}
    for key, sim in (("reach_hold", simulated), ("local", local)):
        k_sim, f_sim = sim["onset_multiplier"], sim["onset_frequency_hz"]
        if k_sim is not None:
            result[f"{key}_onset_error"] = abs(k_pred - k_sim) / k_sim
            result[f"{key}_frequency_error"] = abs(predicted["onset_frequency_hz"] - f_sim) / f_sim
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    plant = "" if args.plant is None else "_" + Path(args.plant).stem
    knob = "" if args.knob == "both" else f"_{args.knob}"
    name = f"{args.config}_seed{args.seed}_train{args.train_targets}{plant}{knob}.json"
    (out / name).write_text(json.dumps(result, indent=2))
    print(f"{'k':>7} {'amplitude (mm)':>15} {'growth':>7} {'f (Hz)':>7} {'sustained':>9}   "
          f"predicted least stable pairs (radius per 10 ms at Hz)")
    for row in simulated["sweep"]:
        pairs = (", ".join(f"{r:.5f} at {f:.3f}" for r, f in row["predicted_pairs"])
                 or "no equilibrium found")
        print(f"{row['multiplier']:7.4f} {1e3 * row['amplitude_m']:15.4f} {row['growth']:7.3f} "
              f"{row['frequency_hz']:7.3f} {str(row['sustained']):>9}   {pairs}")
    print(f"{'k':>7} {'growth (1/s)':>13} {'predicted':>10} {'f (Hz)':>7} {'predicted':>10}"
          "   (small disturbance of the equilibrium)")
    for row in local["sweep"]:
        print(f"{row['multiplier']:7.4f} {row['growth_per_s']:13.4f} "
              f"{row['predicted_growth_per_s']:10.4f} {row['frequency_hz']:7.3f} "
              f"{row['predicted_frequency_hz']:10.3f}")
    for title, rows in (("up from the equilibrium", up), ("down from the reach's oscillation", down)):
        if rows:
            print(f"continuation {title}: " + "; ".join(
                f"{r['multiplier']:.4f}: {1e3 * r['amplitude_m']:.1f} mm {r['frequency_hz']:.3f} Hz"
                f"{'' if r['sustained'] else ' (dies)'}" for r in rows))
    print(f"predicted onset k* = {k_pred:.4f} at {predicted['onset_frequency_hz']:.3f} Hz")
    for key, sim in (("reach and hold", simulated), ("local", local)):
        tag = key.replace(" and ", "_").replace(" ", "_")
        if sim["onset_multiplier"] is not None:
            print(f"simulated onset ({key}) k* = {sim['onset_multiplier']:.4f} at "
                  f"{sim['onset_frequency_hz']:.3f} Hz; errors: onset "
                  f"{100 * result[tag + '_onset_error']:.1f} %, frequency "
                  f"{100 * result[tag + '_frequency_error']:.1f} %")
        elif sim.get("branch") == "jump":
            lo, hi = sim["bracket"]
            print(f"simulated onset ({key}): a jump between k = {lo:.4f} and {hi:.4f} onto a "
                  f"finite oscillation at {sim['first_cycle_frequency_hz']:.3f} Hz (no Hopf law)")
        elif sim.get("branch") == "unbracketed":
            print(f"simulated onset ({key}): an oscillation at every multiplier of the sweep, "
                  f"{sim['first_cycle_frequency_hz']:.3f} Hz at the lowest")
        else:
            print(f"simulated onset ({key}): not bracketed by the sweep")
    print(f"wall {result['wall_s']:.1f} s -> {out / name}")


if __name__ == "__main__":
    main()
