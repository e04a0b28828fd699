"""Cost of one 10 ms plant exchange: set 6 inputs, fmi2DoStep, get all outputs.

Two paths are timed with prebuilt value-reference arrays and preallocated buffers:
  * fmpy   - fmpy's low-level FMU2Slave methods (fmi2SetReal, fmi2DoStep, fmi2GetReal), getting every
             Real output of the FMU;
  * adapter - cosim.core.plant.Plant.exchange (the compiled fmi_exchange, 18 afferents) plus Plant.record.
The inputs change every exchange (a walk of excitations), so the integrator works as in a closed
loop. Prints the median over repeats of microseconds per exchange and per simulated second.

    python benchmarks/bench_plant.py [--exchanges 2000] [--repeats 5] [--rel-tol 1e-8]
"""
from __future__ import annotations

import argparse
import ctypes
import statistics
import time

import numpy as np

from cosim.core.plant import Plant
from plant_fmu.build import ensure_fmu

DT = 0.01


def excitations(n: int, seed: int = 1) -> np.ndarray:
    """Slowly varying excitations in [0, 0.5] that keep the arm moving without pinning it."""
    rng = np.random.default_rng(seed)
    steps = rng.normal(0.0, 0.02, size=(n, 6))
    return np.clip(0.15 + np.cumsum(steps, axis=0) * 0.5, 0.0, 0.5)


def time_fmpy_path(plant: Plant, alpha: np.ndarray) -> float:
    """Seconds per exchange through fmpy's FMU2Slave low-level methods (all Real outputs read)."""
    fmu = plant._fmu
    component = fmu.component
    inputs_vr = (ctypes.c_uint * 6)(*[plant._variable(n).valueReference for n in plant.INPUT_NAMES])
    outputs = [v.valueReference for v in plant.model_description.modelVariables
               if v.causality == "output" and v.type == "Real"]
    outputs_vr = (ctypes.c_uint * len(outputs))(*outputs)
    inputs = (ctypes.c_double * 6)()
    values = (ctypes.c_double * len(outputs))()
    t = plant.time
    start = time.perf_counter()
    for a in alpha:
        inputs[:] = a
        fmu.fmi2SetReal(component, inputs_vr, 6, inputs)
        fmu.fmi2DoStep(component, t, DT, 1)
        t += DT
        fmu.fmi2GetReal(component, outputs_vr, len(outputs), values)
    elapsed = time.perf_counter() - start
    plant._time = t
    return elapsed / len(alpha)


def time_adapter_path(plant: Plant, alpha: np.ndarray) -> float:
    """Seconds per exchange through Plant.exchange plus Plant.record into a preallocated row."""
    row = np.empty(len(plant.RECORDED_OUTPUT_NAMES))
    start = time.perf_counter()
    for a in alpha:
        plant.exchange(a, DT)
        plant.record(row)
    return (time.perf_counter() - start) / len(alpha)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--exchanges", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--rel-tol", type=float, default=None, help="rel_tol = abs_tol (default: the FMU's)")
    args = parser.parse_args(argv)
    fmu = ensure_fmu()
    parameters = {} if args.rel_tol is None else {"rel_tol": args.rel_tol, "abs_tol": args.rel_tol}
    alpha = excitations(args.exchanges)
    results = {"fmpy": [], "adapter": []}
    with Plant(fmu, parameters=parameters) as plant:  # load the compiled exchange (numba's cache) first
        time_adapter_path(plant, alpha[:2])
    for _ in range(args.repeats):
        with Plant(fmu, parameters=parameters) as plant:
            results["fmpy"].append(time_fmpy_path(plant, alpha))
        with Plant(fmu, parameters=parameters) as plant:
            results["adapter"].append(time_adapter_path(plant, alpha))
    tolerance = args.rel_tol if args.rel_tol is not None else "FMU default"
    print(f"plant exchange benchmark: {args.exchanges} exchanges of {DT * 1e3:.0f} ms, {args.repeats} repeats, "
          f"tolerance {tolerance}")
    for name, seconds in results.items():
        median = statistics.median(seconds)
        print(f"  {name:8s} {median * 1e6:7.2f} us per exchange   {median / DT * 1e3:6.3f} ms per simulated second"
              f"   (min {min(seconds) * 1e6:.2f} us)")


if __name__ == "__main__":
    main()
