"""Known answers for the loop analyses of cosim.linear.margins (no FMU, no brain)."""
import math

import control
import numpy as np
import pytest
from scipy.optimize import brentq

from cosim.linear.margins import (
    MarginError,
    closed_loop_poles,
    disk_margin,
    era_realization,
    frequency_grid,
    frequency_response,
    is_stable,
    loop_at_a_time,
    markov_parameters,
    mu_upper_bound,
    negative_feedback_loop,
    system_margins,
)

DT = 1e-3


def _lag_with_delay(K, tau, delay_samples):
    """ZOH discretisation of K/(τs + 1) followed by a transport delay of d samples."""
    a = math.exp(-DT / tau)
    num = [K * (1 - a)]
    den = np.r_[[1.0, -a], np.zeros(delay_samples)]     # z^-(1+d) K(1-a) / (1 - a z^-1)
    return control.ss(control.tf(num, den, DT)), a


def test_first_order_lag_with_delay_under_proportional_feedback():
    K, tau, d = 2.0, 0.1, 50
    L, a = _lag_with_delay(K, tau, d)
    omega = frequency_grid(DT, 6000, low=0.1)
    m = system_margins(L, omega)["loop_at_a_time"][0]

    # the discrete loop's exact phase: -(1 + d) θ - atan2(a sin θ, 1 - a cos θ), θ = ω dt
    def phase(w):
        th = w * DT
        return -(1 + d) * th - math.atan2(a * math.sin(th), 1 - a * math.cos(th))

    def mag(w):
        th = w * DT
        return K * (1 - a) / abs(1 - a * complex(math.cos(th), -math.sin(th)))

    w180 = brentq(lambda w: phase(w) + math.pi, 1.0, 100.0)
    cos_c = (1 + a * a - (K * (1 - a)) ** 2) / (2 * a)
    wc = math.acos(cos_c) / DT                                 # |L| = 1 in closed form
    pm = math.pi + phase(wc)
    assert m["phase_crossover_rad_s"] == pytest.approx(w180, rel=1e-4)
    assert m["gain_margin"] == pytest.approx(1 / mag(w180), rel=1e-4)
    assert m["gain_crossover_rad_s"] == pytest.approx(wc, rel=1e-4)
    assert math.radians(m["phase_margin_deg"]) == pytest.approx(pm, rel=1e-4)
    assert m["delay_margin_s"] == pytest.approx(pm / wc, rel=1e-4)
    # the continuous loop K e^{-sT}/(τs + 1) with T = (d + 1/2) dt (the hold adds half a sample):
    # ω_c = sqrt(K² - 1)/τ and PM = π - ω_c T - atan(ω_c τ), to O((ω dt)²)
    T = (d + 0.5) * DT
    wc_cont = math.sqrt(K * K - 1) / tau
    assert wc == pytest.approx(wc_cont, rel=1e-3)
    assert pm == pytest.approx(math.pi - wc_cont * T - math.atan(wc_cont * tau), rel=2e-3)


def test_delay_margin_is_where_extra_delay_destabilises():
    K, tau, d = 2.0, 0.1, 50
    L, _ = _lag_with_delay(K, tau, d)
    m = system_margins(L, frequency_grid(DT, 6000, low=0.1))["loop_at_a_time"][0]
    extra = m["delay_margin_s"] / DT                           # in samples
    stable_L, _ = _lag_with_delay(K, tau, d + math.floor(extra))
    unstable_L, _ = _lag_with_delay(K, tau, d + math.ceil(extra) + 1)
    assert is_stable(closed_loop_poles(stable_L), DT)
    assert not is_stable(closed_loop_poles(unstable_L), DT)


def test_double_integrator_under_pd_control():
    kp, kd = 1.0, 1.0
    L = control.ss(control.tf([kd, kp], [1, 0, 0]))
    omega = np.logspace(-3, 3, 6000)
    m = system_margins(L, omega)
    channel = m["loop_at_a_time"][0]
    # |L(jω)| = 1 at ω_c² = (kd² + sqrt(kd⁴ + 4 kp²)) / 2; PM = atan(kd ω_c / kp)
    wc = math.sqrt((kd ** 2 + math.sqrt(kd ** 4 + 4 * kp ** 2)) / 2)
    assert channel["gain_crossover_rad_s"] == pytest.approx(wc, rel=1e-4)
    assert channel["phase_margin_deg"] == pytest.approx(math.degrees(math.atan(kd * wc / kp)),
                                                        rel=1e-4)
    assert m["closed_loop_stable"]
    # closed loop s² + kd s + kp
    assert np.sort_complex(m["closed_loop_poles"]) == pytest.approx(
        np.sort_complex(np.roots([1, kd, kp])), abs=1e-9)


