"""Calibration of a plant's interface terms (cosim.core.calibration, `cosim calibrate`), plant
parameters from the user (`--plant-param`, a port map's [parameters]) and configuration 4 on any plant.

The known answers: the reference plant arm6 seen through a map that scales and offsets its spindle
afferents (a_map = g a + h) must be calibrated back exactly (s = 1/g, o = -h/g) and its motor
inputs left alone; through a map that halves its motor inputs, the motor factor must be about 2
(the probe's response is linear in α to a few per cent over 0.3 s); through a map that makes its
elbow flexors 1.5 times stronger, the torque balance must take that back (flexor/extensor ratios
of the effective input scales 1 again, equal α drifting as on the reference).
"""
from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from brain import ConfigError, load_config
from cosim.cli import main
from cosim.core import calibration as cal
from cosim.core.plant import Plant
from cosim.core.plant_parameters import PlantParameterError, parse_assignments
from cosim.core.portmap import (
    AFFERENT_NAMES,
    DEFAULT_PORT_MAP,
    PORTMAP_DIR,
    config_port_map,
    load_port_map,
    parse_port_map,
)
from cosim.core.protocols import load_protocol
from cosim.paths import file_sha256
from plant_fmu.build import ensure_fmu, variant_fmu_path


@pytest.fixture(scope="module")
def arm26():
    return ensure_fmu(variant_fmu_path("arm26"))


@pytest.fixture(scope="module")
def arm6():
    return ensure_fmu()


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    """Calibrations and parameter maps in a cache of the test's own (numba's stays where it is: a
    cache dir of its own would compile the kernels anew, ~20 s)."""
    monkeypatch.setattr(cal, "cache_dir", lambda: tmp_path / "cache" / "calibration")


def arm6_map(tmp_path, afferent_scale=None, afferent_offset=None, alpha_scale=None):
    """The arm6 map with Ia and II (and alpha) through the given scale and offset."""
    text = DEFAULT_PORT_MAP.read_text()
    for kind in ("Ia", "II"):
        if afferent_scale is not None:
            names = ", ".join(f'"{kind}_{i}"' for i in range(6))
            text = text.replace(f"{kind} = [{names}]",
                                f"{kind} = {{ variables = [{names}], scale = {afferent_scale}, "
                                f"offset = {afferent_offset} }}")
    if alpha_scale is not None:
        names = ", ".join(f'"alpha_{i}"' for i in range(6))
        text = text.replace(f"alpha = [{names}]", f"alpha = {{ variables = [{names}], scale = {alpha_scale} }}")
    path = tmp_path / "map.toml"
    path.write_text(text)
    return path


def test_calibration_undoes_a_known_affine_map_of_the_reference_afferents(tmp_path, arm6):
    path = arm6_map(tmp_path, afferent_scale=2.0, afferent_offset=0.1)
    result = cal.calibrate(arm6, path)
    for kind in ("Ia", "II"):
        np.testing.assert_allclose(result.afferents[kind]["scale"], 0.5, rtol=1e-12)
        np.testing.assert_allclose(result.afferents[kind]["offset"], -0.05, atol=1e-12)
    assert result.alpha["factor"] == pytest.approx(1.0, rel=1e-12)   # same plant, same inputs
    np.testing.assert_allclose(result.alpha["balance"]["factors"], 1.0, rtol=1e-12)   # balanced as the reference
    # composed onto the map: the calibrated afferents are the reference's own, bit for bit up to round-off
    calibrated = cal.apply(load_port_map(path, arm6), result)
    for signal in calibrated.afferents[6:]:
        assert signal.scale == pytest.approx(1.0, rel=1e-12) and signal.offset == pytest.approx(0.0, abs=1e-12)


