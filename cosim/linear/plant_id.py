"""Identification of the plant FMU at the 10 ms exchange, about an operating point.

Pulse responses: from the operating point (restored for every experiment, see
``cosim.linear.operating.LoopPlant``), α_i is raised by ε for one exchange (the master's
sample-and-hold: the plant holds it over [t_0, t_0 + h)), then held at α* again; the 18
afferents after each exchange give y[k] for k = 1..N. The same with −ε; the central difference
(y₊ − y₋)/(2ε) is the Markov parameter sequence h_k = C A^{k-1} B of the discrete plant
(y[0] does not depend on the pulse: D = 0). The drift of a slowly moving baseline cancels, and
(y₊ + y₋ − 2 y₀)/(y₊ − y₋) measures the nonlinearity at that amplitude. ERA
(``cosim.linear.margins.era_realization``) turns the Markov parameters into a state-space model.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .margins import era_realization, markov_parameters


@dataclass
class PlantModel:
    """The plant's linear model at the exchange rate: inputs α_0..5, outputs the 18 afferents
    (Ib, Ia, II); ``system`` a control.StateSpace with dt = ``h``.

    ``markov``: (18, 6, N + 1) measured Markov parameters; ``realization_error``: worst deviation
    of the ERA model's Markov parameters from them, relative to their largest entry;
    ``nonlinearity``: worst |y₊ + y₋ − 2y₀| / |y₊ − y₋| over the experiments; ``method``: how the
    operating point was restored.
    """
    system: object
    markov: np.ndarray
    h: float
    amplitude: float
    realization_error: float
    nonlinearity: float
    method: str


def _run(plant, alpha, pulse, h, steps):
    inner = plant.plant
    out = np.empty((steps, 18))
    out[0] = inner.exchange(alpha + pulse, h)
    for k in range(1, steps):
        out[k] = inner.exchange(alpha, h)
    return out


def identify_plant(op, *, steps: int = 400, amplitude: float = 1e-3, order: int | None = None,
                   tol: float = 1e-6, max_order: int = 60) -> PlantModel:
    """Identify the plant at operating point ``op`` (``cosim.linear.operating.OperatingPoint``).

    ``steps`` exchanges per pulse experiment (4 s: the slowest modes have decayed by then),
    pulse ``amplitude`` ε on one α_i at a time; ERA ``order`` (None: Hankel singular values
    above ``tol`` times the largest, at most ``max_order``). The plant is left at ``op``.
    """
    plant, alpha, h = op.plant, np.asarray(op.alpha, dtype=float), op.net.block_dt
    plant.restore(op.mark)
    base = _run(plant, alpha, np.zeros(6), h, steps)
    markov = np.zeros((18, 6, steps + 1))
    worst = 0.0
    for i in range(6):
        pulse = np.zeros(6)
        pulse[i] = amplitude
        plant.restore(op.mark)
        up = _run(plant, alpha, pulse, h, steps)
        plant.restore(op.mark)
        down = _run(plant, alpha, -pulse, h, steps)
        diff = up - down
        markov[:, i, 1:] = (diff / (2.0 * amplitude)).T
        worst = max(worst, float(np.max(np.abs(up + down - 2.0 * base)) / np.max(np.abs(diff))))
    plant.restore(op.mark)
    system, error = era_realization(markov, h, order=order, tol=tol, max_order=max_order)
    return PlantModel(system=system, markov=markov, h=h, amplitude=amplitude,
                      realization_error=error, nonlinearity=worst, method=plant.method)


def finite_difference_check(op, model: PlantModel, *, steps: int = 150, amplitude: float = 1e-3,
                            seed: int = 0) -> float:
    """Worst deviation of the model's response from the FMU's own finite difference, relative to
    the response's largest value.

    The input is a random direction d (unit norm) of all six α at once, applied as a step for
    ``steps`` exchanges: a different experiment from the pulses the model was identified from, so
    it checks superposition and the realisation together. FMU response (y(α* + εd) −
    y(α* − εd)) / (2ε), model response Σ_k h_k d.
    """
    plant, alpha, h = op.plant, np.asarray(op.alpha, dtype=float), op.net.block_dt
    d = np.random.default_rng(seed).standard_normal(6)
    d /= np.linalg.norm(d)
    inner = plant.plant
    runs = []
    for sign in (1.0, -1.0):
        plant.restore(op.mark)
        runs.append(np.array([inner.exchange(alpha + sign * amplitude * d, h).copy()
                              for _ in range(steps)]))
    plant.restore(op.mark)
    fmu = (runs[0] - runs[1]) / (2.0 * amplitude)
    mk = markov_parameters(model.system, steps)
    predicted = np.cumsum(np.einsum("pmk,m->kp", mk[:, :, 1:], d), axis=0)
    return float(np.max(np.abs(predicted - fmu)) / np.max(np.abs(fmu)))
