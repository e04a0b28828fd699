"""The isolated spinal cord and its direction fields (paper "Spinal stimulation produces
convergent direction fields"; notes §4)."""
import math

import numpy as np
import pytest

from brain import Network, load_config
from brain.spec import INPUT_UNIT, isolated_cord_spec, spinal_sites
from cosim.core.protocols import load_protocol
from cosim.study.direction_fields import condition_name, field_conditions, grid_poses, run_condition

# a 3 x 3 grid centred on the rest pose (0, pi/2), 1 s per run: cheap, and the centre point shows
# the resting field at rest
NEAR_REST = load_protocol(fields_shoulder_range=(-0.1, 0.1),
                          fields_elbow_range=(math.pi / 2 - 0.3, math.pi / 2 + 0.3),
                          fields_grid_points=3, fields_duration_s=1.0)
REST_POSE = 4


def test_isolated_cord_has_only_c_alpha_and_the_input():
    cfg = load_config("spinal")
    net = Network(cfg, seed=1, spec=isolated_cord_spec(cfg, (0, 3)))
    assert sorted(net.populations) == sorted(["CE", "CI", "alpha", INPUT_UNIT])
    assert net.plastic_synapses == []           # no learning anywhere
    table = net.synapse_table()
    drive = {(pre, post): w for pre, post, w in zip(table["pre"], table["post"], net.weights)
             if pre == "INP0"}
    assert drive == {("INP0", "CE0"): 5.0, ("INP0", "CE3"): 5.0,
                     ("INP0", "CI0"): 2.0, ("INP0", "CI3"): 2.0}
    assert not np.any(net.built.noise_sigma) and not np.any(net.built.adapt_amp)
    syn = load_config("synergistic")
    assert spinal_sites(syn) == ("SYNE", "SYNI", 12)
    assert len(field_conditions(12)) == 1 + 12 + 66 and len(field_conditions(6)) == 1 + 6 + 15
    with pytest.raises(ValueError, match="distinct integers in 0..5"):
        isolated_cord_spec(cfg, (6,))
    assert condition_name(()) == "rest" and condition_name((0, 3)) == "s0+3"


def test_grid_of_the_paper():
    poses = grid_poses(load_protocol())
    assert len(poses) == 25 and poses[0] == (-0.1, 0.2) and poses[-1] == pytest.approx((0.8, 2.3))


def test_stimulation_drives_the_cord_and_moves_the_hand_and_the_resting_field_is_small():
    rest = run_condition("spinal", (), NEAR_REST)
    site0 = run_condition("spinal", (0,), NEAR_REST)
    site3 = run_condition("spinal", (3,), NEAR_REST)
    assert grid_poses(NEAR_REST)[REST_POSE] == pytest.approx((0.0, math.pi / 2))
    # the stimulated CE is driven far above its resting activity (E_amp = 5 at its port 0)
    assert np.all(rest["ce_final"][:, 0] < 0.1) and np.all(site0["ce_final"][:, 0] > 0.5)
    # and muscle 0's motoneuron gains over its antagonist's (3), and vice versa: the pair's CI
    # gets I_amp too, so the stimulated site works mostly by inhibiting the antagonist
    def balance(r):
        return r["alpha_final"][:, 0] - r["alpha_final"][:, 3]

    assert np.all(balance(site0) > balance(rest) + 0.03)
    assert np.all(balance(site3) < balance(rest) - 0.03)
    # the hand moves differently at every starting pose (> 4 mm in 1 s)
    assert np.all(np.linalg.norm(site0["displacement"] - rest["displacement"], axis=1) > 0.004)
    # resting field: small at the rest pose, pointing back towards it elsewhere (convergent)
    at_rest = np.linalg.norm(rest["displacement"][REST_POSE])
    assert at_rest < 0.004 and at_rest < 0.5 * np.linalg.norm(site0["displacement"][REST_POSE])
    away = [i for i in range(9) if i != REST_POSE]
    to_rest = np.asarray(rest["start_xy"])[REST_POSE] - np.asarray(rest["start_xy"])[away]
    d = np.asarray(rest["displacement"])[away]
    cosine = np.sum(d * to_rest, axis=1) / np.linalg.norm(d, axis=1) / np.linalg.norm(to_rest, axis=1)
    assert np.median(cosine) > 0.8
