"""Open-loop driving: the brain alone, fed a recorded afferent time series (issue 8).

The plant is replaced by a playback: block k (t in [0.01k, 0.01(k+1)) s) gives the brain row
``k mod len(table)`` of the afferent table as the sample taken at its start, so with the 20 ms
afferent delay A sees row k-2 during block k (row 0 before that). S_P is held, and initial
activities and weights can be imposed, so a run can be compared unit by unit with the
original network's responses (``tests/data/original_open_loop.npz``, trimmed from
``fixtures/original_brain_open_loop.npz``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .network import Network

ORIGINAL_POPULATIONS = {"A": "A", "AL": "alpha", "ACT": "ACT", "CE": "CE", "CI": "CI", "M": "M",
                        "SF": "S_A", "SP": "S_P", "SP_CHG": "CHG", "SPF": "S_PA"}
"""Population names of the original code (Draculab's net_builders) -> names used here."""


def original_unit_name(population: str, index: int) -> str:
    """Our name of the original's unit ``index`` of ``population`` (e.g. ("SF", 2) -> "S_A2")."""
    return f"{ORIGINAL_POPULATIONS[population]}{index}"


@dataclass
class OpenLoopRecord:
    """Activities every plasticity interval and plastic weights every block."""
    t: np.ndarray                # (N+1,) s
    activities: np.ndarray       # (N+1, n_units)
    t_blocks: np.ndarray         # (n_blocks+1,) s
    plastic_weights: np.ndarray  # (n_blocks+1, P)
    unit_names: list
    plastic_synapses: list


def run_open_loop(net: Network, afferent_table, duration: float, *, sp=None,
                  initial_activities=None, initial_weights=None,
                  noise: bool = False) -> OpenLoopRecord:
    """Run ``net`` for ``duration`` s on a looping afferent table, recording everything.

    ``afferent_table``: (rows, 18) raw afferents (Ib0-5, Ia0-5, II0-5) per 10 ms block;
    ``sp``: S_P pattern held from t = 0; ``initial_activities``: (n_units,) values at t = 0;
    ``initial_weights``: (pre names, post names, weights) for ``Network.set_weights``;
    ``noise``: exploration noise (off for comparisons). Build ``net`` with
    ``heterogeneity=False`` to compare with the original's fixture.
    """
    table = np.asarray(afferent_table, dtype=float)
    if table.ndim != 2 or table.shape[1] != 18:
        raise ValueError(f"afferent table must be (rows, 18), got {table.shape}")
    if net.t != 0.0:
        raise RuntimeError("open-loop runs start from a fresh network (t = 0)")
    net.set_noise(noise)
    if sp is not None:
        net.set_sp_target(sp)
    if initial_activities is not None:
        net.set_initial_activities(initial_activities)
    if initial_weights is not None:
        net.set_weights(*initial_weights)
    timing = net.built.timing
    n_blocks = int(round(duration / net.block_dt))
    per_block = timing.intervals_per_block
    sub = timing.substeps
    acts = np.empty((n_blocks * per_block + 1, net.n_units))
    weights = np.empty((n_blocks + 1, len(net.plastic_weights)))
    acts[0] = net.activities
    weights[0] = net.plastic_weights
    for k in range(n_blocks):
        net.step_block(table[k % len(table)])
        recent = net.recent_activity(per_block * sub + 1)
        acts[k * per_block + 1:(k + 1) * per_block + 1] = recent[:, sub::sub].T
        weights[k + 1] = net.plastic_weights
    return OpenLoopRecord(t=np.arange(acts.shape[0]) * timing.interval, activities=acts,
                          t_blocks=np.arange(n_blocks + 1) * net.block_dt,
                          plastic_weights=weights, unit_names=net.unit_names,
                          plastic_synapses=net.plastic_synapses)
