"""The third plant, models/arm26.fmu: MotorNet's RigidTendonArm26 (issue 11 section 3).

Its published numbers are typed here again, in MotorNet's own muscle order, so that the tests check
both the FMU and the brain-order table of plant_fmu/variables.py against the source:
motornet/effector.py (RigidTendonArm26) and motornet/muscle.py (RigidTendonHillMuscle).
Most tests drive the FMU through arm6's port map, whose alpha is the FMU's raw excitation; the
arm26 map scales alpha (checked separately).
"""
from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
from fmpy import read_model_description

from cosim.core.plant import Plant, PlantError, rest_afferents, validate_plant
from cosim.core.portmap import PORTMAP_DIR, default_port_map_path
from cosim.core.protocols import center_out_targets, load_protocol
from plant_fmu import memcheck, variables
from plant_fmu.build import ensure_fmu, variant_fmu_path

RAW_MAP = PORTMAP_DIR / "arm6.toml"  # same variable names, no scale: alpha is the excitation u
REFERENCE = (0.0, math.pi / 2)

# MotorNet order: pectoralis, deltoid, brachioradialis, tricepslat, biceps, tricepslong.
MN_NAMES = ("pectoralis", "deltoid", "brachioradialis", "tricepslat", "biceps", "tricepslong")
MN_F_MAX = (838, 1207, 1422, 1549, 414, 603)
MN_TENDON = (0.039, 0.066, 0.172, 0.187, 0.204, 0.217)
MN_L_OPT = (0.134, 0.140, 0.092, 0.093, 0.137, 0.127)
MN_A0 = (0.151, 0.2322, 0.2859, 0.2355, 0.3329, 0.2989)
MN_A1 = ((-0.03, 0.03, 0, 0, -0.03, 0.03), (0, 0, -0.014, 0.025, -0.016, 0.03))  # shoulder, elbow rows
MN_A2 = ((0, 0, 0, 0, 0, 0), (0, 0, -4e-3, -2.2e-3, -5.7e-3, -3.2e-3))
MN_A3 = (math.pi / 2, 0.0)
MN_SKELETON = dict(m1=1.82, m2=1.43, l1g=0.135, l2g=0.165, i1=0.051, i2=0.057, l1=0.309, l2=0.333)
#: The brain's muscle i is MotorNet's muscle BRAIN_TO_MN[i] (docs/plant_swap.md).
BRAIN_TO_MN = (4, 0, 1, 5, 2, 3)


@pytest.fixture(scope="module")
def fmu():
    return ensure_fmu(variant_fmu_path("arm26"))


def published_moment_arms(q1: float, q2: float) -> np.ndarray:
    """(6, 2) moment arms -dl/dq in brain order from MotorNet's polynomial."""
    d = (q1 - MN_A3[0], q2 - MN_A3[1])
    return np.array([[-(MN_A1[j][k] + 2 * MN_A2[j][k] * d[j]) for j in range(2)] for k in BRAIN_TO_MN])


def published_fibre_lengths(q1: float, q2: float) -> np.ndarray:
    d = (q1 - MN_A3[0], q2 - MN_A3[1])
    return np.array([MN_A0[k] + sum((MN_A1[j][k] + MN_A2[j][k] * d[j]) * d[j] for j in range(2)) - MN_TENDON[k]
                     for k in BRAIN_TO_MN])


def mass_matrix(q2: float) -> np.ndarray:
    """MotorNet's TwoDofArm inertia matrix (motornet/skeleton.py), written from its published form."""
    s = MN_SKELETON
    c = math.cos(q2)
    m11 = s["m1"] * s["l1g"] ** 2 + s["i1"] + s["m2"] * (s["l2g"] ** 2 + s["l1"] ** 2 + 2 * s["l1"] * s["l2g"] * c) \
        + s["i2"]
    m12 = s["m2"] * (s["l2g"] ** 2 + s["l1"] * s["l2g"] * c) + s["i2"]
    m22 = s["m2"] * s["l2g"] ** 2 + s["i2"]
    return np.array([[m11, m12], [m12, m22]])


def run(plant: Plant, alpha, seconds: float, dt: float = 0.01) -> np.ndarray:
    rows = []
    for _ in range(round(seconds / dt)):
        plant.exchange(np.asarray(alpha, dtype=float), dt)
        rows.append(plant.record())
    return np.array(rows)