def test_spindle_maps_are_matched_at_the_same_joint_angles(arm26, monkeypatch):
    """arm26's muscle lengths are functions of the joint angles alone (its moment arms are
    polynomials in q), so its spindles at given angles do not depend on its segment lengths: the
    spindle maps, matched at the reference's joint poses (Calibration.spindle_poses), are the same for a 15 %
    longer arm, to round-off. Matched at each plant's own pose for the workspace's hand positions
    (algorithm 3), they were not: the longer arm's elbow moves less over the same 10 cm ring
    (the monoarticular triceps' II scale 1.54 at the default lengths)."""
    monkeypatch.setattr(cal, "motor_response", lambda *a, **k: np.ones((6, 2)))     # not what is tested
    monkeypatch.setattr(cal, "balance_factors", lambda *a, **k: {"factors": [1.0] * 6})
    monkeypatch.setattr(cal, "hand_drift", lambda *a, **k: 0.0)
    default = cal.calibrate(arm26)
    longer = cal.calibrate(arm26, plant_parameters={"L_upper": 0.36, "L_fore": 0.38})
    assert longer.poses != default.poses                # the motor probes' poses are each arm's own
    for kind in ("Ia", "II"):
        np.testing.assert_allclose(longer.afferents[kind]["scale"], default.afferents[kind]["scale"], rtol=1e-9)
        np.testing.assert_allclose(longer.afferents[kind]["offset"], default.afferents[kind]["offset"], atol=1e-9)
    # and the poses are the reference's: arm6's hand on the workspace, not arm26's
    protocol = load_protocol()
    ref = cal.reference_measurements(cal.workspace_points(protocol), protocol.center)
    assert default.spindle_poses == [list(q) for q in ref["poses"]]
    rows = cal._rest_rows(arm26, load_port_map(None, arm26), {}, ref["poses"])
    ii = [AFFERENT_NAMES.index(f"II_{i}") for i in range(6)]
    expected = np.stack([rows[:, ii].min(0), rows[:, ii].max(0)], 1)
    np.testing.assert_allclose(default.afferents["II"]["plant_range"], expected, rtol=1e-12)


def test_motor_factor_restores_the_reference_authority(tmp_path, arm6):
    """Inputs halved by the map: each muscle moves the arm about half as far per unit α from every
    workspace pose, and the common factor (geometric mean over muscles and poses) is 2. Exactly 2
    at the center; off it a single muscle's response is not quite proportional to its input
    (measured: ratios 1.86-2.13), and the geometric mean over the poses cancels it (1.999), so
    the fixed point needs no second pass on this plant."""
    result = cal.calibrate(arm6, arm6_map(tmp_path, alpha_scale=0.5))
    ratios = np.asarray(result.alpha["ratios"])
    assert ratios.shape == (len(result.points), 6)
    np.testing.assert_allclose(ratios[0], 2.0, rtol=0.005)
    np.testing.assert_allclose(ratios, 2.0, rtol=0.1)
    assert result.alpha["factor"] == pytest.approx(2.0, rel=0.005)
    assert len(result.alpha["iterations"]) == 1 and abs(np.log(result.alpha["residual"])) <= cal.MOTOR_TOLERANCE


def test_motor_factor_is_a_fixed_point_on_a_plant_not_linear_in_its_input(arm26):
    """arm26's Hill muscles move the arm more per unit of input the harder they are driven (the
    force-velocity curve steepens at low activation), so the first pass's factor leaves the
    calibrated arm moving less per unit α than the reference (measured: 1.349 first, 1.379 at the
    fixed point). Through the calibrated map, balance included, each muscle from each workspace
    pose must move the arm as far per unit α as the reference's, in the geometric mean, to the
    iteration's tolerance (the balance has geometric mean 1; measured 0.9996)."""
    result = cal.calibrate(arm26)
    factors = result.alpha["iterations"]
    assert len(factors) >= 2 and factors[-1] / factors[0] > 1.01
    calibrated = cal.apply(load_port_map(None, arm26), result)
    response = np.array([cal.motor_response(arm26, calibrated, {}, q) for q in result.poses])
    left, _ = cal.motor_factor(response, np.asarray(result.alpha["reference_response"]))
    assert abs(np.log(left)) <= 2 * cal.MOTOR_TOLERANCE