def test_siso_disk_margin_matches_python_control():
    L = control.ss(control.tf([1.0, 1.0], [1, 0, 0]))
    omega = np.logspace(-2, 2, 2000)
    ours = disk_margin(frequency_response(L, omega), omega)
    dm, dgm, dpm = control.disk_margins(L, omega, skew=0.0)
    assert ours["disk_margin"] == pytest.approx(dm, rel=1e-9)
    assert ours["disk_gain_margin_db"] == pytest.approx(dgm, rel=1e-9)
    assert ours["disk_phase_margin_deg"] == pytest.approx(dpm, rel=1e-9)


def test_mu_bound_is_exact_for_two_channels():
    rng = np.random.default_rng(3)
    for _ in range(5):
        M = rng.standard_normal((2, 2)) + 1j * rng.standard_normal((2, 2))
        # μ of diagonal complex scalars equals max over diagonal unitary Q of ρ(QM) (Doyle 1982)
        exact = max(max(abs(np.linalg.eigvals(np.diag([1, np.exp(1j * t)]) @ M)))
                    for t in np.linspace(0, 2 * np.pi, 20001))
        bound, _ = mu_upper_bound(M)
        assert bound == pytest.approx(exact, rel=1e-5)
        assert bound <= np.linalg.norm(M, 2) + 1e-12


def test_multiloop_disk_margin_of_decoupled_loops_is_the_worst_channel():
    L1 = control.ss(control.tf([2.0], [1, 1]))
    L2 = control.ss(control.tf([1.0, 1.0], [1, 0, 0]))
    L = control.append(L1, L2)
    omega = np.logspace(-2, 2, 2000)
    m = system_margins(L, omega)
    worst = min(c["disk_margin"] for c in m["loop_at_a_time"])
    assert m["multiloop_disk"]["disk_margin"] == pytest.approx(worst, rel=1e-6)


def test_loop_at_a_time_closes_the_other_channels():
    # coupled 2x2 static loop: L_1 = L11 - L12 (1 + L22)^-1 L21
    Lw = np.array([[[1.0, 2.0], [3.0, 4.0]]], dtype=complex)
    got = loop_at_a_time(Lw)[0]
    assert got[0] == pytest.approx(1 - 2 * 3 / 5)
    assert got[1] == pytest.approx(4 - 3 * 2 / 2)


def test_negative_feedback_convention_with_a_loop_that_must_be_stable():
    """u = z^-1 K P u with K = -g: a plant output fed back with a minus sign, stable for
    0 < g < g_max; with K = +g it is positive feedback and unstable for g > 1 / P(1)."""
    P = control.ss(control.tf([0.1], [1, -0.9], 0.01))           # DC gain 1
    for g, stable in ((0.5, True), (-2.0, False)):
        K = control.ss([], [], [], [[-g]], 0.01)
        L = negative_feedback_loop(P, K, delay_samples=1)
        poles = closed_loop_poles(L)
        assert is_stable(poles, 0.01) is stable
        # direct time stepping of the + interconnection agrees
        x, u_prev, peak = 1.0, 0.0, 0.0
        for _ in range(2000):
            y = x
            x = 0.9 * x + 0.1 * u_prev          # plant holds the previous command
            u_prev = -g * y
            peak = abs(x)
        assert (peak < 1e-6) is stable


def test_era_recovers_a_known_system():
    rng = np.random.default_rng(0)
    A = np.diag([0.9, 0.5, -0.3, 0.7])
    sys = control.ss(A, rng.standard_normal((4, 2)), rng.standard_normal((3, 4)),
                     np.zeros((3, 2)), 0.01)
    markov = markov_parameters(sys, 60)
    fit, err = era_realization(markov, 0.01)
    assert fit.nstates == 4
    assert err < 1e-10
    assert np.sort(np.linalg.eigvals(fit.A).real) == pytest.approx(np.sort(np.diag(A)), abs=1e-9)


def test_non_square_loop_is_refused():
    with pytest.raises(MarginError):
        system_margins(control.ss(np.zeros((1, 1)), np.zeros((1, 2)), np.zeros((1, 1)),
                                  np.zeros((1, 2)), 0.01))