def test_arm26_has_arm6s_interface_and_the_published_numbers(fmu):
    arm6_names = {v.name for v in variables.VARIABLES if v.causality in ("input", "output")}
    description = read_model_description(str(fmu))
    by_name = {v.name: v for v in description.modelVariables}
    assert arm6_names <= set(by_name)
    assert description.coSimulation.canGetAndSetFMUstate and description.coSimulation.canSerializeFMUstate
    assert by_name["m_upper"].variability == by_name["m_fore"].variability == "tunable"
    assert validate_plant(fmu).ok
    assert default_port_map_path(fmu).name == "arm26.toml"
    with Plant(fmu) as plant:
        assert plant.link_lengths == (0.309, 0.333)
        assert tuple(plant.get("m_upper", "m_fore")) == (1.82, 1.43)
        k1, k2 = plant.get("gyration_radius_upper", "gyration_radius_fore")
        assert 1.82 * k1 ** 2 == pytest.approx(0.051, rel=1e-12) and 1.43 * k2 ** 2 == pytest.approx(0.057, rel=1e-12)
        for name, published in (("max_isometric_force", MN_F_MAX), ("optimal_fibre_length", MN_L_OPT),
                                ("tendon_slack_length", MN_TENDON)):
            assert tuple(plant.get(*variables.names(name))) == tuple(published[k] for k in BRAIN_TO_MN)
    assert tuple(m.motornet_name for m in variables.ARM26_MUSCLES) == tuple(MN_NAMES[k] for k in BRAIN_TO_MN)


@pytest.mark.parametrize("pose", [(0.0, math.pi / 2), (-0.45, 2.0), (0.8, 0.42), (0.3, 1.2)])
def test_moment_arms_and_fibre_lengths_are_motornets_polynomials(fmu, pose):
    with Plant(fmu, RAW_MAP, start_pose=pose) as plant:
        arms = np.column_stack([plant.get(*variables.names("moment_arm_shoulder")),
                                plant.get(*variables.names("moment_arm_elbow"))])
        lengths = plant.get(*variables.names("length"))
    np.testing.assert_allclose(arms, published_moment_arms(*pose), rtol=0, atol=1e-15)
    np.testing.assert_allclose(lengths, published_fibre_lengths(*pose), rtol=0, atol=1e-15)
    # brain roles: 0 and 1 flex the shoulder, 2 and 3 extend it; 0 and 4 flex the elbow, 3 and 5 extend it
    assert (np.sign(arms) == [[1, 1], [1, 0], [-1, 0], [-1, -1], [0, 1], [0, -1]]).all()


def test_energy_is_conserved_without_muscle_torques_friction_or_limits(fmu):
    """A free two-segment arm (passive_joints false: MotorNet's arm, no spring, no friction):
    kinetic energy 1/2 qd' M(q) qd, with MotorNet's M, stays constant to the integrator's
    tolerance (rel_tol = abs_tol = 1e-8) over 2 s of large swings."""
    parameters = dict(muscle_torques=False, joint_limits=False, passive_joints=False,
                      qd_shoulder_start=2.0, qd_elbow_start=-3.0)
    with Plant(fmu, RAW_MAP, start_pose=(0.2, 1.4), parameters=parameters) as plant:
        rows = run(plant, np.zeros(6), 2.0)
    energy = [0.5 * qd @ mass_matrix(q[1]) @ qd for q, qd in zip(rows[:, 2:4], rows[:, 4:6])]
    assert np.ptp(rows[:, 3]) > 1.0  # the elbow swung: M(q2) changed
    assert np.ptp(energy) / energy[0] < 1e-6


