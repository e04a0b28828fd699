"""The second plant, models/arm6_alt.fmu (issue 7): a really different arm, built from the same C
sources, that the master and the brain drive through the same default port map."""
from __future__ import annotations

import math
import zipfile

import numpy as np
import pytest

from brain import Network, load_config
from cosim.core.loop import ClosedLoop
from cosim.core.plant import Plant, rest_afferents, validate_plant
from cosim.core.protocols import center_out_targets, load_protocol
from plant_fmu import variables
from plant_fmu.build import BuildError, build_fmu, ensure_fmu, variant_fmu_path

START_POSE = (0.0, math.pi / 2)


@pytest.fixture(scope="module")
def alt():
    return ensure_fmu(variant_fmu_path("arm6_alt"))


@pytest.fixture(scope="module")
def arm6():
    return ensure_fmu()


def test_variant_is_its_own_fmu_with_other_lengths_masses_and_gains(alt, arm6):
    report = validate_plant(alt)
    assert report.ok and report.problems == () and report.model_name == "arm6_alt"
    with zipfile.ZipFile(alt) as zf:
        assert "binaries/linux64/arm6_alt.so" in zf.namelist()
    names = ["L_upper", "L_fore", "m_upper", "m_fore"] + variables.names("muscle_gain")
    with Plant(alt) as second, Plant(arm6) as first:
        assert second.model_description.guid != first.model_description.guid
        assert second.link_lengths == (0.28, 0.34) and first.link_lengths == (0.3, 0.3)
        np.testing.assert_allclose(second.get(*names)[:4], [0.28, 0.34, 1.4, 0.8], rtol=0, atol=0)
        np.testing.assert_allclose(second.get(*names)[4:], 1.3 * first.get(*names)[4:], rtol=1e-12)
        # insertion points move with the segments: rest lengths (at q = (0, pi/2)) differ
        rest = variables.names("rest_length")
        assert np.abs(second.get(*rest) - first.get(*rest)).max() > 0.01


def test_center_out_targets_are_in_reach_and_the_plant_agrees_with_its_kinematics(alt):
    protocol = load_protocol()
    with Plant(alt) as probe:
        poses = [probe.inverse_kinematics(*t) for t in center_out_targets(protocol) + [protocol.center]]
    for target, pose in zip(center_out_targets(protocol) + [protocol.center], poses):
        assert -0.8 < pose[0] < math.pi - 0.1 and -0.1 < pose[1] < 5 * math.pi / 6  # inside the joint limits
        with Plant(alt, start_pose=pose) as plant:
            np.testing.assert_allclose(plant.record()[0:2], target, rtol=0, atol=1e-12)


def test_target_patterns_follow_the_plants_own_geometry(alt, arm6):
    target = (0.37, 0.37)
    with Plant(alt) as second, Plant(arm6) as first:
        pose_alt, pose_arm6 = second.inverse_kinematics(*target), first.inverse_kinematics(*target)
    assert max(abs(a - b) for a, b in zip(pose_alt, pose_arm6)) > 0.05
    ii = slice(12, 18)
    at_target_alt = rest_afferents(pose_alt, alt)[ii]
    # arm6's pose for the target puts the second arm's hand elsewhere, and its II pattern differs
    assert np.abs(at_target_alt - rest_afferents(pose_arm6, alt)[ii]).max() > 0.01
    assert np.abs(at_target_alt - rest_afferents(pose_arm6, arm6)[ii]).max() > 0.01


def test_second_plant_runs_a_short_closed_loop_with_the_brain(alt, arm6):
    """10 s of the spinal configuration (plasticity and noise on) reaching for a target."""
    target = (0.37, 0.37)
    hands, joints, afferents = {}, {}, {}
    for name, fmu in (("alt", alt), ("arm6", arm6)):
        plant = Plant(fmu, start_pose=START_POSE)
        net = Network(load_config("spinal"), seed=4)
        sp = net.sp_pattern_from_II(rest_afferents(plant.inverse_kinematics(*target), fmu)[12:18])
        net.set_sp_target(np.asarray(sp, dtype=float))
        loop = ClosedLoop(plant, net)
        rows, inputs = [], []
        for _ in range(100):
            loop.run(10)
            rows.append(plant.record())
            inputs.append(plant.afferents())
        plant.close()
        rows = np.array(rows)
        hands[name], joints[name], afferents[name] = rows[:, 0:2], rows[:, 2:4], np.array(inputs)
        assert loop.t == pytest.approx(10.0) and np.isfinite(rows).all()
    # the recorded hand is the second arm's own forward kinematics (L1 = 0.28, L2 = 0.34)
    q1, q2 = joints["alt"].T
    expected = np.column_stack([0.28 * np.cos(q1) + 0.34 * np.cos(q1 + q2),
                                0.28 * np.sin(q1) + 0.34 * np.sin(q1 + q2)])
    np.testing.assert_allclose(hands["alt"], expected, rtol=0, atol=1e-12)
    # the brain moved the arm (not pinned at the start) and inside its reach
    travelled = np.linalg.norm(np.diff(hands["alt"], axis=0), axis=1).sum()
    assert travelled > 0.02
    assert (np.linalg.norm(hands["alt"], axis=1) < 0.62).all()
    # same brain seed, same target: another plant gives another closed loop
    assert np.abs(afferents["alt"] - afferents["arm6"]).max() > 0.01



def test_variant_builds_by_name_or_default_path_and_unknown_names_are_refused(tmp_path):
    assert variant_fmu_path("arm6_alt").name == "arm6_alt.fmu"
    with pytest.raises(BuildError, match="unknown plant variant 'arm7'; known: arm6, arm6_alt"):
        build_fmu(tmp_path / "arm7.fmu", variant="arm7")
    # same sources, other start values: the two variants' modelDescriptions differ only there
    arm6_xml, alt_xml = variables.model_description_xml(), variables.model_description_xml("arm6_alt")
    changed = {line.split('name="')[1].split('"')[0] for a, line in zip(arm6_xml.splitlines(), alt_xml.splitlines())
               if a != line and "<ScalarVariable" in line}
    assert changed == {name for name, value in variables.VARIANTS["arm6_alt"].start_values
                       if value != variables.BY_NAME[name].start}
