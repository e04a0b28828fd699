"""Validation of the predicted oscillation onset against the nonlinear co-simulation.

For each slope multiplier k the loop starts from the same state (rest at the start pose, or
the end of a training run), holds the target with noise off, plasticity frozen and ACT's
outputs cut (as for the linearisation: ``operating.prepare_hold``) for ``seconds``, and the
hand's oscillation is measured over the second half:

* amplitude: half the peak-to-peak excursion of the hand (largest of x and y), metres;
* growth: amplitude of the last quarter over the quarter before it (1: sustained);
* frequency: peak of the Hann-windowed spectrum of the detrended hand coordinates, zero-padded
  ×16 and refined by parabolic interpolation.

Two simulated onsets:

* local (:func:`local_onset`): from the equilibrium at each k, one exchange with α* + 10⁻³,
  then the undamped loop runs free; the growth rate of the hand's deviation crosses zero at the
  onset. This is the quantity the linearisation predicts.
* reach and hold (:func:`simulated_onset`): past a supercritical Hopf bifurcation the limit cycle's squared amplitude grows
linearly with k − k*; k* is where the straight line through the squared amplitudes of the
sustained oscillations nearest the onset (at most 3) crosses zero. This is slow (tens of
simulated seconds per multiplier), so it is a function for ``benchmarks/validate_linear.py``
rather than part of the test suite.
"""
from __future__ import annotations

import numpy as np

from ..loop import ClosedLoop
from .operating import LoopState, prepare_hold

SUSTAINED_GROWTH = 0.8
"""Growth ratio above which an oscillation counts as sustained."""
MIN_AMPLITUDE_M = 1e-4
"""Smaller oscillations count as none (0.1 mm)."""


def hold(start: LoopState, multiplier: float, *, target_xy=(0.3, 0.3), seconds: float = 20.0):
    """Hand trajectory (n_blocks, 2) of the nonlinear loop holding ``target_xy`` at slope
    multiplier k from ``start`` (:func:`cosim.linear.operating.prepare_hold`)."""
    prepare_hold(start, multiplier, target_xy)
    net, plant = start.net, start.plant
    loop = ClosedLoop(plant, net)
    hands = np.empty((round(seconds / net.block_dt), 2))
    for i in range(hands.shape[0]):
        loop.run(1)
        hands[i] = plant.record()[0:2]
    return hands


def oscillation(hands, dt: float) -> dict:
    """Amplitude (m), growth ratio and dominant frequency (Hz) of the second half of ``hands``."""
    half = hands[hands.shape[0] // 2:]
    q = half.shape[0] // 2
    amp = 0.5 * float(np.max(np.ptp(half, axis=0)))
    late = 0.5 * float(np.max(np.ptp(half[q:], axis=0)))
    early = 0.5 * float(np.max(np.ptp(half[:q], axis=0)))
    x = half - half.mean(axis=0)
    window = np.hanning(x.shape[0])[:, None]
    n_fft = 16 * x.shape[0]
    spectrum = np.sum(np.abs(np.fft.rfft(x * window, n=n_fft, axis=0)) ** 2, axis=1)
    spectrum[0] = 0.0
    k = int(np.argmax(spectrum))
    if 0 < k < spectrum.size - 1:
        a, b, c = np.log(spectrum[k - 1:k + 2] + 1e-300)
        k = k + 0.5 * (a - c) / (a - 2 * b + c)
    return {"amplitude_m": amp, "growth": late / early if early > 0 else 0.0,
            "frequency_hz": float(k / (n_fft * dt))}


def simulated_onset(start: LoopState, multipliers, *, target_xy=(0.3, 0.3),
                    seconds: float = 20.0) -> dict:
    """Sweep the multipliers; return each one's oscillation and the Hopf-fit onset k* with the
    frequency of the sustained oscillation nearest it."""
    rows = []
    for k in sorted(float(m) for m in multipliers):
        hands = hold(start, k, target_xy=target_xy, seconds=seconds)
        row = {"multiplier": k, **oscillation(hands, start.net.block_dt)}
        row["sustained"] = bool(row["growth"] > SUSTAINED_GROWTH
                                and row["amplitude_m"] > MIN_AMPLITUDE_M)
        rows.append(row)
    sustained = [r for r in rows if r["sustained"]]
    out = {"sweep": rows, "onset_multiplier": None, "onset_frequency_hz": None}
    if len(sustained) >= 2:
        near = sustained[:3]
        ks = np.array([r["multiplier"] for r in near])
        a2 = np.array([r["amplitude_m"] ** 2 for r in near])
        slope, intercept = np.polyfit(ks, a2, 1)
        out["onset_multiplier"] = float(-intercept / slope) if slope > 0 else None
        out["onset_frequency_hz"] = near[0]["frequency_hz"]
    return out


def local_growth(op, *, seconds: float = 30.0, kick: float = 1e-3) -> dict:
    """Growth rate (1/s) and frequency (Hz) of a small disturbance of the equilibrium ``op``
    (``cosim.linear.operating.OperatingPoint``) in the undamped nonlinear loop: one exchange
    with α* + ``kick``, then the loop runs free; the rate is the slope of the log of the hand's
    per-second peak deviation over the last two thirds."""
    net, plant = op.net, op.plant
    op.restore()
    plant.plant.exchange(op.alpha + kick, net.block_dt)
    loop = ClosedLoop(plant, net)
    per_second = round(1.0 / net.block_dt)
    dev = np.empty((round(seconds) * per_second, 2))
    for i in range(dev.shape[0]):
        loop.run(1)
        dev[i] = plant.record()[0:2] - op.hand
    op.restore()
    peaks = np.max(np.abs(dev).reshape(-1, per_second, 2), axis=(1, 2))
    first = peaks.size // 3
    t = np.arange(first, peaks.size)
    rate = float(np.polyfit(t, np.log(peaks[first:]), 1)[0])
    return {"growth_per_s": rate, "frequency_hz": oscillation(dev, net.block_dt)["frequency_hz"]}


def local_onset(search, multipliers, **options) -> dict:
    """Growth rate of a small disturbance at each multiplier (the equilibria of ``search``, a
    ``cosim.linear.analysis.GainSearch``) and the multiplier where it crosses zero (linear
    interpolation between the two bracketing multipliers), with the frequency there."""
    rows = []
    for k in sorted(float(m) for m in multipliers):
        rows.append({"multiplier": k, **local_growth(search.model(k).op, **options)})
    out = {"sweep": rows, "onset_multiplier": None, "onset_frequency_hz": None}
    for a, b in zip(rows, rows[1:]):
        if a["growth_per_s"] < 0.0 <= b["growth_per_s"]:
            w = -a["growth_per_s"] / (b["growth_per_s"] - a["growth_per_s"])
            out["onset_multiplier"] = a["multiplier"] + w * (b["multiplier"] - a["multiplier"])
            out["onset_frequency_hz"] = a["frequency_hz"] + w * (b["frequency_hz"] - a["frequency_hz"])
            break
    return out