def test_passive_joint_springs_store_energy_and_friction_dissipates_it(fmu):
    """passive_joints (the default): with friction 0 the joint springs K (q - q_rest) make kinetic
    plus elastic energy 1/2 K1 (q1 - r1)^2 + 1/2 K2 (q2 - r2)^2 constant (same tolerance as above);
    with the default friction 3 N m s/rad the energy falls."""
    K1, K2, r1, r2 = 0.7, 1.3, 0.1, 1.5
    springs = dict(passive_stiffness_shoulder=K1, passive_stiffness_elbow=K2, passive_rest_shoulder=r1,
                   passive_rest_elbow=r2)
    base = dict(muscle_torques=False, joint_limits=False, qd_shoulder_start=2.0, qd_elbow_start=-3.0, **springs)

    def energies(parameters):
        with Plant(fmu, RAW_MAP, start_pose=(0.2, 1.4), parameters=parameters) as plant:
            rows = run(plant, np.zeros(6), 2.0)
        return np.array([0.5 * qd @ mass_matrix(q[1]) @ qd + 0.5 * K1 * (q[0] - r1) ** 2 + 0.5 * K2 * (q[1] - r2) ** 2
                         for q, qd in zip(rows[:, 2:4], rows[:, 4:6])]), rows

    conserved, rows = energies(dict(base, friction_shoulder=0.0, friction_elbow=0.0))
    kinetic = [0.5 * qd @ mass_matrix(q[1]) @ qd for q, qd in zip(rows[:, 2:4], rows[:, 4:6])]
    assert np.ptp(kinetic) / conserved[0] > 0.05      # the springs exchanged energy with the motion
    assert np.ptp(conserved) / conserved[0] < 1e-6
    damped, _ = energies(base)
    assert variables.ARM26_PASSIVE_JOINTS["friction_elbow"] == 3.0
    assert damped[-1] < 0.05 * damped[0]


@pytest.mark.parametrize("muscle", range(6))
def test_each_muscle_alone_moves_the_arm_as_its_moment_arms_predict(fmu, muscle):
    """From rest at (0, pi/2) (no passive force there), excitation 0.5 of one muscle: the torque r F
    accelerates the joints by M^-1 r F (the inertial coupling can turn a joint the muscle does
    not cross, or even against its own moment arm, as the biceps' elbow torque does the shoulder),
    so the joints and the hand J dq start in those directions. MotorNet's arm (passive_joints false):
    friction would add its own coupling through M^-1."""
    alpha = np.zeros(6)
    alpha[muscle] = 0.5
    with Plant(fmu, RAW_MAP, start_pose=REFERENCE, parameters=dict(passive_joints=False)) as plant:
        start = plant.record()
        rows = run(plant, alpha, 0.05)
    q1, q2 = REFERENCE
    arms = published_moment_arms(q1, q2)[muscle]
    predicted_dq = np.linalg.solve(mass_matrix(q2), arms)
    dq = rows[-1, 2:4] - start[2:4]
    assert (np.sign(dq) == np.sign(predicted_dq)).all()
    L1, L2 = MN_SKELETON["l1"], MN_SKELETON["l2"]
    jacobian = np.array([[-L1 * math.sin(q1) - L2 * math.sin(q1 + q2), -L2 * math.sin(q1 + q2)],
                         [L1 * math.cos(q1) + L2 * math.cos(q1 + q2), L2 * math.cos(q1 + q2)]])
    predicted = jacobian @ predicted_dq
    moved = rows[-1, 0:2] - start[0:2]
    assert np.linalg.norm(moved) > 1e-3
    # within 8 degrees: the posture, the moment arms and M change during the 50 ms
    assert moved @ predicted / (np.linalg.norm(moved) * np.linalg.norm(predicted)) > math.cos(math.radians(8))


def test_force_length_curve_peaks_at_the_optimal_fibre_length(fmu):
    """Isometric brachioradialis (brain muscle 4) at full excitation over elbow angles; with
    muscle torques off the arm stays put. Its force peaks where the fibre is closest to l_opt, equals
    F_max there to f_L's curvature, and falls off on both sides; no passive force below 1.4 l_opt."""
    muscle = 4
    alpha = np.zeros(6)
    alpha[muscle] = 1.0
    elbows = np.linspace(0.2, 2.6, 13)
    forces, lengths = [], []
    for q2 in elbows:
        with Plant(fmu, RAW_MAP, start_pose=(0.0, q2), parameters=dict(muscle_torques=False)) as plant:
            row = run(plant, alpha, 0.3)[-1]
        forces.append(row[18 + muscle])
        lengths.append(row[6 + muscle])
    normalised = np.array(lengths) / MN_L_OPT[BRAIN_TO_MN[muscle]]
    assert normalised.min() < 0.7 and normalised.max() > 1.15 and normalised.max() < 1.4
    peak = int(np.argmax(forces))
    assert peak == int(np.argmin(abs(normalised - 1.0)))
    # at the sample nearest l_opt, f_L = 1 - ((l_n - 1)/0.66)^2 >= 0.995
    assert forces[peak] == pytest.approx(MN_F_MAX[BRAIN_TO_MN[muscle]], rel=0.005)
    assert (np.diff(forces[:peak + 1]) > 0).all() and (np.diff(forces[peak:]) < 0).all()


