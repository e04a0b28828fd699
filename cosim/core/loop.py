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

import hashlib
import math
from pathlib import Path

import numpy as np
from numba import njit

from brain import kernel

from . import fmi_compiled, plant_watch
from .fmi_compiled import fmi_exchange, fmi_record
from .fmi_layout import FI_N_AFFERENTS, FI_N_INPUTS, FI_N_RECORDED, GET_REAL_FAILED
from .plant import Plant, PlantError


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
        raise _non_finite_alpha(alpha_next, t)
    return alpha_next


def _non_finite_alpha(alpha, t: float) -> CoSimulationError:
    return CoSimulationError(f"brain produced non-finite motoneuron output {alpha} at t = {t:.3f} s")


# Result codes of _exchange_blocks besides the plant's (cosim.core.fmi_compiled.fmi_exchange's)
_NON_FINITE_ALPHA = 1
_NO_VELOCITIES = 2
#: Exchanges per compiled call at most (the rows it returns are buffered for this many): 500, not
#: 100, saves ~1 us per exchange of Python around the calls.
CHUNK_BLOCKS = 500


def _exchange_blocks_for(sources: int):
    """The compiled loop, a closure over ``sources`` (``_inlined_sources``): numba keys its cache on
    the function's own file and its closure's contents, so a change in the kernel or the FMI calls
    it inlines compiles it again instead of loading a stale copy."""

    @njit(cache=True, nogil=True)   # without the GIL: a RunWriter's thread writes meanwhile
    def _exchange_blocks(n, ints, floats, ih, fh, noise, noise_first, plastic, fmi_ints, fmi_vrs, fmi_floats,
                         t_plant, h, alpha, afferents, damping, record, first_block, rows_every, weights_every,
                         act_rows, weight_rows, plant_rows, input_rows, watch):
        """Run ``n`` exchanges of the closed loop in one compiled call; returns (exchanges done,
        result code, plant time, rows kept, weight rows kept).

        Per exchange k (Jacobi, see the module text): the brain (its ``Network.kernel_arrays``)
        advances one block with ``afferents`` (the plant's output at t_k) and the noise
        ``noise[noise_first + k]``; the plant (``Plant.fmi_arrays``) steps from ``t_plant`` by ``h``
        holding ``alpha``, the brain's α of one exchange earlier (with a virtual damper, ``damping``
        not 0 (cosim.linear): max(α + damping · muscle velocities, 0)); then ``alpha`` and
        ``afferents`` take the new values. Row k of ``input_rows`` gets the α sent to the plant, and
        with ``record`` the state at t_{k+1} of the kept exchanges goes to consecutive rows: the
        activities to ``act_rows`` and the recorded outputs to ``plant_rows`` when
        ``first_block + k`` is a multiple of ``rows_every``, the ``plastic`` weights to
        ``weight_rows`` when it is one of ``weights_every`` (a writer's ``due``). A failure stops at the
        exchange where it happened (not counted as done): code ``_NON_FINITE_ALPHA`` (the brain's new
        α, in its ``alpha_out``, is not finite), ``_NO_VELOCITIES`` or the code of fmi_exchange /
        fmi_record. Before each exchange the plant's time goes to ``watch[1]`` and ``watch[2]``
        counts one more (``cosim.core.plant_watch``: a supervisor sees a hung or crashed step).
        """
        if sources < 0:  # never; its use keeps ``sources`` in the closure, so in the cache key
            return 0, 0, t_plant, 0, 0
        alpha_out = kernel._seg(floats, fh, kernel.FloatSeg.ALPHA_OUT)
        act = kernel._seg(floats, fh, kernel.FloatSeg.ACT)
        w = kernel._seg(floats, fh, kernel.FloatSeg.W)
        n_in, n_aff, n_rec = fmi_ints[FI_N_INPUTS], fmi_ints[FI_N_AFFERENTS], fmi_ints[FI_N_RECORDED]
        plant_afferents = fmi_floats[3 * n_in:3 * n_in + n_aff]
        plant_row = fmi_floats[3 * (n_in + n_aff + n_rec):]
        noisy = noise.shape[1] > 0
        sent = np.empty(alpha.size)
        kept, kept_weights = 0, 0
        for k in range(n):
            kernel.step_block(ints, floats, ih, fh, noise[noise_first + k if noisy else 0], afferents)
            total = 0.0
            for i in range(alpha_out.size):
                total += alpha_out[i]
            if not math.isfinite(total):
                return k, _NON_FINITE_ALPHA, t_plant, kept, kept_weights
            if damping != 0.0:
                code = fmi_record(fmi_ints, fmi_vrs, fmi_floats)
                if code:
                    return k, code, t_plant, kept, kept_weights
                for i in range(sent.size):
                    v = plant_row[12 + i]
                    if not math.isfinite(v):
                        return k, _NO_VELOCITIES, t_plant, kept, kept_weights
                    sent[i] = max(alpha[i] + damping * v, 0.0)
            else:
                sent[:] = alpha
            watch[1] = t_plant
            watch[2] += 1.0
            code = fmi_exchange(fmi_ints, fmi_vrs, fmi_floats, sent, t_plant, h)
            if code == 0 or code >= GET_REAL_FAILED:  # the step was made
                t_plant += h
            if code:
                return k, code, t_plant, kept, kept_weights
            afferents[:] = plant_afferents
            alpha[:] = alpha_out
            input_rows[k] = sent
            if record:   # (the plant's record first: a failure there keeps nothing of exchange k)
                if (first_block + k) % rows_every == 0:
                    code = fmi_record(fmi_ints, fmi_vrs, fmi_floats)
                    if code:
                        return k, code, t_plant, kept, kept_weights
                    act_rows[kept] = act
                    plant_rows[kept] = plant_row
                    kept += 1
                if (first_block + k) % weights_every == 0:
                    for i in range(plastic.size):
                        weight_rows[kept_weights, i] = w[plastic[i]]
                    kept_weights += 1
        return n, 0, t_plant, kept, kept_weights

    return _exchange_blocks


