"""Arm dynamics: rest, energy, friction, muscle actions, the tunable masses, independent instances."""
from __future__ import annotations

import math

import numpy as np

from cosim.core.plant import Plant

ZERO = np.zeros(6)
FREE_ARM = {"friction_shoulder": 0.0, "friction_elbow": 0.0, "joint_limits": False, "muscle_torques": False,
            "qd_shoulder_start": 2.0, "qd_elbow_start": -3.0}


def kinetic_energy(q2: float, qd: np.ndarray, m1=1.0, m2=1.0, L1=0.3, L2=0.3) -> float:
    """1/2 qd^T M(q) qd with the mass matrix of notes 1.1."""
    c2 = math.cos(q2)
    M = np.array([[m1 * L1**2 / 3 + m2 * (L1**2 + L2**2 / 3 + L1 * L2 * c2), m2 * (L2**2 / 3 + L1 * L2 * c2 / 2)],
                  [m2 * (L2**2 / 3 + L1 * L2 * c2 / 2), m2 * L2**2 / 3]])
    return 0.5 * qd @ M @ qd


def hand_jacobian(q1: float, q2: float, L1=0.3, L2=0.3) -> np.ndarray:
    s1, c1, s12, c12 = math.sin(q1), math.cos(q1), math.sin(q1 + q2), math.cos(q1 + q2)
    return np.array([[-L1 * s1 - L2 * s12, -L2 * s12], [L1 * c1 + L2 * c12, L2 * c12]])


def test_zero_input_keeps_hand_within_1mm_for_10s():
    # notes 1.3: the joint-limit torques at rest are small but not zero, so the hand drifts slightly
    with Plant() as plant:
        start = plant.kinematics()["hand"].copy()
        drift = 0.0
        for _ in range(1000):
            plant.exchange(ZERO, 0.01)
            drift = max(drift, float(np.linalg.norm(plant.kinematics()["hand"] - start)))
    assert 0.0 < drift < 1e-3


def test_without_joint_limits_the_rest_pose_is_an_exact_equilibrium():
    with Plant(parameters={"joint_limits": False}) as plant:
        start_hand = plant.kinematics()["hand"].copy()
        start_afferents = plant.afferents()
        for _ in range(1000):
            afferents = plant.exchange(ZERO, 0.01)
        assert np.array_equal(plant.kinematics()["hand"], start_hand)
        assert np.array_equal(plant.kinematics()["qd"], [0.0, 0.0])
        # bag fibres sit at their steady state up to rounding of the steady-state formula
        np.testing.assert_allclose(afferents, start_afferents, rtol=0, atol=1e-14)


def test_kinetic_energy_is_conserved_without_friction_limits_and_muscles():
    with Plant(parameters=FREE_ARM) as plant:
        kin = plant.kinematics()
        energy0 = kinetic_energy(kin["q"][1], kin["qd"])
        energies = []
        for _ in range(200):
            plant.exchange(ZERO, 0.01)
            kin = plant.kinematics()
            energies.append(kinetic_energy(kin["q"][1], kin["qd"]))
        travelled = abs(kin["q"][0])
    assert travelled > 1.0  # the arm really swung around
    assert max(abs(e - energy0) for e in energies) / energy0 < 1e-6


def test_with_friction_kinetic_energy_only_decreases():
    parameters = {**FREE_ARM, "friction_shoulder": 3.0, "friction_elbow": 3.0}
    with Plant(parameters=parameters) as plant:
        kin = plant.kinematics()
        energies = [kinetic_energy(kin["q"][1], kin["qd"])]
        for _ in range(200):
            plant.exchange(ZERO, 0.001)
            kin = plant.kinematics()
            energies.append(kinetic_energy(kin["q"][1], kin["qd"]))
    energies = np.array(energies)
    assert np.all(np.diff(energies) < 0.0)
    assert energies[-1] < 0.01 * energies[0]  # friction 3 N.m.s/rad damps within ~0.1 s


def test_each_muscle_alone_moves_the_hand_as_its_moment_arms_predict():
    # Friction dominates inertia after ~M/mu = 0.05 s, so qd ~ tau/mu with tau = T r (r = moment
    # arms): the hand moves along J r. The muscle shortens and each joint it crosses turns its way.
    for i in range(6):
        with Plant() as plant:
            r = np.concatenate([plant.get(f"moment_arm_shoulder_{i}"), plant.get(f"moment_arm_elbow_{i}")])
            start = plant.kinematics()
            hand0, q0, length0 = start["hand"].copy(), start["q"].copy(), start["length"][i]
            alpha = np.zeros(6)
            alpha[i] = 0.1
            for _ in range(30):
                plant.exchange(alpha, 0.01)
            end = plant.kinematics()
            displacement, dq = end["hand"] - hand0, end["q"] - q0
            assert end["length"][i] < length0, f"muscle {i} did not shorten"
        predicted = hand_jacobian(*q0) @ r
        cosine = displacement @ predicted / (np.linalg.norm(displacement) * np.linalg.norm(predicted))
        assert np.linalg.norm(displacement) > 1e-3
        assert cosine > math.cos(math.radians(5.0)), f"muscle {i}: hand moved {displacement}, predicted {predicted}"
        for j in range(2):
            if abs(r[j]) > 1e-3:
                assert np.sign(dq[j]) == np.sign(r[j]), f"muscle {i} turned joint {j} the wrong way"