@pytest.mark.parametrize("elbow_speed", [1.0, 3.0])
def test_force_falls_when_shortening_and_rises_when_lengthening(fmu, elbow_speed):
    """Brachioradialis at full activation on a freely swinging arm (muscle torques and passive joints
    off): its force
    over F_max f_L(l) (the isometric force at the same length) is Hill's hyperbola
    (f_L b + a_r v_n)/(f_L (b - v_n)) while shortening, and between 1 and 1.5 while lengthening."""
    muscle = 4
    alpha = np.zeros(6)
    alpha[muscle] = 1.0
    k = BRAIN_TO_MN[muscle]
    ratios = {}
    for sign in (1.0, -1.0):  # elbow flexing: the flexor shortens; extending: it lengthens
        parameters = dict(muscle_torques=False, joint_limits=False, passive_joints=False,
                          qd_elbow_start=sign * elbow_speed)
        with Plant(fmu, RAW_MAP, start_pose=(0.0, 1.2 - sign * 0.3), parameters=parameters) as plant:
            row = run(plant, alpha, 0.3, dt=0.3)[-1]  # activation is 1 - 1e-4 after 0.3 s
        l_n, v_n = row[6 + muscle] / MN_L_OPT[k], row[12 + muscle] / MN_L_OPT[k]
        f_l = 1 - ((l_n - 1) / 0.66) ** 2
        ratios[sign] = (row[18 + muscle] / MN_F_MAX[k]) / f_l
        if sign > 0:
            assert v_n < 0
            a_r = 0.41 * f_l if l_n > 1 else 0.41
            assert ratios[sign] == pytest.approx((f_l * 5.2 + a_r * v_n) / (f_l * (5.2 - v_n)), rel=1e-3)
    assert ratios[1.0] < 0.97 and 1.03 < ratios[-1.0] < 1.5


def test_state_save_and_restore_reproduce_a_trajectory_bit_for_bit(fmu):
    rng = np.random.default_rng(11)
    excitations = rng.uniform(0, 0.3, size=(60, 6))
    with Plant(fmu, RAW_MAP) as plant:
        run(plant, excitations[0], 0.2)
        state = plant.get_state()
        serialised = plant.serialize_state()
        first = np.array([plant.exchange(a, 0.01).copy() for a in excitations])
        plant.set_state(state)
        again = np.array([plant.exchange(a, 0.01).copy() for a in excitations])
    with Plant(fmu, RAW_MAP) as other:
        other.deserialize_state(serialised)
        moved = np.array([other.exchange(a, 0.01).copy() for a in excitations])
    assert np.ptp(first[:, 6:], axis=0).max() > 0.01  # the afferents changed along the way
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(first, moved)


def test_bad_inputs_and_parameters_give_clear_errors(fmu):
    with Plant(fmu, RAW_MAP) as plant:
        plant.exchange(np.zeros(6), 0.01)
        with pytest.raises(PlantError, match="alpha_3 must be finite, got NaN"):
            plant.exchange(np.array([0, 0, 0, math.nan, 0, 0]), 0.01)
        with pytest.raises(PlantError, match="m_fore must be positive"):
            plant.set_parameters(m_fore=-1.0)
        plant.set_parameters(m_fore=2.0)  # tunable mid-run, as the mass-change experiment needs
        assert plant.get("m_fore")[0] == 2.0
        plant.exchange(np.full(6, 0.2), 0.01)
    with pytest.raises(PlantError, match="m_upper must be positive"):
        Plant(fmu, parameters={"m_upper": -1.82})
    with pytest.raises(PlantError, match="max_isometric_force_2 must be positive"):
        Plant(fmu, parameters={"max_isometric_force_2": 0.0})
    with pytest.raises(PlantError, match=r"muscle 0 \(biceps\) has fibre length .* tendon_slack_length_0"):
        Plant(fmu, parameters={"tendon_slack_length_0": 0.5})
    with pytest.raises(PlantError, match="pe_unit_force_length .* must exceed pe_slack_length"):
        Plant(fmu, parameters={"pe_unit_force_length": 1.2})


