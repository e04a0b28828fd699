"""Direction fields of the isolated spinal cord (paper, Results "Spinal stimulation produces
convergent direction fields", Methods "Statistical tests", Appendix "Variations"; notes §4
"Direction fields").

For every condition — no stimulation (the resting field), each single CE/CI site, and each pair
of sites — and every starting pose of a grid in joint space (``direction_fields`` section of the
protocol: 5 × 5, q1 ∈ linspace(−0.1, 0.8), q2 ∈ linspace(0.2, 2.3)), an isolated cord
(:func:`brain.spec.isolated_cord_spec`: C interneurons and α motoneurons of the configuration,
plus a constant source INP = 1 driving the stimulated CE with E_amp and its CI with I_amp) drives
the plant, started at rest at that pose, for ``duration_s`` (2 s). The direction is the
displacement of the hand: final minus initial position.

Each condition is one independent task (:func:`condition_task`, run on Dask by ``cosim paper``)
writing ``<condition>.json``; :func:`field_analysis` then computes the linear-addition angle γ of
every pair, γ_global and its shuffled bootstrap (``cosim.analysis.fields``), with and without the
resting field removed.
"""
from __future__ import annotations

import itertools
import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from brain import Network, load_config
from brain.spec import INPUT_UNIT, isolated_cord_spec, spinal_sites

from ..analysis import additivity, additivity_bootstrap
from ..core.loop import ClosedLoop
from ..core.plant import Plant
from ..core.portmap import config_port_map
from ..core.protocols import Protocol


def grid_poses(protocol: Protocol) -> list[tuple[float, float]]:
    """The grid of starting poses (q1, q2): q1 over ``shoulder_range``, q2 over ``elbow_range``,
    ``grid_points`` values each (linspace), q1 the outer loop."""
    n = protocol.fields_grid_points
    return [(float(q1), float(q2)) for q1 in np.linspace(*protocol.fields_shoulder_range, n)
            for q2 in np.linspace(*protocol.fields_elbow_range, n)]


def field_conditions(n_sites: int) -> list[tuple[int, ...]]:
    """The resting condition (), every single site (k,), then every pair (a, b) with a < b."""
    return ([()] + [(k,) for k in range(n_sites)]
            + list(itertools.combinations(range(n_sites), 2)))


def condition_name(sites) -> str:
    """File stem of a condition: 'rest', 's3', 's0+3'."""
    return "rest" if not sites else "s" + "+".join(str(k) for k in sites)


def run_condition(config, sites, protocol: Protocol, *, seed: int = 1, plant_path=None,
                  port_map=None) -> dict:
    """The direction field of one stimulation condition (module docstring).

    Every grid point starts the same isolated cord afresh (its state right after construction,
    restored with ``Network.set_state``) and a new plant at rest at that pose. Returns the poses,
    start and final hand positions, the displacements (n_grid, 2) and, at the end of each run,
    the activities of the α units and of the stimulated sites' CE and CI units.
    """
    from ..core.trial_setup import loop_config

    cfg = loop_config(load_config(config))
    ce, ci, n_sites = spinal_sites(cfg)
    spec = isolated_cord_spec(cfg, sites, e_amp=protocol.fields_e_amp, i_amp=protocol.fields_i_amp,
                              delay=protocol.fields_stimulus_delay_s)
    net = Network(cfg, seed=seed, spec=spec)
    net.set_source(INPUT_UNIT, 1.0)
    initial = net.get_state()
    n_blocks = max(1, round(protocol.fields_duration_s / net.block_dt))
    parameters = dict(cfg.values.get("plant", {}))
    port_map = config_port_map(cfg, port_map, plant_path)
    pops = net.populations
    poses = grid_poses(protocol)
    start, final, alpha, ce_act, ci_act = [], [], [], [], []
    for pose in poses:
        net.set_state(initial)
        with Plant(plant_path, port_map, start_pose=pose, parameters=parameters,
                   instance_name="cord") as plant:
            start.append(plant.record()[0:2].copy())
            ClosedLoop(plant, net).run(n_blocks)
            final.append(plant.record()[0:2].copy())
        activities = net.activities
        alpha.append(activities[pops["alpha"]])
        ce_act.append(activities[pops[ce]])
        ci_act.append(activities[pops[ci]])
    start, final = np.array(start), np.array(final)
    return {"config": cfg.name, "seed": seed, "sites": list(sites), "n_sites": n_sites,
            "duration_s": n_blocks * net.block_dt, "poses": poses, "start_xy": start,
            "final_xy": final, "displacement": final - start, "alpha_final": np.array(alpha),
            "ce_final": np.array(ce_act), "ci_final": np.array(ci_act)}


