"""An independent Python implementation of the plant's equations (model-notes 1 and 2), solved with
SciPy at tight tolerance, against which the FMU's own Dormand-Prince integration is checked.

The oracle is written differently from the C code on purpose: insertion points are rotated from
the reference pose by rotation matrices, muscle velocity is the projection of rigid-body point
velocities (omega x r), and torques are the cross products r x F of notes 1.2.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim.core.plant import AFFERENT_NAMES, Plant

L1 = L2 = 0.3
M1 = M2 = 1.0
MU = (3.0, 3.0)
LIMITS = dict(s_min=-0.8, s_max=math.pi - 0.1, e_min=-0.1, e_max=5 * math.pi / 6, l_torque=0.01, l_visco=0.01)
PROX = np.array([[-0.01, 0.04], [0.0, 0.05], [0.01, -0.05], [0.0, -0.04], [0.20, 0.02], [0.20, -0.02]])
DIST = np.array([[0.29, 0.03], [0.10, 0.04], [0.11, -0.04], [0.30, -0.03], [0.29, 0.03], [0.30, -0.03]])
PROX_ON = ("trunk", "trunk", "trunk", "trunk", "upper", "upper")
DIST_ON = ("fore", "upper", "upper", "fore", "fore", "fore")
G = np.array([67.11, 75, 75, 67.11, 75, 75])
G_IA = np.array([7.5, 25, 25, 7.5, 27.5, 27.5])
G_II = np.array([14.92, 16, 16, 14.92, 16, 16])
K_SE, K_PE, B = 20.0, 20.0, 1.0
K_SE_S, K_PE_S, B_S, K_SE_D, K_PE_D, B_D = 2.0, 2.0, 0.5, 1.0, 0.2, 2.0
T0, TAU_IB = 10.0, 0.05
REFERENCE = (0.0, math.pi / 2)


def _rot(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def _cross(a, b) -> float:
    return a[0] * b[1] - a[1] * b[0]


def points_and_velocities(q, qd, legacy=False):
    """World insertion points and their velocities (rigid rotation of the reference-pose points)."""
    q1, q2 = q
    elbow_ref = np.array([L1, 0.0])
    elbow = _rot(q1) @ elbow_ref
    omega_upper, omega_fore = qd[0], qd[0] + qd[1]
    v_elbow = omega_upper * np.array([-elbow[1], elbow[0]])

    def place(p_ref, segment):
        if segment == "trunk":
            return p_ref.copy(), np.zeros(2)
        if segment == "upper":
            p = _rot(q1) @ p_ref
            return p, omega_upper * np.array([-p[1], p[0]])
        p = elbow + _rot(q1 + q2 - REFERENCE[1]) @ (p_ref - elbow_ref)
        r = p - elbow
        w = qd[1] if legacy else omega_fore  # notes 1.2: the original used dq2 alone here
        return p, v_elbow + w * np.array([-r[1], r[0]])

    prox = [place(PROX[i], PROX_ON[i]) for i in range(6)]
    dist = [place(DIST[i], DIST_ON[i]) for i in range(6)]
    return elbow, prox, dist


def lengths_velocities(q, qd, legacy=False):
    elbow, prox, dist = points_and_velocities(q, qd, legacy)
    lengths, velocities = np.empty(6), np.empty(6)
    for i in range(6):
        d = dist[i][0] - prox[i][0]
        lengths[i] = math.hypot(d[0], d[1])
        velocities[i] = d @ (dist[i][1] - prox[i][1]) / lengths[i]
    return lengths, velocities, elbow, prox, dist


REST_LENGTHS = lengths_velocities(REFERENCE, (0.0, 0.0))[0]


def joint_torques(q, tensions, elbow, prox, dist):
    """Shoulder: sum over muscles 0-3 of (r_dist x F); elbow: over 0, 3, 4, 5 of ((r_dist - r_elbow) x F)."""
    tau = np.zeros(2)
    for i in range(6):
        p_prox, p_dist = prox[i][0], dist[i][0]
        u = (p_prox - p_dist) / np.linalg.norm(p_prox - p_dist)
        force = tensions[i] * u
        if i in (0, 1, 2, 3):
            tau[0] += _cross(p_dist, force)
        if i in (0, 3, 4, 5):
            tau[1] += _cross(p_dist - elbow, force)
    return tau


def rhs(_t, x, alpha, legacy=False, joint_limits=True):
    q, qd = x[0:2], x[2:4]
    T, Td, Ts, Ib = x[4:10], x[10:16], x[16:22], x[22:28]
    lm, v, elbow, prox, dist = lengths_velocities(q, qd, legacy)
    dT = K_SE / B * (K_PE * (lm - REST_LENGTHS) + B * v - (1 + K_PE / K_SE) * T + G * alpha)
    dTd = K_SE_D / B_D * (K_PE_D * (lm - 0.8 * REST_LENGTHS) + B_D * v - (1 + K_PE_D / K_SE_D) * Td)
    dTs = K_SE_S / B_S * (K_PE_S * (lm - 0.7 * REST_LENGTHS) + B_S * v - (1 + K_PE_S / K_SE_S) * Ts)
    dIb = (np.log(np.maximum(T, 0.0) / T0 + 1.0) - Ib) / TAU_IB
    tau = joint_torques(q, T, elbow, prox, dist)
    mu = np.array(MU, dtype=float)
    if joint_limits:
        a = LIMITS
        s_low = (a["l_torque"] / (abs(q[0] - a["s_min"]) + 1e-10)) ** 2
        s_high = (a["l_torque"] / (abs(a["s_max"] - q[0]) + 1e-10)) ** 2
        e_low = (a["l_torque"] / (abs(q[1] - a["e_min"]) + 1e-10)) ** 2
        e_high = (a["l_torque"] / (abs(a["e_max"] - q[1]) + 1e-10)) ** 2
        tau = tau + np.array([s_low - s_high, e_low - e_high])
        mu = mu + a["l_visco"] * np.array([s_low + s_high, e_low + e_high])
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    mass = np.array([[M1 * L1**2 / 3 + M2 * (L1**2 + L2**2 / 3 + L1 * L2 * c2), M2 * (L2**2 / 3 + L1 * L2 * c2 / 2)],
                     [M2 * (L2**2 / 3 + L1 * L2 * c2 / 2), M2 * L2**2 / 3]])
    h = M2 * L1 * L2 * s2 / 2
    coriolis = np.array([-h * (2 * qd[0] * qd[1] + qd[1] ** 2), h * qd[0] ** 2])
    qdd = np.linalg.solve(mass, tau - mu * qd - coriolis)
    return np.concatenate([qd, qdd, dT, dTd, dTs, dIb])


def initial_state(q=REFERENCE):
    lm = lengths_velocities(q, (0.0, 0.0))[0]
    Td = K_SE_D * K_PE_D / (K_SE_D + K_PE_D) * (lm - 0.8 * REST_LENGTHS)
    Ts = K_SE_S * K_PE_S / (K_SE_S + K_PE_S) * (lm - 0.7 * REST_LENGTHS)
    return np.concatenate([q, [0.0, 0.0], np.zeros(6), Td, Ts, np.zeros(6)])


def afferents(x, legacy=False):
    _, v, *_ = lengths_velocities(x[0:2], x[2:4], legacy)
    Td, Ts = x[10:16], x[16:22]
    ia = G_IA * (0.1 * Ts / K_SE_S + 0.9 * Td / K_SE_D)
    ii = G_II * (0.5 * Ts / K_SE_S + 0.5 / K_PE_S * (Ts - B_S * v))
    return np.concatenate([x[22:28], ia, ii])


def hand(x):
    q1, q2 = x[0], x[1]
    return np.array([L1 * math.cos(q1) + L2 * math.cos(q1 + q2), L1 * math.sin(q1) + L2 * math.sin(q1 + q2)])


def input_pattern(n_steps: int, dt: float) -> np.ndarray:
    """Smoothly changing excitations plus square pulses, held over each exchange."""
    t = np.arange(n_steps) * dt
    phases = np.arange(6) * 1.1
    alpha = 0.15 * (1 + np.sin(2 * np.pi * 0.7 * t[:, None] * (1 + 0.3 * np.arange(6)) + phases))
    pulse = ((t // 0.5) % 6).astype(int)
    alpha[np.arange(n_steps), pulse] += 0.3
    return alpha


def oracle_trajectory(alpha: np.ndarray, dt: float, legacy=False):
    x = initial_state()
    states = [x]
    for a in alpha:
        sol = solve_ivp(rhs, (0.0, dt), x, method="DOP853", rtol=1e-10, atol=1e-10, args=(a, legacy))
        x = sol.y[:, -1]
        states.append(x)
    return np.array(states)


def fmu_trajectory(alpha: np.ndarray, dt: float, legacy=False):
    hands, affs = [], []
    with Plant(parameters={"legacy_forearm_velocity": legacy}) as plant:
        hands.append(plant.kinematics()["hand"].copy())
        affs.append(plant.afferents())
        for a in alpha:
            affs.append(plant.exchange(a, dt).copy())
            hands.append(plant.kinematics()["hand"].copy())
    return np.array(hands), np.array(affs)


def test_oracle_reproduces_notes_rest_lengths():
    # guards the oracle itself: its geometry gives the notes' rest lengths (1.2)
    np.testing.assert_allclose(REST_LENGTHS, [0.30017, 0.10050, 0.10050, 0.30017, 0.09055, 0.10050], atol=1e-5)


def test_hand_within_1um_of_tight_scipy_solution_over_5s():
    dt = 0.01
    alpha = input_pattern(500, dt)
    states = oracle_trajectory(alpha, dt)
    hands, affs = fmu_trajectory(alpha, dt)
    oracle_hands = np.array([hand(x) for x in states])
    travelled = np.ptp(oracle_hands, axis=0)
    assert travelled.max() > 0.05, "the test input should move the hand substantially"
    error = np.linalg.norm(hands - oracle_hands, axis=1).max()
    assert error < 1e-6, f"hand deviates by {error:.3g} m from the SciPy DOP853 (1e-10) solution"
    oracle_affs = np.array([afferents(x) for x in states])
    # rel_tol = abs_tol = 1e-8 with an RMS norm over 28 states allows ~5e-8 per component and step;
    # Ib (eq:gto1 has a kink at T = 0, where the FMU lands its steps) included
    np.testing.assert_allclose(affs, oracle_affs, atol=1e-7, err_msg=f"afferents {AFFERENT_NAMES}")


def test_legacy_forearm_velocity_matches_oracle_quirk():
    dt = 0.01
    alpha = input_pattern(100, dt)
    states = oracle_trajectory(alpha, dt, legacy=True)
    hands, affs = fmu_trajectory(alpha, dt, legacy=True)
    error = np.linalg.norm(hands - np.array([hand(x) for x in states]), axis=1).max()
    assert error < 1e-6
    np.testing.assert_allclose(affs, np.array([afferents(x, legacy=True) for x in states]), atol=1e-7)
    # and the quirk really changes the trajectory (by far more than the integration error)
    true_hands, _ = fmu_trajectory(alpha, dt, legacy=False)
    assert np.linalg.norm(true_hands - hands, axis=1).max() > 1e-5


@pytest.mark.parametrize("pose", [(0.0, math.pi / 2), (0.5, 1.2), (-0.3, 2.0)])
def test_initial_afferents_match_oracle(pose):
    with Plant(start_pose=pose) as plant:
        np.testing.assert_allclose(plant.afferents(), afferents(initial_state(pose)), atol=1e-12)
