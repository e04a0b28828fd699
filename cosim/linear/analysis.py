"""The arm-and-brain loop broken at the muscle inputs: L(z) = −z⁻¹ B(z) P(z) (6×6), its margins,
the slope multiplier at which it loses stability, and the multiplier for a target phase margin.

P: the identified plant (``plant_id``), B: the lifted brain (``brain_model``, reduced by ERA),
z⁻¹: the plant holds the brain's output of the previous exchange (``cosim.core.loop``). The loop is
closed with a + sign in the co-simulation (u = z⁻¹BP u), hence the minus sign for
python-control's negative-feedback convention; the closed-loop poles are those of the
co-simulation's linearisation at the 10 ms exchange.

Slope multiplier k: ``Network.set_gain(k, k)`` (β of M and S_A; S_P's pattern follows, as in
``sp_pattern_from_II``), or on the M or the S_A slopes alone (``knob``,
``cosim.linear.operating.slope_scales``). Every evaluation at a new k re-finds the operating point (which moves
with k) and re-identifies plant and brain there.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

from .brain_model import BrainModel, LinearisationError, linearise_brain
from .margins import (
    closed_loop_poles,
    disk_margin,
    frequency_grid,
    frequency_response,
    negative_feedback_loop,
    singular_values,
    system_margins,
)
from .operating import LoopState, OperatingPoint, OperatingPointError, operating_point
from .plant_id import PlantModel, identify_plant

MUSCLES = tuple(f"alpha{i}" for i in range(6))


@dataclass
class LoopModel:
    """The linearised loop at one operating point."""
    op: OperatingPoint
    plant: PlantModel
    brain: BrainModel
    L: object                 # control.StateSpace, 6x6, dt = 0.01 s, negative-feedback convention
    poles: np.ndarray         # closed-loop poles (z-plane), largest modulus first

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(self.poles)))

    @property
    def growth_per_s(self) -> float:
        """Growth rate σ = ln ρ / h (1/s) of the least stable closed-loop mode: a disturbance
        grows as e^{σt} (decays for σ < 0)."""
        return math.log(self.spectral_radius) / self.L.dt

    def least_stable_pairs(self, n: int = 3) -> list:
        """(radius per exchange, frequency Hz) of the ``n`` least stable oscillatory pole pairs
        (one pole of each conjugate pair, Im > 0), least stable first."""
        upper = self.poles[self.poles.imag > 1e-12]
        upper = upper[np.argsort(-np.abs(upper))][:n]
        return [(float(abs(p)), float(np.angle(p)) / (2.0 * math.pi * self.L.dt)) for p in upper]

    def oscillatory_radius(self, min_hz: float = 0.0) -> float:
        """Largest modulus of the closed-loop poles whose frequency is at least ``min_hz``
        (all poles for 0): with ``min_hz`` > 0, the real and very slow poles of a drift are left
        out (an untrained network creeps instead of holding a pose; that is not an oscillation)."""
        freq = np.abs(np.angle(self.poles)) / (2.0 * math.pi * self.L.dt)
        chosen = self.poles[freq >= min_hz]
        return float(np.max(np.abs(chosen))) if chosen.size else 0.0

    @property
    def critical_frequency_hz(self) -> float:
        """Frequency of the least stable closed-loop pole (of the pair with positive angle)."""
        top = self.poles[np.argsort(-np.abs(self.poles))]
        lead = top[np.abs(top) >= np.abs(top[0]) - 1e-9]
        angle = float(np.max(np.abs(np.angle(lead))))
        return angle / (2.0 * math.pi * self.L.dt)


def loop_model(op: OperatingPoint, *, slope_scale: float = 1.0, plant_model=None,
               **plant_options) -> LoopModel:
    """Identify the plant and linearise the brain at ``op``; assemble L and its closed loop.

    ``slope_scale`` multiplies the M and S_A slopes in the brain's linear model only (the
    operating point stays): used to interpolate between operating points, not for the onset.
    """
    op.restore()
    pm = plant_model if plant_model is not None else identify_plant(op, **plant_options)
    bm = linearise_brain(op.net, op.afferents, slope_scale=slope_scale)
    L = negative_feedback_loop(pm.system, bm.reduced, delay_samples=1)
    return LoopModel(op=op, plant=pm, brain=bm, L=L, poles=closed_loop_poles(L))


def margins_report(model: LoopModel, omega=None) -> dict:
    """Loop-at-a-time margins per muscle channel, their worst case, the multiloop disk margin,
    the peak singular value and the closed-loop stability of ``model``."""
    omega = frequency_grid(model.L.dt) if omega is None else np.asarray(omega)
    m = system_margins(model.L, omega)
    per_channel = dict(zip(MUSCLES, m["loop_at_a_time"]))
    worst = {key: min(c[key] for c in per_channel.values())
             for key in ("gain_margin", "phase_margin_deg", "delay_margin_s", "disk_margin")}
    sv = singular_values(frequency_response(model.L, omega))
    peak = int(np.argmax(sv[:, 0]))
    return {
        "loop_at_a_time": per_channel,
        "worst_channel": worst,
        "multiloop_disk": m["multiloop_disk"],
        "max_singular_value": float(sv[peak, 0]),
        "max_singular_value_rad_s": float(omega[peak]),
        "closed_loop_stable": m["closed_loop_stable"],
        "spectral_radius": model.spectral_radius,
        "least_stable_pole_hz": model.critical_frequency_hz,
    }


@dataclass
class GainSearch:
    """Closed-loop spectral radius as a function of the slope multiplier, memoised.

    ``drift_hz`` > 0 restricts the search to oscillations: poles slower than ``drift_hz`` are
    left out of the radius (``LoopModel.oscillatory_radius``) and frequencies below it out of
    the disk margin (used by ``cosim.linear.gain`` for untrained networks, which drift).
    """
    start: LoopState
    target_xy: tuple = (0.3, 0.3)
    knob: str = "both"
    drift_hz: float = 0.0
    plant_options: dict = field(default_factory=dict)
    models: dict = field(default_factory=dict)
    failures: dict = field(default_factory=dict)
    report: object = None          # callable(text) told about every new evaluation, or None

    def model(self, k: float) -> LoopModel:
        key = round(float(k), 10)
        if key not in self.models:
            wall = time.perf_counter()
            op = operating_point(self.start, key, target_xy=self.target_xy, knob=self.knob)
            self.models[key] = loop_model(op, **self.plant_options)
            if self.report is not None:
                self.report(f"k = {key:.4f}: at rest after {op.settle_s:.0f} s simulated, "
                            f"closed-loop radius {self.models[key].spectral_radius:.5f} per 10 ms "
                            f"({time.perf_counter() - wall:.1f} s)")
        return self.models[key]

    def radius(self, k: float) -> float:
        return self.model(k).oscillatory_radius(self.drift_hz)

    def radius_or_none(self, k: float):
        """The spectral radius at k, or None where no operating point is found (the reason is
        kept in ``failures``)."""
        key = round(float(k), 10)
        if key not in self.failures:
            try:
                return self.radius(key)
            except OperatingPointError as error:
                self.failures[key] = str(error)
        return None

    def onset(self, k0: float = 1.0, *, rtol: float = 2e-3, factor: float = 1.25,
              k_min: float = 0.05, k_max: float = 20.0) -> dict:
        """The multiplier k* where the least stable closed-loop pole reaches the unit circle,
        bracketed from ``k0`` by steps of ``factor``, then Brent's method to ``rtol``; and the
        frequency of that pole there (Hz)."""
        lo = hi = float(k0)
        if self.radius(k0) < 1.0:
            while self.radius_or_none(hi) is not None and self.radius(hi) < 1.0:
                lo, hi = hi, hi * factor
                if hi > k_max:
                    raise LinearisationError(f"the loop stays stable up to multiplier {k_max:g}")
            if self.radius_or_none(hi) is None:
                raise LinearisationError(
                    f"the loop is stable up to multiplier {lo:g}, but at {hi:g} it does not come "
                    f"to rest even with virtual damping, so no onset can be bracketed "
                    f"(the first evaluation found: {self.failures[round(hi, 10)]})")
        else:
            while self.radius(lo) >= 1.0:
                lo, hi = lo / factor, lo
                if lo < k_min:
                    raise LinearisationError(f"the loop is unstable down to multiplier {k_min:g}")
        k_star = brentq(lambda k: self.radius(k) - 1.0, lo, hi, rtol=rtol, xtol=1e-6)
        m = self.model(k_star)
        return {"onset_multiplier": float(k_star), "onset_frequency_hz": m.critical_frequency_hz,
                "bracket": [lo, hi], "evaluations": len(self.models)}

    def disk_phase_margin(self, k: float) -> float:
        """Multiloop disk-based phase margin (deg) at multiplier k: the phase every muscle
        channel can take at once, independently, with the closed loop still stable."""
        m = self.model(k)
        omega = frequency_grid(m.L.dt)
        omega = omega[omega >= 2.0 * math.pi * self.drift_hz]
        return disk_margin(frequency_response(m.L, omega), omega,
                           self.radius(k) < 1.0)["disk_phase_margin_deg"]

    def multiplier_for_phase_margin(self, target_deg: float, k_hi: float, *,
                                    k_lo: float | None = None, rtol: float = 2e-3) -> dict:
        """Multiplier k below the onset ``k_hi`` whose multiloop disk phase margin is
        ``target_deg`` (it falls to 0 at the onset). The classical loop-at-a-time phase margin
        does not serve here: most muscle channels have no gain crossover at all."""
        if not 0.0 < target_deg < 90.0:
            raise LinearisationError(f"a disk phase margin must lie in (0, 90) deg, got {target_deg:g}")
        lo = 0.8 * k_hi if k_lo is None else k_lo      # 10 deg lies near 0.85 k* (static, arm6)
        while self.disk_phase_margin(lo) < target_deg:
            lo *= 0.8
            if lo < 1e-2:
                raise LinearisationError(f"no multiplier gives a phase margin of {target_deg:g} deg")
        k = brentq(lambda x: self.disk_phase_margin(x) - target_deg, lo, k_hi, rtol=rtol, xtol=1e-6)
        return {"multiplier": float(k), "disk_phase_margin_deg": self.disk_phase_margin(k)}
