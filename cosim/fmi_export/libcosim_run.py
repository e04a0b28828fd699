"""The brain FMU and the plant FMU in closed loop under libcosim (``libcosimpy``), next to our own
master on the same convention (docs/brain_fmu.md).

``python -m cosim.fmi_export.libcosim_run SSP [SSP ...] --seconds S --out FILE.npz`` runs SSP
systems written by ``cosim export-brain --ssp`` for S seconds, in one process and in lockstep, and
saves each plant's hand trajectory (``t``, ``hand``: one row per exchange, after it). The file
is written and flushed before the process exits: pythonfmu's unload destructor can read freed
memory at process exit and abort after the simulation has finished ('corrupted double-linked
list'), so a caller judges the run by the file, not by the exit status, and runs it in a
subprocess.

``master_reference`` runs our master (``cosim.core.loop.ClosedLoop`` over ``cosim.core.plant.Plant``)
on the same brain and target; with ``libcosim_clock=True`` its plant steps on libcosim's
integer-nanosecond clock, which makes the two runs bit-identical.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from ..core.plant import Plant
from ..core.portmap import config_port_map


def libcosim_time(k: int, step_ns: int) -> float:
    """libcosim's k-th communication point as the FMU sees it: the integer time k * step_ns ns
    converted to seconds as ``std::chrono`` does (int64 -> double, then / 1e9)."""
    return float(k * step_ns) / 1e9


def master_reference(config, seed: int, target_xy, seconds: float, *, gain: float = 1.0, plant_fmu=None,
                     libcosim_clock: bool = True) -> dict:
    """Our master's hand trajectory for ``config``/``seed`` holding the S_P pattern of ``target_xy``
    for ``seconds``, built as a trial builds it (``cosim.core.trial_setup``): ``{"t", "hand"}`` with
    one row per exchange, after it.

    ``libcosim_clock``: step the plant on libcosim's clock, exchange k from t_k = ``libcosim_time(k)``
    by t_{k+1} - t_k (libcosim's ``to_double_duration``), instead of the master's own ``t += h``.
    The plant's adaptive integrator ends each step at the time it is given, and the two clocks
    differ in the last bit from the 7th exchange on (0.01 added six times is 0.060000000000000005,
    libcosim's 60 ms is 0.06). The loop is
    run one exchange at a time with that step (``ClosedLoop.h``) and the plant's time set to t_k.
    """
    from brain import load_config

    from ..core.loop import ClosedLoop
    from ..core.trial_setup import START_POSE, loop_config, target_pattern, trial_network

    cfg = loop_config(load_config(config))
    plant_parameters = dict(cfg.values.get("plant", {}))
    with Plant(plant_fmu, config_port_map(cfg, None, plant_fmu), start_pose=START_POSE,
               parameters=plant_parameters) as plant:
        net = trial_network(cfg, seed, gain=gain)
        sp = target_pattern(net, plant, target_xy, plant_parameters)
        loop = ClosedLoop(plant, net)
        net.set_sp_target(sp)
        n = round(seconds / net.block_dt)
        step_ns = round(net.block_dt * 1e9)
        t, hand = np.empty(n), np.empty((n, 2))
        for k in range(n):
            if libcosim_clock:
                t_k, t[k] = libcosim_time(k, step_ns), libcosim_time(k + 1, step_ns)
                plant._time = t_k        # the plant's communication point, read by the exchange
                loop.h = t[k] - t_k
            else:
                t[k] = (k + 1) * net.block_dt
            loop.run(1)
            hand[k] = plant.record()[0:2]
    return {"t": t, "hand": hand}


def run_ssp(ssps, seconds: float, out, *, plant_element: str = "plant") -> Path:
    """Run each SSP system of ``ssps`` (folder, ``.ssd`` or ``.ssp``) under libcosim for
    ``seconds`` at its default experiment's step, all in this process and in lockstep, and save
    ``t`` (n,) and ``hand`` (systems, n, 2: hand_x, hand_y of ``plant_element``) to ``out``
    (.npz), flushed to disk before returning."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)   # the default logs every step at trace level
    systems = []
    for ssp in ([ssps] if isinstance(ssps, (str, Path)) else ssps):
        execution = CosimExecution.from_ssp_file(str(ssp))
        observer = CosimObserver.create_last_value()
        execution.add_observer(observer)
        plant = execution.slave_index_from_instance_name(plant_element)
        refs = {v.name.decode(): v.reference for v in execution.slave_variables(plant)}
        systems.append((execution, observer, plant, [refs["hand_x"], refs["hand_y"]]))
    t, hand = [], []
    while not t or t[-1] < seconds - 1e-9:
        row = []
        for execution, observer, plant, hand_refs in systems:
            if not execution.step():
                raise RuntimeError(f"libcosim failed to step at t = {t[-1] if t else 0.0} s")
            row.append(observer.last_real_values(plant, hand_refs))
        t.append(systems[0][0].status().current_time / 1e9)   # as libcosim converts it
        hand.append(row)
    out = Path(out)
    with open(out, "wb") as file:
        np.savez(file, t=np.array(t), hand=np.array(hand, dtype=float).transpose(1, 0, 2))
        file.flush()
        os.fsync(file.fileno())
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cosim.fmi_export.libcosim_run", description=(
        "Run brain + plant SSP systems under libcosim (one process, in lockstep) and save the hand "
        "trajectories."))
    parser.add_argument("ssp", nargs="+", help="SSP folder, .ssd or .ssp written by `cosim export-brain --ssp`")
    parser.add_argument("--seconds", type=float, default=2.0, help="simulated time (s, default 2)")
    parser.add_argument("--out", required=True, help="results file (.npz): t (n,) and hand (systems, n, 2)")
    args = parser.parse_args(argv)
    print(run_ssp(args.ssp, args.seconds, args.out))
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
