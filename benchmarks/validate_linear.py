"""Predicted vs simulated oscillation onset (issue 6, section 3).

For one configuration (default: the static network, untrained; ``--train-targets N``: after a
training run of N presentations) this predicts the slope multiplier k* at which the linearised
closed loop loses stability and the frequency there (``cosim.linear``), then sweeps k in the
nonlinear co-simulation holding the center (reach and hold: amplitude and frequency of the
hand's oscillation) and disturbing each equilibrium slightly (local: growth rate), and reports
both (``cosim.linear.validation``).

    python benchmarks/validate_linear.py [--config static] [--seed 1] [--train-targets 0]
        [--presentation-s 40] [--multipliers 0.7,0.75,...] [--seconds 20] [--out results/linear_validation]

Targets: onset within 15 %, frequency within 20 %.
"""
from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np

from cosim.linear.analysis import GainSearch
from cosim.linear.operating import new_loop, train
from cosim.linear.validation import local_onset, simulated_onset


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="static")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--train-targets", type=int, default=0)
    parser.add_argument("--presentation-s", type=float, default=40.0)
    parser.add_argument("--multipliers", default=None,
                        help="comma-separated k values (default: 0.6 to 1.4 times the prediction)")
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--out", default="results/linear_validation")
    args = parser.parse_args()
    warnings.simplefilter("ignore", UserWarning)

    wall = time.perf_counter()
    start = new_loop(args.config, args.seed)
    if args.train_targets:
        start = train(start, args.seed, training_targets=args.train_targets,
                      training_presentation_s=args.presentation_s)
    search = GainSearch(start)
    predicted = search.onset(1.0)
    k_pred = predicted["onset_multiplier"]
    if args.multipliers:
        ks = [float(x) for x in args.multipliers.split(",")]
    else:
        ks = list(np.round(k_pred * np.array([0.7, 0.8, 0.9, 0.95, 1.0, 1.05, 1.1, 1.2, 1.3, 1.4]), 4))
    simulated = simulated_onset(start, ks, seconds=args.seconds)
    local = local_onset(search, np.round(k_pred * np.array([0.9, 0.95, 0.98, 1.02, 1.05, 1.1]), 4))
    result = {"config": args.config, "seed": args.seed, "train_targets": args.train_targets,
              "predicted": predicted, "simulated": simulated, "local": local,
              "wall_s": time.perf_counter() - wall}
    for key, sim in (("reach_hold", simulated), ("local", local)):
        k_sim, f_sim = sim["onset_multiplier"], sim["onset_frequency_hz"]
        if k_sim is not None:
            result[f"{key}_onset_error"] = abs(k_pred - k_sim) / k_sim
            result[f"{key}_frequency_error"] = abs(predicted["onset_frequency_hz"] - f_sim) / f_sim
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    name = f"{args.config}_seed{args.seed}_train{args.train_targets}.json"
    (out / name).write_text(json.dumps(result, indent=2))
    print(f"{'k':>7} {'amplitude (mm)':>15} {'growth':>7} {'f (Hz)':>7} sustained")
    for row in simulated["sweep"]:
        print(f"{row['multiplier']:7.4f} {1e3 * row['amplitude_m']:15.4f} {row['growth']:7.3f} "
              f"{row['frequency_hz']:7.3f} {row['sustained']}")
    print(f"{'k':>7} {'growth (1/s)':>13} {'f (Hz)':>7}   (small disturbance of the equilibrium)")
    for row in local["sweep"]:
        print(f"{row['multiplier']:7.4f} {row['growth_per_s']:13.4f} {row['frequency_hz']:7.3f}")
    print(f"predicted onset k* = {k_pred:.4f} at {predicted['onset_frequency_hz']:.3f} Hz")
    for key, sim in (("reach and hold", simulated), ("local", local)):
        tag = key.replace(" and ", "_").replace(" ", "_")
        if sim["onset_multiplier"] is not None:
            print(f"simulated onset ({key}) k* = {sim['onset_multiplier']:.4f} at "
                  f"{sim['onset_frequency_hz']:.3f} Hz; errors: onset "
                  f"{100 * result[tag + '_onset_error']:.1f} %, frequency "
                  f"{100 * result[tag + '_frequency_error']:.1f} %")
        else:
            print(f"simulated onset ({key}): not bracketed by the sweep")
    print(f"wall {result['wall_s']:.1f} s -> {out / name}")


if __name__ == "__main__":
    main()
