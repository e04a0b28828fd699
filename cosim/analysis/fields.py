"""Linear addition of the direction fields of the isolated spinal cord.

Paper: Results "Spinal stimulation produces convergent direction fields", Methods "Statistical
tests", Appendix (synergistic network); model-notes §4 (direction fields).

Inputs are displacement vectors on a grid of starting hand positions (notes §4: the hand
position after 2 s minus the initial one), as arrays of shape (n_conditions, n_grid_points, 2):
``singles[s]`` is D(s) for stimulation site s, ``pairs[p]`` is D(a+b) for the sites
``pair_sites[p] = (a, b)``, and ``resting`` (n_grid_points, 2) the field without stimulation.

gamma_{a,b} is the angle between D(a+b) and D(a) + D(b) averaged over the grid points (the paper's
"mean angle difference"; the original measured it as the arccos of the dot product of the unit
vectors, notes §4). Angles are reported in degrees.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def vector_angle(u, v) -> np.ndarray:
    """Unsigned angle in [0, pi] between 2-D vectors along the last axis; nan where either is 0."""
    u = np.asarray(u, dtype=float)
    v = np.asarray(v, dtype=float)
    cross = u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    dot = np.sum(u * v, axis=-1)
    angle = np.arctan2(np.abs(cross), dot)
    zero = (np.linalg.norm(u, axis=-1) == 0) | (np.linalg.norm(v, axis=-1) == 0)
    return np.where(zero, np.nan, angle)


def _fields(singles, pairs, pair_sites, resting, remove_resting):
    singles = np.asarray(singles, dtype=float)
    pairs = np.asarray(pairs, dtype=float)
    sites = np.asarray(pair_sites)
    if singles.ndim != 3 or singles.shape[2] != 2 or singles.shape[0] < 2:
        raise ValueError(f"singles must be (n_sites >= 2, n_grid, 2), got {singles.shape}")
    if pairs.ndim != 3 or pairs.shape[1:] != singles.shape[1:]:
        raise ValueError(f"pairs must be (n_pairs, {singles.shape[1]}, 2), got {pairs.shape}")
    if sites.shape != (pairs.shape[0], 2) or not np.issubdtype(sites.dtype, np.integer):
        raise ValueError(f"pair_sites must be {pairs.shape[0]} integer pairs (a, b), got shape "
                         f"{sites.shape}")
    if sites.min() < 0 or sites.max() >= singles.shape[0] or np.any(sites[:, 0] == sites[:, 1]):
        raise ValueError(f"pair_sites must name two different sites in 0..{singles.shape[0] - 1}")
    if remove_resting:
        if resting is None:
            raise ValueError("remove_resting=True needs the resting field")
        resting = np.asarray(resting, dtype=float).reshape(-1, 2)
        if resting.shape != singles.shape[1:]:
            raise ValueError(f"resting must be ({singles.shape[1]}, 2), got {resting.shape}")
        singles = singles - resting
        pairs = pairs - resting
    return singles, pairs, sites


def _grid_mean(angles: np.ndarray) -> np.ndarray:
    """Mean over the grid (last axis), skipping points where an angle is undefined."""
    valid = np.isfinite(angles)
    if np.any(valid.sum(axis=-1) == 0):
        raise ValueError("a field comparison has no grid point with two non-zero vectors")
    return np.where(valid, angles, 0.0).sum(axis=-1) / valid.sum(axis=-1)


@dataclass(frozen=True)
class Additivity:
    gamma_deg: np.ndarray          # (n_pairs,) gamma_{a,b}
    gamma_global_deg: float        # mean over the pairs
    magnitude_ratio: np.ndarray    # (n_pairs,) mean over the grid of |D(a+b)| / |D(a) + D(b)|


def additivity(singles, pairs, pair_sites, resting=None,
               remove_resting: bool = False) -> Additivity:
    """gamma_{a,b} for every stimulated pair, their mean, and the magnitude ratio.

    With ``remove_resting`` the resting field is subtracted from D(a), D(b) and D(a+b) first. A
    magnitude ratio above 1 would be the supralinear summation of Yaron et al. (2020).
    """
    singles, pairs, sites = _fields(singles, pairs, pair_sites, resting, remove_resting)
    summed = singles[sites[:, 0]] + singles[sites[:, 1]]
    gamma = np.degrees(_grid_mean(vector_angle(pairs, summed)))
    summed_norm = np.linalg.norm(summed, axis=-1)
    ratio = np.linalg.norm(pairs, axis=-1) / np.where(summed_norm == 0, np.nan, summed_norm)
    return Additivity(gamma_deg=gamma, gamma_global_deg=float(gamma.mean()),
                      magnitude_ratio=_grid_mean(ratio))


@dataclass(frozen=True)
class AdditivityBootstrap:
    gamma_global_deg: float        # with the true sites
    shuffled_deg: np.ndarray       # (n_iterations,) gamma_global with random sites
    p_value: float                 # fraction of shuffled values <= the true one
    significant: bool              # gamma_global below the ``level`` quantile of shuffled_deg

    @property
    def shuffled_mean_deg(self) -> float:
        return float(self.shuffled_deg.mean())


def additivity_bootstrap(singles, pairs, pair_sites, rng: np.random.Generator,
                         n_iterations: int = 400, resting=None, remove_resting: bool = False,
                         level: float = 0.01) -> AdditivityBootstrap:
    """Shuffled bootstrap of linear addition (Methods "Statistical tests").

    In each iteration every pair field D(a+b) is compared with D(c) + D(d) for two different
    sites c != d drawn at random, and the angles are averaged over grid and pairs. The additivity is
    significant when the true gamma_global is smaller than the ``level`` quantile of these
    shuffled values (the paper: 400 iterations, 99 %).
    """
    if n_iterations < 1 or not 0 < level < 1:
        raise ValueError(f"need n_iterations >= 1 and 0 < level < 1, got {n_iterations}, {level}")
    singles, pairs, sites = _fields(singles, pairs, pair_sites, resting, remove_resting)
    true = additivity(singles, pairs, sites).gamma_global_deg
    n_sites, n_pairs, n_grid = singles.shape[0], pairs.shape[0], pairs.shape[1]
    c = rng.integers(0, n_sites, size=(n_iterations, n_pairs))
    d = (c + rng.integers(1, n_sites, size=(n_iterations, n_pairs))) % n_sites   # uniform d != c
    shuffled = np.empty(n_iterations)
    chunk = max(1, 2_000_000 // (n_pairs * n_grid))     # bound the temporary arrays
    for start in range(0, n_iterations, chunk):
        stop = min(start + chunk, n_iterations)
        summed = singles[c[start:stop]] + singles[d[start:stop]]      # (it, n_pairs, n_grid, 2)
        angles = _grid_mean(vector_angle(pairs[None], summed))         # (it, n_pairs)
        shuffled[start:stop] = np.degrees(angles).mean(axis=1)
    return AdditivityBootstrap(gamma_global_deg=true, shuffled_deg=shuffled,
                               p_value=float(np.mean(shuffled <= true)),
                               significant=bool(true < np.quantile(shuffled, level)))
