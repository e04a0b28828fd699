"""Arm geometry against model-notes 1.2: rest lengths, moment arms, the required-contraction matrix,
muscle velocities (true dl/dt and the original's forearm quirk), kinematics helpers."""
from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.core.plant import Plant, forward_kinematics, inverse_kinematics
from plant_fmu.variables import names

NOTES_REST_LENGTHS = [0.30017, 0.10050, 0.10050, 0.30017, 0.09055, 0.10050]
NOTES_MOMENT_ARMS_SHOULDER = [0.0396, 0.0498, -0.0507, -0.0400, 0.0, 0.0]
NOTES_MOMENT_ARMS_ELBOW = [0.0297, 0.0, 0.0, -0.0300, 0.0309, -0.0299]
# notes 1.2 (the paper's Fig. 6B): max((l_rest - l_target) / l_rest, 0), targets at 0, 45, ..., 315 deg
NOTES_REQUIRED_CONTRACTION = np.array([
    [0, 0, .0051, .0296, .0334, .0104, 0, 0],
    [.0287, .1375, .1686, .1286, .0281, 0, 0, 0],
    [0, 0, 0, 0, 0, .1060, .1635, .1009],
    [.0309, .0158, 0, 0, 0, 0, .0166, .0326],
    [0, 0, 0, 0, .0913, .1332, .0913, 0],
    [.1178, .1605, .1178, .0165, 0, 0, 0, .0165],
])


def lengths_at(pose, **parameters) -> np.ndarray:
    with Plant(start_pose=pose, parameters=parameters) as plant:
        return plant.kinematics()["length"].copy()


def test_rest_pose_puts_hand_at_0p3_0p3():
    with Plant() as plant:
        assert plant.kinematics()["hand"] == pytest.approx([0.3, 0.3], abs=1e-15)
        geometry = plant.geometry()
    assert geometry["elbow"] == pytest.approx((0.3, 0.0), abs=1e-15)
    # in the reference pose the insertion points are the ones of notes 1.2
    assert geometry["muscles"][0][0] == pytest.approx((-0.01, 0.04), abs=1e-15)
    assert geometry["muscles"][0][1] == pytest.approx((0.29, 0.03), abs=1e-15)
    assert geometry["muscles"][4][0] == pytest.approx((0.20, 0.02), abs=1e-15)


def test_insertion_points_move_with_their_segments_when_the_lengths_change():
    """--plant-param L_upper / L_fore scale the arm: upper-arm points slide along the upper arm,
    forearm points keep their offset across the forearm from the elbow and slide along it (given
    for insertion_L_upper = insertion_L_fore = 0.3 m); trunk points stay. Without this a longer upper
    arm would leave the forearm's insertions behind the elbow."""
    L1, L2 = 0.36, 0.27
    with Plant() as plant:
        given = plant.geometry()["muscles"]
    with Plant(parameters={"L_upper": L1, "L_fore": L2}) as plant:
        moved = plant.geometry()["muscles"]
        elbow_moment_arms = plant.get(*names("moment_arm_elbow"))
    on = {0: ("trunk", "forearm"), 1: ("trunk", "upper"), 2: ("trunk", "upper"), 3: ("trunk", "forearm"),
          4: ("upper", "forearm"), 5: ("upper", "forearm")}          # notes 1.2
    for i, segments in on.items():
        for end, segment in enumerate(segments):
            x, y = given[i][end]
            expected = {"trunk": (x, y), "upper": (x * L1 / 0.3, y),
                        "forearm": (L1 + (x - 0.3), y * L2 / 0.3)}[segment]
            assert moved[i][end] == pytest.approx(expected, abs=1e-15), (i, end)
    # the elbow's flexors still flex it and its extensors extend it
    np.testing.assert_array_equal(np.sign(elbow_moment_arms), np.sign(NOTES_MOMENT_ARMS_ELBOW))


def test_rest_lengths_match_notes():
    with Plant() as plant:
        rest = plant.get(*names("rest_length"))
        np.testing.assert_allclose(plant.kinematics()["length"], rest, rtol=0, atol=0)
    np.testing.assert_allclose(rest, NOTES_REST_LENGTHS, atol=1e-4)


def test_rest_lengths_come_from_the_reference_pose_whatever_the_start_pose():
    with Plant(start_pose=(0.4, 1.0)) as plant:
        np.testing.assert_allclose(plant.get(*names("rest_length")), NOTES_REST_LENGTHS, atol=1e-4)
        assert not np.allclose(plant.kinematics()["length"], NOTES_REST_LENGTHS, atol=1e-3)