def test_excitation_above_one_saturates(fmu):
    """alpha is the excitation u in [0, 1]: larger values act as 1, negative ones as 0."""
    with Plant(fmu, RAW_MAP, parameters=dict(muscle_torques=False)) as full, \
            Plant(fmu, RAW_MAP, parameters=dict(muscle_torques=False)) as over:
        np.testing.assert_array_equal(run(full, [1, 0, 1, 0, 1, 0], 0.2), run(over, [7, -3, 1, -1, 2, 0], 0.2))


def test_protocol_workspace_lies_inside_the_joint_limits_and_afferents_match_arm6s_ranges(fmu):
    """The center-out targets and training ranges are reachable inside arm26's joint limits, and at
    rest there (bag fibres at steady state, no tension) its afferents lie in arm6's documented
    ranges widened by 1.5 (Ia 0.03-0.21, II 0.11-0.75: docs/plant_swap.md), Ib = 0."""
    protocol = load_protocol()
    limits = variables.ARM26_JOINT_LIMITS
    assert limits["q_shoulder_min"] < protocol.shoulder_range[0] < protocol.shoulder_range[1] < limits["q_shoulder_max"]
    assert limits["q_elbow_min"] < protocol.elbow_range[0] < protocol.elbow_range[1] < limits["q_elbow_max"]
    with Plant(fmu) as probe:
        poses = [probe.inverse_kinematics(*t) for t in center_out_targets(protocol) + [protocol.center]]
    afferents = []
    for pose in poses:
        assert limits["q_shoulder_min"] < pose[0] < limits["q_shoulder_max"]
        assert limits["q_elbow_min"] < pose[1] < limits["q_elbow_max"]
        afferents.append(rest_afferents(pose, fmu))
    afferents = np.array(afferents)
    assert (afferents[:, 0:6] == 0).all()
    assert 0.03 / 1.5 < afferents[:, 6:12].min() and afferents[:, 6:12].max() < 0.21 * 1.5
    assert 0.11 / 1.5 < afferents[:, 12:18].min() and afferents[:, 12:18].max() < 0.75 * 1.5


def test_port_map_scales_alpha_by_the_table_and_reaches_arm6s_torque(fmu):
    """models/portmaps/arm26.toml carries variables.arm26_excitation_scale(); with it, a unit of brain
    alpha gives each muscle arm6's isometric joint torque at the reference pose (muscle torques off,
    so the fibres keep their reference lengths)."""
    scale = tomllib.loads((PORTMAP_DIR / "arm26.toml").read_text())["inputs"]["alpha"]["scale"]
    assert tuple(scale) == variables.arm26_excitation_scale()
    arm6_torque, arm26_torque = [], []
    for path, target in ((ensure_fmu(), arm6_torque), (fmu, arm26_torque)):
        for muscle in range(6):
            alpha = np.zeros(6)
            alpha[muscle] = 1.0
            with Plant(path, parameters=dict(muscle_torques=False)) as plant:  # its default map
                row = run(plant, alpha, 1.0, dt=0.5)[-1]
                arms = np.hypot(*plant.get(variables.names("moment_arm_shoulder")[muscle],
                                           variables.names("moment_arm_elbow")[muscle]))
            target.append(row[18 + muscle] * arms)
    np.testing.assert_allclose(arm26_torque, arm6_torque, rtol=2e-3)  # the scale's 4 digits


def test_memcheck_driver_runs_arm26(fmu):
    """The valgrind driver's scenario (states, serialisation, a mid-run mass change, bad values,
    instantiate/free cycles) on arm26, natively; `python -m plant_fmu.memcheck` runs it under
    valgrind for arm6 and arm26."""
    assert "arm26" in memcheck.MEMCHECK_VARIANTS
    report = memcheck.run(fmu, steps=200, cycles=50, use_valgrind=False)
    assert "200 steps and 50 instantiate/free cycles completed" in report
