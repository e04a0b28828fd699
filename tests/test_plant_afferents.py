"""Spindle (Ia, II) and tendon-organ (Ib) afferents: resting values of model-notes 1.3, the
analytic steady state of notes 3.8, and the directions in which each afferent responds."""
from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.core.plant import AFFERENT_NAMES, Plant, inverse_kinematics, rest_afferents
from plant_fmu.variables import names

G_IA = np.array([7.5, 25, 25, 7.5, 27.5, 27.5])
G_II = np.array([14.92, 16, 16, 14.92, 16, 16])
IB, IA, II = slice(0, 6), slice(6, 12), slice(12, 18)


def analytic_rest_afferents(lengths: np.ndarray, rest_lengths: np.ndarray) -> np.ndarray:
    """Notes 3.8: T_ss = K_SE K_PE / (K_SE + K_PE) (l - l0') for each bag fibre at v = 0; then eq:Ia
    and eq:II; Ib = 0 at zero tension."""
    Ts = 2.0 * 2.0 / 4.0 * (lengths - 0.7 * rest_lengths)
    Td = 1.0 * 0.2 / 1.2 * (lengths - 0.8 * rest_lengths)
    ia = G_IA * (0.1 * Ts / 2.0 + 0.9 * Td / 1.0)
    ii = G_II * (0.5 * Ts / 2.0 + 0.5 * Ts / 2.0)
    return np.concatenate([np.zeros(6), ia, ii])


def test_afferent_order_is_ib_ia_ii():
    assert AFFERENT_NAMES == tuple(names("Ib") + names("Ia") + names("II"))


def test_resting_values_at_the_reference_pose_match_notes():
    with Plant() as plant:
        Td = plant.get(*names("tension_dynamic_bag"))
        Ts = plant.get(*names("tension_static_bag"))
        afferents = plant.afferents()
    np.testing.assert_allclose(Td, [0.0100056, 0.0033500, 0.0033500, 0.0100056, 0.0030185, 0.0033500], atol=1e-7)
    np.testing.assert_allclose(Ts, [0.0900500, 0.0301496, 0.0301496, 0.0900500, 0.0271662, 0.0301496], atol=1e-7)
    np.testing.assert_allclose(afferents[IA], [0.101306, 0.113061, 0.113061, 0.101306, 0.112060, 0.124367],
                               atol=1e-6)
    np.testing.assert_allclose(afferents[II], [0.671773, 0.241197, 0.241197, 0.671773, 0.217329, 0.241197],
                               atol=1e-6)
    np.testing.assert_array_equal(afferents[IB], np.zeros(6))


def test_resting_values_at_another_pose_match_notes():
    afferents = rest_afferents((0.5, 1.2))
    np.testing.assert_allclose(afferents[II], [0.605388, 0.046228, 0.441171, 0.733112, 0.310570, 0.153080],
                               atol=1e-6)
    np.testing.assert_allclose(afferents[IA], [0.087958, -0.008795, 0.238045, 0.113640, 0.176164, 0.063787],
                               atol=1e-6)


@pytest.mark.parametrize("target_deg", [0, 135, 270])
def test_rest_afferents_equal_the_analytic_steady_state(target_deg):
    angle = math.radians(target_deg)
    pose = inverse_kinematics(0.3 + 0.1 * math.cos(angle), 0.3 + 0.1 * math.sin(angle))
    with Plant(start_pose=pose) as plant:
        lengths = plant.kinematics()["length"].copy()
        rest = plant.get(*names("rest_length"))
    np.testing.assert_allclose(rest_afferents(pose), analytic_rest_afferents(lengths, rest), rtol=0, atol=1e-14)


def test_ii_rises_with_length():
    # rest afferents over a spread of poses: II_i is a strictly increasing function of l_i
    rng = np.random.default_rng(7)
    poses = np.column_stack([rng.uniform(-0.5, 1.2, 25), rng.uniform(0.3, 2.3, 25)])
    lengths, ii = [], []
    for pose in poses:
        with Plant(start_pose=tuple(pose)) as plant:
            lengths.append(plant.kinematics()["length"].copy())
            ii.append(plant.afferents()[II])
    lengths, ii = np.array(lengths), np.array(ii)
    for i in range(6):
        order = np.argsort(lengths[:, i])
        assert np.ptp(lengths[:, i]) > 0.005
        assert np.all(np.diff(ii[order, i]) > 0), f"II_{i} does not rise with length"


@pytest.mark.parametrize("stretched, antagonist", [(4, 5), (5, 4), (1, 2), (2, 1), (0, 3), (3, 0)])
def test_ia_rises_with_lengthening_velocity(stretched, antagonist):
    # Exciting the antagonist stretches the muscle. eq:hill2's dynamic bag responds to v with gain
    # K_SE^d, so Ia exceeds its resting value at the same pose, and more so for a faster stretch.
    excess, speed = [], []
    for level in (0.05, 0.25):
        alpha = np.zeros(6)
        alpha[antagonist] = level
        with Plant() as plant:
            for _ in range(15):
                plant.exchange(alpha, 0.01)
            kin = plant.kinematics()
            ia = plant.afferents()[IA][stretched]
        speed.append(kin["velocity"][stretched])
        excess.append(ia - rest_afferents(tuple(kin["q"]))[IA][stretched])
    assert 0 < speed[0] < speed[1], "the antagonist should stretch the muscle, faster when stronger"
    assert 0 < excess[0] < excess[1]


def test_ia_falls_below_rest_while_the_muscle_shortens():
    alpha = np.zeros(6)
    alpha[4] = 0.25
    with Plant() as plant:
        for _ in range(15):
            plant.exchange(alpha, 0.01)
        kin = plant.kinematics()
        assert kin["velocity"][4] < 0
        assert plant.afferents()[IA][4] < rest_afferents(tuple(kin["q"]))[IA][4]


def test_ib_rises_with_tension_and_follows_eq_gto():
    finals = []
    for level in (0.05, 0.1, 0.2):
        alpha = np.zeros(6)
        alpha[1] = level
        with Plant() as plant:
            dt = 0.001
            ib_filtered = 0.0
            for _ in range(500):
                tension_before = plant.kinematics()["tension"][1]
                plant.exchange(alpha, dt)
                tension_after = plant.kinematics()["tension"][1]
                # eq:gto1 + eq:gto2 integrated here by the trapezoidal rule from the recorded T
                r = 0.5 * (math.log(max(tension_before, 0) / 10 + 1) + math.log(max(tension_after, 0) / 10 + 1))
                ib_filtered += dt / 0.05 * (r - ib_filtered) / (1 + 0.5 * dt / 0.05)
            ib = plant.afferents()[IB][1]
            finals.append((tension_after, ib))
            assert ib == pytest.approx(ib_filtered, rel=2e-3)
    tensions, ibs = np.array(finals).T
    assert np.all(np.diff(tensions) > 0) and np.all(np.diff(ibs) > 0)
    assert np.all(ibs > 0)