def test_report_says_when_the_motor_factor_did_not_converge(arm26, monkeypatch):
    """With no repeat allowed arm26's first pass is kept (1.349, 2 % short of the reference through
    the map): the ratio reported is that factor's, and the report says it is outside the tolerance."""
    monkeypatch.setattr(cal, "MOTOR_ITERATIONS", 0)
    result = cal.calibrate(arm26)
    assert len(result.alpha["iterations"]) == 1 and abs(np.log(result.alpha["residual"])) > cal.MOTOR_TOLERANCE
    assert result.alpha["factor"] == result.alpha["iterations"][0]
    line = next(x for x in cal.report_lines(result) if "fixed point" in x)
    assert line.endswith("(not within it after 0 repeats)")


def test_motor_probe_leaves_out_the_motion_of_a_passive_spring(arm26):
    """At a pose away from arm26's passive joint rest (0, π/2) the arm moves with every α at 0
    (0.022 and 0.029 rad in the probe's 0.3 s). The probe's response is the muscle's part alone, so
    it stays about the same per unit α for a drive ten times smaller (measured: within 0.7-1.35
    per muscle); with the spring's drift left in, the smaller drive's would be its 1.8 rad per
    unit α, 10-40 times every muscle's own response."""
    pose = (0.6, 1.0)
    before, after = cal._held(arm26, None, {}, pose, np.zeros(6), cal.ALPHA_PROBE_S)
    assert np.linalg.norm(after["q"] - before["q"]) > 0.02
    probe = np.linalg.norm(cal.motor_response(arm26, None, {}, pose), axis=1)
    small = np.linalg.norm(cal.motor_response(arm26, None, {}, pose, alpha=cal.ALPHA_PROBE / 10), axis=1)
    np.testing.assert_allclose(small / probe, 1.0, atol=0.5)


def test_torque_balance_takes_back_a_known_flexor_bias(tmp_path, arm6):
    """arm6 through a map whose elbow flexors (0 biceps, 4 brachialis) get 1.5 times the input: equal α
    then flexes the elbow 4 times faster than on the reference. The balance (6 factors, 2 joints: only
    the flexor/extensor ratios are determined) must bring the ratios of the effective input scales back
    to 1 (measured 1.04 and 1.00) and the drift under equal α back to the reference's (measured
    largest elbow |dq| 0.076 rad against 0.064 on the reference and 0.26 through the biased map)."""
    bias = [1.5, 1, 1, 1, 1.5, 1]
    path = arm6_map(tmp_path, alpha_scale=bias)
    result = cal.calibrate(arm6, path)
    effective = np.array([s.scale for s in cal.apply(load_port_map(path, arm6), result).inputs])
    assert effective[0] / effective[3] == pytest.approx(1.0, abs=0.08)      # biarticulars
    assert effective[4] / effective[5] == pytest.approx(1.0, abs=0.05)      # monoarticular elbow muscles
    drift = {name: np.abs(cal.equal_alpha_drift(arm6, pm, {}, result.poses)).max(axis=0)
             for name, pm in (("reference", load_port_map(None, arm6)), ("biased", load_port_map(path, arm6)),
                              ("calibrated", cal.apply(load_port_map(path, arm6), result)))}
    assert np.all(drift["biased"][:, 1] > 3 * drift["reference"][:, 1])
    np.testing.assert_array_less(drift["calibrated"][:, 1], 1.4 * drift["reference"][:, 1])
    assert any("torque balance" in line for line in cal.report_lines(result))