def condition_task(config: str, sites: tuple, out_file: str, protocol_fields: dict, plant_path,
                   port_map, seed: int) -> dict:
    """One condition in a worker: :func:`run_condition`, written to ``out_file`` (the done file)."""
    from .trial_analysis import write_analysis

    result = run_condition(config, tuple(sites), Protocol(**protocol_fields), seed=seed,
                           plant_path=plant_path, port_map=port_map)
    out_file = Path(out_file)
    out_file.parent.mkdir(parents=True, exist_ok=True)
    write_analysis(result, out_file)
    return {"config": result["config"], "sites": result["sites"],
            "mean_displacement_cm": float(100 * np.linalg.norm(result["displacement"], axis=1).mean())}


def load_fields(folder, n_sites: int) -> dict:
    """The condition files of one configuration's folder: {'resting': (n_grid, 2), 'singles':
    (n_sites, n_grid, 2), 'pairs': (n_pairs, n_grid, 2), 'pair_sites': (n_pairs, 2),
    'start_xy': (n_grid, 2)}."""
    folder = Path(folder)

    def read(sites):
        path = folder / f"{condition_name(sites)}.json"
        if not path.is_file():
            raise FileNotFoundError(f"direction field {path} is missing (run `cosim paper` again)")
        return json.loads(path.read_text())

    rest = read(())
    pair_sites = [c for c in field_conditions(n_sites) if len(c) == 2]
    return {"resting": np.array(rest["displacement"], dtype=float),
            "start_xy": np.array(rest["start_xy"], dtype=float),
            "singles": np.array([read((k,))["displacement"] for k in range(n_sites)], dtype=float),
            "pairs": np.array([read(c)["displacement"] for c in pair_sites], dtype=float),
            "pair_sites": np.array(pair_sites, dtype=np.int64)}


def field_analysis(fields: dict, rng: np.random.Generator, *, iterations: int = 400,
                   level: float = 0.01) -> dict:
    """γ_{a,b} of every pair, γ_global, the magnitude ratio |D(a+b)|/|D(a)+D(b)| and the
    shuffled bootstrap, with the resting field kept (``with_resting``) and removed
    (``resting_removed``); plus the mean field magnitudes (cm)."""
    out = {"n_sites": int(fields["singles"].shape[0]), "n_pairs": int(fields["pairs"].shape[0]),
           "n_grid": int(fields["resting"].shape[0]),
           "resting_mean_cm": float(100 * np.linalg.norm(fields["resting"], axis=1).mean()),
           "singles_mean_cm": float(100 * np.linalg.norm(fields["singles"], axis=2).mean()),
           "pairs_mean_cm": float(100 * np.linalg.norm(fields["pairs"], axis=2).mean())}
    for name, remove in (("with_resting", False), ("resting_removed", True)):
        args = (fields["singles"], fields["pairs"], fields["pair_sites"])
        add = additivity(*args, resting=fields["resting"], remove_resting=remove)
        boot = additivity_bootstrap(*args, rng, n_iterations=iterations, resting=fields["resting"],
                                    remove_resting=remove, level=level)
        out[name] = {"gamma_deg": add.gamma_deg, "gamma_global_deg": add.gamma_global_deg,
                     "magnitude_ratio": add.magnitude_ratio,
                     "magnitude_ratio_mean": float(np.mean(add.magnitude_ratio)),
                     "shuffled_mean_deg": boot.shuffled_mean_deg, "p_value": boot.p_value,
                     "significant": boot.significant, "iterations": iterations, "level": level}
    return out


def analyse_fields(folder, config, protocol: Protocol, *, seed: int = 1) -> dict:
    """Read one configuration's condition files, run :func:`field_analysis` (bootstrap from
    ``default_rng([seed, 0xF1E1D])``) and write ``analysis.json`` into the folder."""
    from .trial_analysis import write_analysis

    cfg = load_config(config)
    _, _, n_sites = spinal_sites(cfg)
    fields = load_fields(folder, n_sites)
    analysis = field_analysis(fields, np.random.default_rng([seed, 0xF1E1D]),
                              iterations=protocol.fields_bootstrap_iterations,
                              level=protocol.fields_bootstrap_level)
    analysis.update(config=cfg.name, seed=seed, protocol={k: v for k, v in asdict(protocol).items()
                                                          if k.startswith("fields_")})
    write_analysis(analysis, Path(folder) / "analysis.json")
    return analysis
