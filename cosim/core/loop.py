"""The co-simulation master: the 10 ms exchange between the plant FMU and the brain.

Scheme (Jacobi): over each exchange interval [t_k, t_k + h) the brain and the plant advance
side by side. The brain receives the afferents the plant output at t_k; the plant holds the
motoneuron activity the brain produced one exchange earlier.

Delays. The paper's afferent→A and α→muscle connections have 20 ms transmission delays. Every
signal crossing the FMI boundary is sampled at an exchange instant and held for one exchange
interval h = 10 ms, which by itself delays the signal by h/2 = 5 ms on average (zero-order hold).
The brain therefore applies the remaining ``20 ms - h/2 = 15 ms`` itself
(``exchange_hold_compensation``), so that the mean effective delay, counting the exchange, is the
paper's 20 ms on each path (with a ±h/2 jitter that a 10 ms exchange cannot avoid):

* afferents: the sample taken at t_k drives A from t_k + 15 ms to t_k + 25 ms (mean 20 ms);
* motor: the plant holds, on [t_k, t_k + h), the α activity of t_k - 15 ms (mean delay 20 ms).
"""
from __future__ import annotations

import math

import numpy as np


def exchange_hold_compensation(delay: float, block_dt: float) -> float:
    """Brain-side part of a plant-side transmission delay: ``delay - block_dt / 2``.

    The sample-and-hold of the exchange supplies the other ``block_dt / 2`` on average, so the
    mean effective delay equals ``delay``. Raises if the delay is shorter than the hold.
    """
    brain_side = delay - 0.5 * block_dt
    if brain_side < 0:
        raise CoSimulationError(f"a {1e3 * delay:g} ms delay is shorter than half the "
                                f"{1e3 * block_dt:g} ms exchange interval")
    return round(brain_side, 12)


class CoSimulationError(RuntimeError):
    """The closed loop cannot continue (non-finite brain output, plant failure)."""


def initial_alpha(brain) -> np.ndarray:
    """The α the plant holds over the first exchange [0, h): before t = 0 the α history equals
    the α units' initial activity (a new float array)."""
    return np.array(brain.activities[brain.populations["alpha"]], dtype=float)


def brain_exchange(brain, afferents, t: float) -> np.ndarray:
    """The brain's side of one exchange: advance one block from t_k = ``t`` with the afferents the
    plant output at t_k; return the α the plant holds over the next exchange. Raises
    ``CoSimulationError`` on a non-finite α (``t`` names the exchange in the message)."""
    alpha_next = brain.step_block(afferents)
    if not math.isfinite(float(alpha_next.sum())):
        raise CoSimulationError(
            f"brain produced non-finite motoneuron output {alpha_next} at t = {t:.3f} s")
    return alpha_next


class ClosedLoop:
    """Advance a plant (``cosim.core.plant.Plant``) and a brain (``brain.Network``) together.

    ``writer`` (a ``cosim.core.record.RunWriter`` or None) receives one row per exchange.
    """

    def __init__(self, plant, brain, writer=None):
        self.plant = plant
        self.brain = brain
        self.writer = writer
        self.h = brain.block_dt
        self._alpha = initial_alpha(brain)
        self._afferents = np.array(plant.afferents(), dtype=float)
        self._plant_row = np.empty(len(plant.RECORDED_OUTPUT_NAMES))
        self.t = 0.0
        self.blocks = 0

    def run(self, n_blocks: int, *, target_xy=(math.nan, math.nan), sp=None, on_block=None):
        """Run ``n_blocks`` exchanges with the current S_P target; record each one.

        ``on_block(loop)`` is called after every exchange (progress bars use it sparsely).
        """
        plant, brain, writer, h = self.plant, self.brain, self.writer, self.h
        target = np.asarray(target_xy, dtype=float)
        sp_row = np.full(6, np.nan) if sp is None else np.asarray(sp, dtype=float)
        alpha = self._alpha
        afferents = self._afferents
        plant_row = self._plant_row
        for _ in range(n_blocks):
            alpha_next = brain_exchange(brain, afferents, self.t)
            afferents = plant.exchange(alpha, h)
            alpha = np.array(alpha_next, dtype=float)
            self.blocks += 1
            self.t = self.blocks * h
            if writer is not None:
                writer.append_block(self.t, brain.activities, brain.plastic_weights,
                                    plant.record(plant_row), target, sp_row)
            if on_block is not None:
                on_block(self)
        self._alpha = alpha
        self._afferents = np.array(afferents, dtype=float)

    def signals(self) -> dict:
        """The signals the loop holds between two exchanges (for a checkpoint): the α the plant
        gets next and the afferents the brain gets next."""
        return {"alpha": self._alpha.copy(), "afferents": self._afferents.copy()}

    def restore(self, alpha, afferents, blocks: int) -> None:
        """Continue from a checkpoint: the held ``signals`` and the exchanges done so far (the
        brain's and the plant's own states are restored by their ``set_state`` and
        ``deserialize_state``)."""
        self._alpha = np.array(alpha, dtype=float)
        self._afferents = np.array(afferents, dtype=float)
        self.blocks = int(blocks)
        self.t = self.blocks * self.h