def test_moment_arms_at_rest_match_notes_and_length_derivatives():
    with Plant() as plant:
        shoulder = plant.get(*names("moment_arm_shoulder"))
        elbow = plant.get(*names("moment_arm_elbow"))
    np.testing.assert_allclose(shoulder, NOTES_MOMENT_ARMS_SHOULDER, atol=1e-4)
    np.testing.assert_allclose(elbow, NOTES_MOMENT_ARMS_ELBOW, atol=1e-4)
    # moment arm = -dl/dq, by central differences of the lengths (error O(h^2) ~ 1e-10)
    h = 1e-5
    q1, q2 = 0.0, math.pi / 2
    d_shoulder = -(lengths_at((q1 + h, q2)) - lengths_at((q1 - h, q2))) / (2 * h)
    d_elbow = -(lengths_at((q1, q2 + h)) - lengths_at((q1, q2 - h))) / (2 * h)
    np.testing.assert_allclose(shoulder, d_shoulder, atol=1e-8)
    np.testing.assert_allclose(elbow, d_elbow, atol=1e-8)


def test_required_contraction_matrix_matches_notes():
    rest = np.array(lengths_at((0.0, math.pi / 2)))
    matrix = np.zeros((6, 8))
    for k in range(8):
        angle = math.radians(45 * k)
        pose = inverse_kinematics(0.3 + 0.1 * math.cos(angle), 0.3 + 0.1 * math.sin(angle))
        matrix[:, k] = np.maximum((rest - lengths_at(pose)) / rest, 0.0)
    np.testing.assert_allclose(matrix, NOTES_REQUIRED_CONTRACTION, atol=1e-4)


def test_velocity_is_true_dl_dt_and_legacy_reproduces_the_original_quirk():
    pose, rates = (0.3, 1.2), (1.0, 0.0)
    parameters = {"qd_shoulder_start": rates[0], "qd_elbow_start": rates[1]}
    with Plant(start_pose=pose, parameters=parameters) as plant:
        true_velocity = plant.kinematics()["velocity"].copy()
    with Plant(start_pose=pose, parameters={**parameters, "legacy_forearm_velocity": True}) as plant:
        legacy_velocity = plant.kinematics()["velocity"].copy()
    # the numbers of notes 1.2 at q = (0.3, 1.2), qd = (1, 0)
    np.testing.assert_allclose(true_velocity, [-.0412, -.0489, .0500, .0378, 0, 0], atol=1e-4)
    np.testing.assert_allclose(legacy_velocity, [-.0096, -.0489, .0500, .0102, .0312, -.0288], atol=1e-4)
    # true velocity = directional derivative of the lengths along qd
    h = 1e-6
    numeric = (lengths_at((pose[0] + h, pose[1])) - lengths_at((pose[0] - h, pose[1]))) / (2 * h)
    np.testing.assert_allclose(true_velocity, numeric, atol=1e-8)


def test_velocity_output_is_the_time_derivative_of_length_along_a_trajectory():
    dt = 1e-4
    with Plant() as plant:
        alpha = np.array([0.3, 0.0, 0.2, 0.0, 0.0, 0.4])
        for _ in range(300):
            plant.exchange(alpha, 0.001)
        before = plant.kinematics()["length"].copy()
        plant.exchange(alpha, dt)
        middle = plant.kinematics()["velocity"].copy()
        plant.exchange(alpha, dt)
        after = plant.kinematics()["length"].copy()
    assert np.abs(middle).max() > 1e-3
    np.testing.assert_allclose(middle, (after - before) / (2 * dt), atol=1e-6)


@pytest.mark.parametrize("q", [(0.0, math.pi / 2), (0.5, 1.2), (-0.4, 2.2), (1.0, 0.4)])
def test_kinematics_helpers_are_inverse_and_match_the_fmu(q):
    x, y = forward_kinematics(*q)
    assert inverse_kinematics(x, y) == pytest.approx(q, abs=1e-12)
    with Plant(start_pose=q) as plant:
        assert plant.kinematics()["hand"] == pytest.approx((x, y), abs=1e-15)


def test_inverse_kinematics_rejects_unreachable_points():
    with pytest.raises(ValueError, match="cannot reach"):
        inverse_kinematics(0.7, 0.0)