def mass_matrix_and_coriolis(q2: float, qd: np.ndarray, m1=1.0, m2=1.0, L1=0.3, L2=0.3):
    c2, s2 = math.cos(q2), math.sin(q2)
    M = np.array([[m1 * L1**2 / 3 + m2 * (L1**2 + L2**2 / 3 + L1 * L2 * c2), m2 * (L2**2 / 3 + L1 * L2 * c2 / 2)],
                  [m2 * (L2**2 / 3 + L1 * L2 * c2 / 2), m2 * L2**2 / 3]])
    h = m2 * L1 * L2 * s2 / 2
    return M, np.array([-h * (2 * qd[0] * qd[1] + qd[1] ** 2), h * qd[0] ** 2])


def test_mass_change_mid_run_takes_effect():
    alpha = np.array([0.3, 0.1, 0.0, 0.0, 0.2, 0.0])
    dt = 1e-5
    with Plant() as same, Plant() as heavier:
        for _ in range(30):
            same.exchange(alpha, 0.01)
            heavier.exchange(alpha, 0.01)
        kin = same.kinematics()
        q, qd = kin["q"].copy(), kin["qd"].copy()
        heavier.set_parameters(m_upper=1.2, m_fore=1.2)
        np.testing.assert_array_equal(heavier.get("m_upper", "m_fore"), [1.2, 1.2])
        same.exchange(alpha, dt)
        heavier.exchange(alpha, dt)
        accel_same = (same.kinematics()["qd"] - qd) / dt
        accel_heavier = (heavier.kinematics()["qd"] - qd) / dt
        # M qdd = F - C with F = tau - mu qd independent of the masses, and M, C linear in them:
        # scaling both masses by 1.2 gives qdd' = (qdd + M^-1 C) / 1.2 - M^-1 C at the same state
        M, C = mass_matrix_and_coriolis(q[1], qd)
        coriolis_part = np.linalg.solve(M, C)
        expected = (accel_same + coriolis_part) / 1.2 - coriolis_part
        assert np.linalg.norm(accel_heavier - accel_same) > 0.1 * np.linalg.norm(accel_same)
        np.testing.assert_allclose(accel_heavier, expected, rtol=0, atol=5e-3 * np.linalg.norm(accel_same))
        for _ in range(50):
            same.exchange(alpha, 0.01)
            heavier.exchange(alpha, 0.01)
        # friction dominates inertia, so the masses change the path by little, but far above the
        # integration error (~1e-10 m)
        assert np.linalg.norm(same.kinematics()["hand"] - heavier.kinematics()["hand"]) > 1e-5


def test_two_instances_do_not_interfere():
    rng = np.random.default_rng(3)
    pattern_a = rng.uniform(0, 0.4, size=(100, 6))
    pattern_b = rng.uniform(0, 0.4, size=(100, 6))
    with Plant(instance_name="alone") as alone:
        reference = np.array([alone.exchange(a, 0.01).copy() for a in pattern_a])
    with Plant(instance_name="a") as a, Plant(instance_name="b", parameters={"m_fore": 1.3},
                                              start_pose=(0.5, 1.2)) as b:
        interleaved = []
        for pa, pb in zip(pattern_a, pattern_b):
            b.exchange(pb, 0.005)
            interleaved.append(a.exchange(pa, 0.01).copy())
            b.exchange(pb, 0.005)
    np.testing.assert_array_equal(np.array(interleaved), reference)


def test_variable_communication_step_sizes_agree():
    alpha = np.array([0.2, 0.0, 0.1, 0.0, 0.3, 0.0])
    with Plant() as coarse, Plant() as fine:
        coarse.exchange(alpha, 0.1)
        for dt in (0.001, 0.004, 0.015, 0.03, 0.05):
            fine.exchange(alpha, dt)
        assert fine.time == coarse.time or abs(fine.time - coarse.time) < 1e-15
        np.testing.assert_allclose(fine.kinematics()["hand"], coarse.kinematics()["hand"], atol=1e-8)
        np.testing.assert_allclose(fine.afferents(), coarse.afferents(), atol=1e-7)


def test_tension_is_not_clipped_and_negative_tension_pushes():
    # eq:hill1 is not clipped: when an unexcited muscle shortens fast, b v < 0 drives T below 0
    # (notes 1.2). Its Ib stays at 0 for T <= 0 (eq:gto1 rectifies) while the arm feels the push.
    with Plant(parameters={"joint_limits": False}) as plant:
        alpha = np.array([0, 0, 0, 0, 1.0, 0])  # brachialis flexes the elbow and shortens muscle 0
        lowest = np.inf
        for _ in range(30):
            plant.exchange(alpha, 0.01)
            tension = plant.kinematics()["tension"]
            lowest = min(lowest, tension[0])
        assert lowest < 0.0
    with Plant(parameters={"joint_limits": False, "muscle_torques": False}) as unloaded:
        for _ in range(30):
            unloaded.exchange(alpha, 0.01)
        # without muscle torques nothing moves the arm at all
        assert np.array_equal(unloaded.kinematics()["qd"], [0.0, 0.0])
