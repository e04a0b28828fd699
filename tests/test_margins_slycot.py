"""The hand-written μ bound and MIMO disk margin (cosim.linear.margins) against SLICOT's AB13MD
through slycot and python-control's ``disk_margins`` (which needs slycot for MIMO loops).

The hand-written code stays the project's: it is faster and it checks closed-loop stability,
which ``control.disk_margins`` does not. Skipped where slycot is not installed (the ``slycot``
extra; the ``test`` extra includes it).
"""
import warnings

import control
import numpy as np
import pytest

from cosim.linear.margins import (
    closed_loop_poles,
    disk_margin,
    frequency_grid,
    frequency_response,
    is_stable,
    mu_upper_bound,
)

slycot = pytest.importorskip("slycot")


@pytest.mark.parametrize("n", [2, 3, 4, 6])
@pytest.mark.parametrize("seed", range(5))
def test_mu_bound_equals_ab13md_on_random_complex_matrices(n, seed):
    """Both minimise σ̄(D M D⁻¹) over positive diagonal D (one complex scalar block per channel,
    AB13MD's itype 2): the same convex problem, so the same number to the optimisers' tolerance."""
    rng = np.random.default_rng(100 * n + seed)
    M = rng.standard_normal((n, n)) + 1j * rng.standard_normal((n, n))
    reference = slycot.ab13md(M, np.ones(n, dtype=int), 2 * np.ones(n, dtype=int))[0]
    assert mu_upper_bound(M)[0] == pytest.approx(reference, rel=1e-8)


def _random_stable_loop(rng, n: int, states: int, dt: float):
    """A random discrete n×n loop L whose unity negative-feedback loop is stable (scaled down
    until it is)."""
    A = rng.standard_normal((states, states))
    A *= 0.9 / np.max(np.abs(np.linalg.eigvals(A)))
    B = rng.standard_normal((states, n))
    C = rng.standard_normal((n, states))
    gain = 1.0
    while True:
        L = control.ss(A, B, gain * C, np.zeros((n, n)), dt)
        if is_stable(closed_loop_poles(L), dt):
            return L
        gain *= 0.7


@pytest.mark.parametrize("n", [2, 3, 6])
@pytest.mark.parametrize("seed", range(3))
def test_mimo_disk_margin_equals_python_control(n, seed):
    rng = np.random.default_rng(10 * n + seed)
    L = _random_stable_loop(rng, n, states=3 * n, dt=0.01)
    omega = frequency_grid(0.01, n=400)
    ours = disk_margin(frequency_response(L, omega), omega, closed_loop_stable=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        dm, dgm, dpm = control.disk_margins(L, omega, skew=0.0)
    assert ours["disk_margin"] == pytest.approx(float(dm), rel=1e-6)
    assert ours["disk_phase_margin_deg"] == pytest.approx(float(dpm), rel=1e-6)
    assert ours["disk_gain_margin_db"] == pytest.approx(float(dgm), rel=1e-6)   # both in dB