def test_co_contraction_probe_tells_a_plant_without_joint_impedance(arm26):
    """arm26 with its passive joints (the default) holds still under equal α about as the reference
    does; MotorNet's arm (passive_joints false) drifts several times farther, and the report says so."""
    center = load_protocol().center
    reference = cal.hand_drift(cal.reference_fmu(), DEFAULT_PORT_MAP, {}, center)
    with_joints = cal.hand_drift(arm26, None, {}, center)
    motornet = cal.hand_drift(arm26, None, {"passive_joints": False}, center)
    assert reference < 0.01 and with_joints < 0.02
    assert motornet > 3 * with_joints
    result = cal.calibrate(arm26, None, {"passive_joints": False})
    assert any("lacks joint impedance" in line for line in cal.report_lines(result))


def test_calibrated_map_is_complete_and_marks_what_it_was_computed_for(tmp_path, arm26):
    out = tmp_path / "arm26_calibrated.toml"
    path, result = cal.calibrate_to_file(arm26, out=out)
    assert path == out and result is not None
    text = out.read_text()
    assert text.startswith("# Port map calibrated by `cosim calibrate`")
    parsed, problems = parse_port_map(tomllib.loads(text), str(out))
    assert not problems
    table = dict(parsed.calibration)
    assert table["version"] == cal.ALGORITHM_VERSION and table["fmu_sha256"] == file_sha256(arm26)
    original = load_port_map(None, arm26)
    for before, after in zip(original.afferents[6:12], parsed.afferents[6:12]):   # Ia
        s = result.afferents["Ia"]["scale"][int(before.name[-1])]
        assert after.scale == pytest.approx(s * before.scale, rel=1e-15)
    factor, balance = result.alpha["factor"], result.alpha["balance"]["factors"]
    assert np.exp(np.mean(np.log(balance))) == pytest.approx(1.0, rel=1e-9)   # the balance keeps the authority
    for before, after, b in zip(original.inputs, parsed.inputs, balance):
        assert after.scale == pytest.approx(factor * b * before.scale, rel=1e-15)
    # what it chose is in [calibration] too (summary.json and `cosim sweep`'s table read it there)
    chosen = cal.calibration_table(parsed)
    assert chosen["motor_factor"] == factor and chosen["balance_factors"] == balance
    steps = " -> ".join(f"{f:.4f}" for f in result.alpha["iterations"])
    assert "fixed point (the probe repeated through the map" in text and steps in text   # the report says how
    assert "not within it" not in text
    assert chosen["seconds"] == pytest.approx(result.seconds, abs=0.05)
    assert not cal.needs_calibration(arm26, parsed, {})
    assert cal.needs_calibration(arm26, parsed, {"m_fore": 1.2})      # computed for other parameters
    assert cal.needs_calibration(ensure_fmu(variant_fmu_path("arm6_alt")), parsed, {})   # and for another FMU


def test_cache_key_depends_on_fmu_map_and_parameters(arm26):
    protocol = load_protocol()
    pm = load_port_map(None, arm26)
    text = (PORTMAP_DIR / "arm26.toml").read_text()
    key = cal.cache_key(arm26, pm, text, {}, protocol)
    assert key == cal.cache_key(arm26, pm, text, {}, protocol)
    others = {cal.cache_key(ensure_fmu(variant_fmu_path("arm6_alt")), pm, text, {}, protocol),
              cal.cache_key(arm26, pm, text + "\n# edited", {}, protocol),
              cal.cache_key(arm26, pm, text, {"m_fore": 1.2}, protocol),
              cal.cache_key(arm26, pm, text, {}, load_protocol(center_out_radius=0.08))}
    assert key not in others and len(others) == 4


def test_auto_calibration_leaves_the_reference_alone_and_caches_the_rest(arm6, arm26):
    lines = []
    assert cal.auto_calibrated(arm6, None, None, report=lines.append) is None
    assert cal.auto_calibrated(None, "x.toml") == "x.toml"
    assert lines == []
    first = cal.auto_calibrated(arm26, None, None, report=lines.append)
    second = cal.auto_calibrated(arm26, None, None, report=lines.append)
    assert first == second and "computed in" in lines[0] and "read from the cache" in lines[1]
    # a calibrated map is used as it is; the reference with other parameters is another arm
    assert cal.auto_calibrated(arm26, first, None) == first
    assert cal.needs_calibration(arm6, load_port_map(None, arm6), {"L_fore": 0.32})