def _inlined_sources() -> int:
    """A hash of the sources the compiled loop inlines: brain.kernel and cosim.core.fmi_compiled."""
    digest = hashlib.sha256()
    for module in (kernel, fmi_compiled):
        digest.update(Path(module.__file__).read_bytes())
    return int.from_bytes(digest.digest()[:7], "little")


_exchange_blocks = _exchange_blocks_for(_inlined_sources())


class ClosedLoop:
    """Advance a plant and a brain (``brain.Network``) together, in compiled calls of up to
    ``CHUNK_BLOCKS`` exchanges (``_exchange_blocks``: the FMU's own functions and the brain's
    kernel in one loop).

    ``plant``: a ``cosim.core.plant.Plant``, or an object whose ``plant`` is one (the master's
    interface of ``cosim.linear``: ``afferents()``, ``record()``, ``RECORDED_OUTPUT_NAMES`` and
    optionally ``damping``, a virtual damper's gain on the muscle velocities, and
    ``log_inputs(rows, h)``, which receives the α sent to the plant, one row per exchange).
    ``writer`` (a ``cosim.core.record.RunWriter`` or None) receives one row per exchange.
    """

    def __init__(self, plant, brain, writer=None):
        self.plant = plant
        self.brain = brain
        self.writer = writer
        self.h = brain.block_dt
        self._alpha = initial_alpha(brain)
        self._afferents = np.array(plant.afferents(), dtype=float)
        # one compiled call's rows (the writer may be attached later)
        self._rows = tuple(np.empty((CHUNK_BLOCKS, width)) for width in (
            brain.n_units, brain.plastic_weights.size, len(plant.RECORDED_OUTPUT_NAMES), self._alpha.size))
        self.t = 0.0
        self.blocks = 0

    def run(self, n_blocks: int, *, target_xy=(math.nan, math.nan), sp=None):
        """Run ``n_blocks`` exchanges with the current S_P target; record each one."""
        plant, brain, writer, h = self.plant, self.brain, self.writer, self.h
        fmu = plant if isinstance(plant, Plant) else plant.plant
        if fmu._closed:
            raise PlantError("the plant has been closed")
        fmu.check_step(h)
        damping = float(getattr(plant, "damping", 0.0))
        log_inputs = getattr(plant, "log_inputs", None)
        target = np.asarray(target_xy, dtype=float)
        sp_row = np.full(6, np.nan) if sp is None else np.asarray(sp, dtype=float)
        act_rows, weight_rows, plant_rows, input_rows = self._rows
        arrays, plastic = brain.kernel_arrays(), brain.plastic_indices
        fmi_arrays = fmu.fmi_arrays
        sampling = (writer.sample_every, writer.weights_every) if writer is not None else (1, 1)
        left = n_blocks
        while left > 0:
            noise, first, available = brain.noise_blocks()
            n = min(left, available, CHUNK_BLOCKS)
            with plant_watch.in_call("fmi2DoStep", fmu._time):
                done, code, fmu._time, kept, kept_weights = _exchange_blocks(
                    n, *arrays, noise, first, plastic, *fmi_arrays, fmu._time, h, self._alpha,
                    self._afferents, damping, writer is not None,
                    writer.blocks if writer is not None else 0, *sampling,
                    act_rows, weight_rows, plant_rows, input_rows, plant_watch.WATCH)
            brain.noise_used(done + (code != 0))  # a failed exchange has stepped the brain
            if writer is not None and done:
                t = (self.blocks + np.arange(1, done + 1)) * h
                writer.append_blocks(t, act_rows[:kept], weight_rows[:kept_weights], plant_rows[:kept],
                                     target, sp_row)
            if log_inputs is not None and done:
                log_inputs(input_rows[:done], h)
            self.blocks += done
            self.t = self.blocks * h
            left -= done
            if code == _NON_FINITE_ALPHA:
                raise _non_finite_alpha(brain.alpha_out, self.t)
            if code == _NO_VELOCITIES:
                raise CoSimulationError("virtual damping needs the muscle velocities, which the "
                                        "plant's port map does not provide")
            if code:
                fmu.raise_exchange_error(code, h)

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
