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

* local (:func:`local_onset`): from the equilibrium at each k, one exchange with α* + 10⁻²·d,
  then the undamped loop runs free; the growth rate of the hand's deviation crosses zero at the
  onset. This is the quantity the linearisation predicts (rate ln ρ / h at every k, not only
  its zero).
* reach and hold (:func:`simulated_onset`): past a supercritical Hopf bifurcation the limit
  cycle's squared amplitude grows linearly with k − k*; k* is where the straight line through
  the squared amplitudes of the sustained oscillations nearest the onset (at most 3) crosses
  zero. A reach ends wherever its transient lands, so where a large limit cycle coexists with a
  stable equilibrium this finds the cycle's fold, not the linear onset.

Both are slow at the scale of the test suite (tens of simulated seconds per multiplier): they
serve ``benchmarks/validate_linear.py``; the tests use :func:`local_growth` at two multipliers.
"""
from __future__ import annotations

import numpy as np

from ..core.loop import ClosedLoop
from .operating import LoopState, prepare_hold, slope_scales


class ValidationError(RuntimeError):
    """A validation run cannot measure what was asked (the message says why)."""


SUSTAINED_GROWTH = 0.95
"""Growth ratio (last quarter of the hold over the quarter before: 15 s each for the default
120 s hold) above which an oscillation counts as sustained. After a reach, a large oscillation
can take tens of seconds to die out (configuration 1 after training, docs/linear.md)."""
MIN_AMPLITUDE_M = 1e-4
"""Smaller oscillations count as none (0.1 mm)."""


def _run_hands(loop, seconds: float) -> np.ndarray:
    hands = np.empty((round(seconds / loop.h), 2))
    for i in range(hands.shape[0]):
        loop.run(1)
        hands[i] = loop.plant.record()[0:2]
    return hands


def hold(start: LoopState, multiplier: float, *, target_xy=(0.3, 0.3), seconds: float = 120.0,
         knob: str = "both"):
    """Hand trajectory (n_blocks, 2) of the nonlinear loop holding ``target_xy`` at slope
    multiplier k (on the slopes of ``knob``) from ``start``
    (:func:`cosim.linear.operating.prepare_hold`)."""
    prepare_hold(start, multiplier, target_xy, knob)
    return _run_hands(ClosedLoop(start.plant, start.net), seconds)


def continuation(search, multipliers, *, from_equilibrium: bool = True, seconds: float = 120.0,
                 kick: float = 1e-4, seed: int = 0) -> list:
    """Follow the attractor the loop is on while k steps through ``multipliers`` (in the order
    given) without restarting: after each ``seconds`` segment the slopes and S_P's pattern are
    switched to the next multiplier and the run goes on from its state.

    The first segment starts at the equilibrium of the first multiplier (``search``, a
    ``cosim.linear.analysis.GainSearch``) with α* + ``kick``·d for one exchange
    (``from_equilibrium``, as :func:`local_growth`), or with the reach of :func:`hold`. Stepping
    up from an equilibrium follows the branch born at the linear onset; stepping down from a
    reach's oscillation finds where that oscillation ceases to exist. Returns one
    :func:`oscillation` row per multiplier."""
    start, ks = search.start, [float(k) for k in multipliers]
    patterns = {k: prepare_hold(start, k, search.target_xy, search.knob) for k in ks}
    if from_equilibrium:
        op = search.model(ks[0]).op
        op.restore()
        d = np.random.default_rng(seed).standard_normal(6)
        op.plant.plant.exchange(op.alpha + kick * d / np.linalg.norm(d), op.net.block_dt)
    else:
        prepare_hold(start, ks[0], search.target_xy, search.knob)
    net = start.net
    loop = ClosedLoop(start.plant, net)
    rows = []
    for k in ks:
        net.set_gain(*slope_scales(k, search.knob))
        net.set_sp_target(patterns[k])
        row = {"multiplier": k, **oscillation(_run_hands(loop, seconds), net.block_dt)}
        row["sustained"] = bool(row["growth"] > SUSTAINED_GROWTH
                                and row["amplitude_m"] > MIN_AMPLITUDE_M)
        rows.append(row)
    return rows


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
                    seconds: float = 120.0, knob: str = "both") -> dict:
    """Sweep the multipliers (reach and hold, :func:`hold`); return each one's oscillation and
    the Hopf-fit onset k* with the frequency of the sustained oscillation nearest it.

    The fit uses the sustained oscillations of one branch: the first (lowest k) and those after
    it within 20 % of its frequency, at most 3 (a differently timed oscillation is another
    branch, not the same cycle grown). ``bracket``: the last multiplier without and the first
    with a sustained oscillation. ``branch``: "hopf" when the fitted k* lies in the bracket or
    within one sweep step below it (the cycle grows from zero amplitude there: a supercritical
    onset, whose k* is reported), "jump" when it lies further below (the first cycle already has
    a finite amplitude: a subcritical branch or
    another attractor, which the reach lands on; no k* is reported, the bracket says where),
    "unbracketed" when even the lowest multiplier oscillates, or None without two sustained
    oscillations."""
    rows = []
    for k in sorted(float(m) for m in multipliers):
        hands = hold(start, k, target_xy=target_xy, seconds=seconds, knob=knob)
        row = {"multiplier": k, **oscillation(hands, start.net.block_dt)}
        row["sustained"] = bool(row["growth"] > SUSTAINED_GROWTH
                                and row["amplitude_m"] > MIN_AMPLITUDE_M)
        rows.append(row)
    sustained = [r for r in rows if r["sustained"]]
    out = {"sweep": rows, "onset_multiplier": None, "onset_frequency_hz": None,
           "bracket": None, "branch": None, "first_cycle_frequency_hz": None}
    if sustained:
        first = sustained[0]
        quiet = [r["multiplier"] for r in rows if r["multiplier"] < first["multiplier"]]
        out["bracket"] = [quiet[-1] if quiet else None, first["multiplier"]]
        f0 = out["first_cycle_frequency_hz"] = first["frequency_hz"]
        near = [r for r in sustained if abs(r["frequency_hz"] - f0) <= 0.2 * f0][:3]
        if not quiet:
            out["branch"] = "unbracketed"       # sustained at every multiplier of the sweep
        elif len(near) >= 2:
            ks = np.array([r["multiplier"] for r in near])
            a2 = np.array([r["amplitude_m"] ** 2 for r in near])
            slope, intercept = np.polyfit(ks, a2, 1)
            k_fit = float(-intercept / slope) if slope > 0 else -np.inf
            # within one sweep step below the bracket: the resolution of the sweep
            low = 2.0 * quiet[-1] - first["multiplier"]
            out["branch"] = "hopf" if low <= k_fit <= first["multiplier"] else "jump"
            if out["branch"] == "hopf":
                out["onset_multiplier"] = k_fit
                out["onset_frequency_hz"] = f0
    return out


def _deviation(op, pulse, seconds: float) -> np.ndarray:
    """Hand trajectory (n_blocks, 2) of the undamped loop from ``op`` after one exchange with
    α* + ``pulse``; ``op`` is restored afterwards."""
    op.restore()
    op.plant.plant.exchange(op.alpha + pulse, op.net.block_dt)
    hands = _run_hands(ClosedLoop(op.plant, op.net), seconds)
    op.restore()
    return hands


def local_growth(op, *, seconds: float = 30.0, kick: float = 1e-2, skip_s: float | None = None,
                 linear_m: float = 1e-3, floor_m: float = 1e-12, seed: int = 0) -> dict:
    """Growth rate σ (1/s) and frequency (Hz) of a small disturbance of the equilibrium ``op``
    (``cosim.linear.operating.OperatingPoint``) in the undamped nonlinear loop.

    One exchange with α* + ``kick``·d (d a unit direction of the six α, random with ``seed``),
    then the loop runs free for ``seconds``; the deviation is taken from the same run without
    the kick (so the equilibrium's own residual motion cancels). Only the part before the
    deviation first exceeds ``linear_m`` (a growing disturbance saturates into the limit cycle)
    or, after its peak, falls below ``floor_m`` (10⁴ times the rounding of a 0.3 m hand
    coordinate, where a decayed disturbance drowns) is used. σ is the slope of log |δhand|
    through its local maxima after ``skip_s`` (default a third of that part, so that the faster
    modes have died out), or through every sample when it does not oscillate; the frequency is
    the spectral peak of that part's second half (:func:`oscillation`). The kick (10⁻² of
    α ≈ 0.17) keeps the plant's response linear to ~0.3 % (its second-order residual is
    2.6·10⁻⁴ at 10⁻³). The linearisation predicts σ = ln ρ / h for the spectral radius ρ per
    exchange h (``LoopModel.growth_per_s``).
    """
    d = np.random.default_rng(seed).standard_normal(6)
    d *= kick / np.linalg.norm(d)
    h = op.net.block_dt
    dev = _deviation(op, d, seconds) - _deviation(op, np.zeros(6), seconds)
    size = np.max(np.abs(dev), axis=1)
    t = h * np.arange(1, size.size + 1)
    linear = np.cumsum(size > linear_m) == 0
    peak = int(np.argmax(np.where(linear, size, 0.0)))
    drowned = (size < floor_m) & (np.arange(size.size) > peak)
    usable = linear & (np.cumsum(drowned) == 0)
    end = t[usable][-1] if usable.any() else 0.0
    late = usable & (t >= (end / 3.0 if skip_s is None else skip_s))
    if np.count_nonzero(late) < 2:
        raise ValidationError(f"the disturbance stays between {floor_m:g} and {linear_m:g} m "
                              f"for only {end:.2f} s: change the kick ({kick:g})")
    inner = np.flatnonzero(late[1:-1] & (size[1:-1] >= size[:-2]) & (size[1:-1] > size[2:])) + 1
    fit = inner if inner.size >= 3 else np.flatnonzero(late)
    rate = float(np.polyfit(t[fit], np.log(size[fit]), 1)[0])
    return {"growth_per_s": rate,
            "frequency_hz": oscillation(dev[:np.count_nonzero(linear)], h)["frequency_hz"],
            "peak_deviation_m": float(np.max(size))}


def local_onset(search, multipliers, **options) -> dict:
    """Growth rate of a small disturbance at each multiplier (the equilibria of ``search``, a
    ``cosim.linear.analysis.GainSearch``) and the multiplier where it crosses zero (linear
    interpolation between the two bracketing multipliers), with the frequency there."""
    rows = []
    for k in sorted(float(m) for m in multipliers):
        model = search.model(k)
        rows.append({"multiplier": k, **local_growth(model.op, **options),
                     "predicted_growth_per_s": model.growth_per_s,
                     "predicted_frequency_hz": model.critical_frequency_hz})
    out = {"sweep": rows, "onset_multiplier": None, "onset_frequency_hz": None}
    for a, b in zip(rows, rows[1:]):
        if a["growth_per_s"] < 0.0 <= b["growth_per_s"]:
            w = -a["growth_per_s"] / (b["growth_per_s"] - a["growth_per_s"])
            out["onset_multiplier"] = a["multiplier"] + w * (b["multiplier"] - a["multiplier"])
            out["onset_frequency_hz"] = a["frequency_hz"] + w * (b["frequency_hz"] - a["frequency_hz"])
            break
    return out
