"""The protocol file, its validation, and the schedule it expands into (notes §3.8)."""
import math
import re
from collections import Counter

import numpy as np
import pytest

from cosim.core.plant import forward_kinematics, inverse_kinematics
from cosim.core.protocols import (
    DEFAULT_STAGES,
    MASS_STAGES,
    PAPER_STAGES,
    ProtocolError,
    build_schedule,
    center_out_targets,
    load_protocol,
)


def test_paper_protocol_durations_match_the_paper():
    p = load_protocol()
    assert p.training_targets == 16 and p.training_presentation_s == 40.0
    assert p.duration_s == pytest.approx(640 + 480)


def test_schedule_has_training_then_alternating_center_out():
    p = load_protocol()
    schedule = build_schedule(p, np.random.default_rng(0))
    phases = [s.phase for s in schedule]
    assert phases[:16] == ["train"] * 16
    assert phases[16:] == ["center", "target"] * 48
    counts = Counter(s.target_id for s in schedule if s.phase == "target")
    assert counts == {k: 6 for k in range(8)}
    for s in schedule:
        if s.phase == "target":
            assert math.dist(s.target_xy, (0.3, 0.3)) == pytest.approx(0.1)
        elif s.phase == "center":
            assert s.target_xy == (0.3, 0.3)


def test_training_targets_come_from_the_joint_ranges():
    p = load_protocol()
    schedule = build_schedule(p, np.random.default_rng(5))
    for s in schedule[:16]:
        q1, q2 = inverse_kinematics(*s.target_xy)
        assert -0.09 <= q1 <= 0.81 + 1e-12 and 0.42 <= q2 <= 2.52 + 1e-12


def test_same_rng_seed_same_schedule_and_different_seed_differs():
    p = load_protocol()
    a = build_schedule(p, np.random.default_rng(3))
    b = build_schedule(p, np.random.default_rng(3))
    c = build_schedule(p, np.random.default_rng(4))
    assert a == b and a != c


@pytest.mark.parametrize("q", [(0.0, math.pi / 2), (0.5, 1.2), (-0.09, 2.5), (0.8, 0.45)])
def test_inverse_kinematics_inverts_forward_kinematics(q):
    x, y = forward_kinematics(*q)
    assert inverse_kinematics(x, y) == pytest.approx(q, abs=1e-9)


def test_center_out_targets_start_at_zero_degrees():
    targets = center_out_targets(load_protocol())
    assert targets[0] == pytest.approx((0.4, 0.3)) and targets[2] == pytest.approx((0.3, 0.4))


def test_unreachable_target_is_an_error():
    with pytest.raises(ValueError, match="cannot reach"):
        inverse_kinematics(0.7, 0.0)


@pytest.mark.parametrize("text, message", [
    ("[training]\ntargetz = 3\n", "unknown key 'training.targetz'"),
    ("[training]\ntargets = -1\n", "key 'training.targets': invalid value -1"),
    ("[training]\npresentation_s = 'long'\n", "key 'training.presentation_s': invalid value 'long'"),
    ("[training]\nelbow_range = [2.0, 1.0]\n", "key 'training.elbow_range'"),
    ("[center_out]\nnoise = 1\n", "key 'center_out.noise': invalid value 1"),
    ("[training\n", "not valid TOML"),
    ("[drift]\ntargets = 2\n", "key 'drift.targets': invalid value 2"),
    ("[mass_change]\nlight = { m_upper = -0.8 }\n", "key 'mass_change.light'"),
    ("[mass_change]\nheavy = 1.2\n", "key 'mass_change.heavy': invalid value 1.2"),
    ("[direction_fields]\nbootstrap_level = 1.5\n", "key 'direction_fields.bootstrap_level'"),
    ("[direction_fields]\ngrid_points = 1\n", "key 'direction_fields.grid_points'"),
    ("[record]\ncompression = 'zstd'\n", "key 'record.compression': invalid value 'zstd'"),
    ("[record]\ncompression = 1\n", "key 'record.compression': invalid value 1"),
    ("[record]\ncompression_level = 10\n", "key 'record.compression_level': invalid value 10"),
])
def test_bad_protocol_files_name_the_key_and_value(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ProtocolError, match=re.escape(message)) as info:
        load_protocol(path)
    assert str(path) in str(info.value)