def test_plant_parameters_are_checked_against_the_fmu(arm26):
    with pytest.raises(PlantParameterError, match=r"no variable named 'm_for' \(closest: m_fore"):
        Plant(arm26, parameters={"m_for": 1.0})
    with pytest.raises(PlantParameterError, match="m_fore is a Real; give a number"):
        Plant(arm26, parameters={"m_fore": "heavy"})
    with pytest.raises(PlantParameterError, match="passive_joints is a Boolean"):
        Plant(arm26, parameters={"passive_joints": "maybe"})
    with pytest.raises(PlantParameterError, match="hand_x is computed by the FMU"):
        Plant(arm26, parameters={"hand_x": 0.1})
    with pytest.raises(PlantParameterError, match="m_fore must be finite, got NaN"):
        Plant(arm26, parameters={"m_fore": "nan"})
    with pytest.raises(PlantParameterError, match="write NAME=VALUE"):
        parse_assignments(["m_fore"])
    with Plant(arm26, parameters={"m_fore": "2", "passive_joints": "false"}) as plant:
        assert plant.parameters == {"m_fore": 2.0, "passive_joints": False}
        assert tuple(plant.get("m_fore")) == (2.0,)


@pytest.mark.parametrize("argument, message", [
    ("L_for=0.3", "has no variable named 'L_for' (closest: L_fore"),
    ("m_fore=abc", "m_fore is a Real"),
    ("m_fore=-1", "m_fore must be positive"),
    ("m_fore", "write NAME=VALUE"),
])
def test_plant_param_errors_are_one_line(capsys, arm26, argument, message):
    assert main(["calibrate", "--plant", str(arm26), "--plant-param", argument]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1 and "Traceback" not in err


def test_port_map_parameters_table_is_validated_and_applied(tmp_path, arm26):
    text = (PORTMAP_DIR / "arm26.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text + '\n[parameters]\nm_fore = "heavy"\n')
    with pytest.raises(Exception, match="parameters.m_fore"):
        Plant(arm26, bad)
    unknown = tmp_path / "unknown.toml"
    unknown.write_text(text + "\n[calibration]\nfmu_sha256 = \"x\"\nsalt = 1\n")
    with pytest.raises(Exception, match="calibration.salt"):
        Plant(arm26, unknown)
    short = tmp_path / "short.toml"
    short.write_text(text + "\n[calibration]\nfmu_sha256 = \"x\"\nbalance_factors = [1.0, 2.0]\n")
    with pytest.raises(Exception, match="calibration.balance_factors.*6 positive numbers"):
        Plant(arm26, short)
    good = tmp_path / "good.toml"
    good.write_text(text + "\n[parameters]\nm_fore = 1.6\n")
    with Plant(arm26, good) as plant:
        assert tuple(plant.get("m_fore")) == (1.6,)
    with Plant(arm26, good, parameters={"m_fore": 1.7}) as plant:     # the caller's win
        assert tuple(plant.get("m_fore")) == (1.7,)


def test_cli_plant_param_reaches_the_run_and_its_summary(tmp_path, arm26, capsys):
    out = tmp_path / "run"
    status = main(["run", "--plant", str(arm26), "--plant-param", "m_fore=1.6", "--train-targets", "1",
                   "--presentation-s", "1", "--center-out-reps", "0", "--out", str(out), "--no-progress"])
    assert status == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["plant_parameters"] == {"m_fore": 1.6}
    assert summary["calibration"]["plant_parameters"] == {"m_fore": 1.6}
    assert summary["calibration"]["fmu_sha256"] == file_sha256(arm26)


def test_synergistic_runs_on_arm26_with_its_alpha_scale_in_the_map(tmp_path, arm26):
    from cosim.core.trial_spec import TrialSpec
    from cosim.trial import run_trial

    cfg = load_config("synergistic")
    assert cfg.values["motor"]["alpha_scale"] == [1.0, 0.8, 0.8, 1.0, 0.88, 0.92]
    base = load_port_map(None, arm26)
    scaled = config_port_map(cfg, None, arm26)
    factors = cfg.values["motor"]["alpha_scale"]
    assert [s.scale for s in scaled.inputs] == [b.scale * f for b, f in zip(base.inputs, factors)]
    assert config_port_map(load_config("spinal"), "same", arm26) == "same"
    spec = TrialSpec(config="synergistic", plant=arm26, progress=False, figures=False,
                     protocol_overrides={"training_targets": 1, "training_presentation_s": 2.0,
                                         "center_out_repetitions": 0})
    summary = run_trial(spec, tmp_path / "syn")
    assert summary["simulated_s"] == pytest.approx(2.0) and np.isfinite(summary["error_last4_m"])


def test_motor_table_of_a_configuration_is_validated(tmp_path):
    from brain.config import parse_config

    text = (load_config("spinal").path).read_text()
    for table, match in (("[motor]\nalpha_scale = [1, 1]\n", "motor.alpha_scale"),
                         ("[motor]\nalpha_scale = [1, 1, 1, 1, 1, -1]\n", "motor.alpha_scale"),
                         ("[motor]\ngain = 1\n", "motor.gain")):
        with pytest.raises(ConfigError, match=match):
            parse_config(text + "\n" + table, tmp_path / "c.toml")


def test_a_quiet_run_does_not_hide_the_calibration_line_from_a_later_one(arm26, monkeypatch):
    """The calibration's one line is said once per process and map, but only once it was said."""
    from cosim.core import trial_setup

    monkeypatch.setattr(trial_setup, "_REPORTED_MAPS", set())
    protocol = load_protocol()
    lines = []
    trial_setup.plant_port_map(arm26, None, {}, protocol, report=None)
    trial_setup.plant_port_map(arm26, None, {}, protocol, report=lines.append)
    assert len(lines) == 1 and "read from the cache" in lines[0]
    trial_setup.plant_port_map(arm26, None, {}, protocol, report=lines.append)
    assert len(lines) == 1


def test_the_reference_is_measured_once_and_read_back_exactly(monkeypatch):
    """The reference's side of a calibration depends on the workspace only: measured once into the
    cache, then read back bit for bit (a calibration from the memo is the one measured); a damaged
    entry is measured again."""
    protocol = load_protocol()
    points = cal.workspace_points(protocol)
    first = cal.reference_measurements(points, protocol.center)
    stored = list(cal.cache_dir().glob("reference-*.json"))          # the test's own cache (private_cache)
    assert len(stored) == 1

    def no_probe(*args, **kwargs):
        raise AssertionError("the reference was measured again")

    with monkeypatch.context() as mp:
        mp.setattr(cal, "_rest_rows", no_probe)
        mp.setattr(cal, "_workspace_poses", no_probe)
        mp.setattr(cal, "motor_response", no_probe)
        again = cal.reference_measurements(points, protocol.center)
    assert again["poses"] == first["poses"] and again["drift"] == first["drift"]
    assert np.array_equal(again["rest"], first["rest"]) and np.array_equal(again["response"], first["response"])
    assert again["balance"]["factors"] == list(first["balance"]["factors"])
    stored[0].write_text('{"poses": [')                       # damaged: measured again
    assert np.array_equal(cal.reference_measurements(points, protocol.center)["rest"], first["rest"])
    other = cal.reference_measurements(points[:5], protocol.center)   # another workspace: its own entry
    assert len(other["poses"]) == 5 and len(list(cal.cache_dir().glob("reference-*.json"))) == 2