def test_overrides_are_validated():
    assert load_protocol(training_targets=2).training_targets == 2
    with pytest.raises(ProtocolError, match="training_targets"):
        load_protocol(training_targets=-3)
    with pytest.raises(ProtocolError, match="unknown protocol override"):
        load_protocol(nonsense=1)


# --- the stages after center-out: PD drift and mass change -------------------------------------

def test_paper_protocol_drift_and_mass_change_values():
    p = load_protocol()
    assert (p.drift_targets, p.drift_repetitions, p.drift_hold_s, p.drift_noise) == (10, 4, 5.0, False)
    assert p.mass_light == (("m_upper", 0.8), ("m_fore", 0.8))
    assert p.mass_heavy == (("m_upper", 1.2), ("m_fore", 1.2))
    assert p.stages_duration_s(PAPER_STAGES) == pytest.approx(640 + 480 + 400)
    assert p.stages_duration_s(MASS_STAGES) == pytest.approx(640 + 3 * 480)
    assert p.duration_s == p.stages_duration_s(DEFAULT_STAGES)


def test_drift_stage_has_40_reaches_to_10_targets_without_noise():
    p = load_protocol()
    schedule = build_schedule(p, np.random.default_rng(2), stages=PAPER_STAGES)
    drift = [s for s in schedule if s.stage == "drift"]
    assert [s.phase for s in drift] == ["center", "target"] * 40
    assert Counter(s.target_id for s in drift if s.phase == "target") == {k: 4 for k in range(10)}
    assert all(not s.noise and s.duration_s == 5.0 for s in drift)
    targets = {s.target_id: s.target_xy for s in drift if s.phase == "target"}
    assert targets[0] == pytest.approx((0.4, 0.3))
    for k, xy in targets.items():
        assert math.atan2(xy[1] - 0.3, xy[0] - 0.3) % (2 * math.pi) == pytest.approx(
            2 * math.pi * k / 10, abs=1e-12)
    assert sum(s.duration_s for s in schedule) == pytest.approx(p.stages_duration_s(PAPER_STAGES))
    # adding stages leaves training and center-out exactly as `cosim run` has them
    default = build_schedule(p, np.random.default_rng(2))
    assert schedule[:len(default)] == default
    assert all(s.noise == (s.phase == "train") for s in default)


def test_mass_stages_change_the_masses_at_their_first_presentation_only():
    p = load_protocol()
    schedule = build_schedule(p, np.random.default_rng(0), stages=MASS_STAGES)
    changes = [(s.index, s.stage, s.plant_parameters) for s in schedule if s.plant_parameters]
    first = {stage: next(s.index for s in schedule if s.stage == stage) for stage in ("light", "heavy")}
    assert changes == [(first["light"], "light", (("m_upper", 0.8), ("m_fore", 0.8))),
                       (first["heavy"], "heavy", (("m_upper", 1.2), ("m_fore", 1.2)))]
    for stage in ("light", "heavy"):
        reaches = [s for s in schedule if s.stage == stage and s.phase == "target"]
        assert Counter(s.target_id for s in reaches) == {k: 6 for k in range(8)}


@pytest.mark.parametrize("stages", [("center_out",), ("training", "center_out", "heavy", "light"),
                                    ("training", "center_out", "drift", "drift"),
                                    ("training", "center_out", "swim")])
def test_bad_stage_lists_are_rejected(stages):
    with pytest.raises(ProtocolError, match="stage"):
        build_schedule(load_protocol(), np.random.default_rng(0), stages=stages)


def test_mass_override_takes_a_table():
    p = load_protocol(mass_light={"m_upper": 0.5, "m_fore": 0.7})
    assert p.mass_light == (("m_upper", 0.5), ("m_fore", 0.7))
