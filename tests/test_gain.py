"""``--gain auto`` (cosim.linear.gain) on a case whose answer is known: the static network on arm6, whose
oscillation onset k* = 0.873 (0.64 Hz) was validated against the co-simulation to 0.2 % and
whose 10° disk phase margin lies at k = 0.748 (docs/linear.md §4-5).

One ``choose_gain`` call with a short protocol (2 training presentations of 10 s, 1 center-out
round) is shared by the module; the cache lives in a temporary folder.
"""
import json
import shutil
import warnings
import zipfile

import numpy as np
import pytest

from cosim.core.protocols import load_protocol
from cosim.linear import gain
from cosim.linear.operating import new_loop
from cosim.linear.validation import hold

SHORT = dict(training_targets=2, training_presentation_s=10.0, center_out_repetitions=1)
KNOWN_10DEG = 0.748          # static on arm6, docs/linear.md §5
KNOWN_ONSET = 0.873


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    folder = tmp_path_factory.mktemp("gain-cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("COSIM_CACHE_DIR", str(folder))
        yield folder


@pytest.fixture(scope="module")
def protocol():
    return load_protocol(**SHORT)


@pytest.fixture(scope="module")
def lines():
    return []


@pytest.fixture(scope="module")
def choice(cache, protocol, lines):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return gain.choose_gain("static", protocol=protocol, report=lines.append)


def test_auto_meets_the_margin_below_the_known_onset(choice):
    # onset and the 10° multiplier as validated (Brent to rtol 2e-3 in the search)
    assert choice.linear["onset_multiplier"] == pytest.approx(KNOWN_ONSET, rel=5e-3)
    assert choice.linear["multiplier"] == pytest.approx(KNOWN_10DEG, rel=5e-3)
    # the calibration never raises the gain; the margin only grows as k falls
    assert choice.multiplier <= choice.linear["multiplier"]
    assert choice.disk_phase_margin_deg >= gain.DEFAULT_MARGIN_DEG - 0.05
    assert choice.calibration[0]["multiplier"] == choice.linear["multiplier"]
    assert choice.confirmed


def test_calibration_descends_by_the_step_and_keeps_the_highest_good_gain(choice):
    tries = choice.calibration
    for before, after in zip(tries, tries[1:]):
        assert after["multiplier"] == pytest.approx(gain.STEP * before["multiplier"])
    passing = [t for t in tries if t["passed"]]
    best = min(t["error_cm"] for t in passing)
    assert choice.multiplier == max(t["multiplier"] for t in passing
                                    if t["error_cm"] <= best + gain.IMPROVEMENT_CM)
    for t in tries:
        assert t["passed"] == all(s["learned"] and s["hold_motion_m"] <= gain.OSCILLATION_LIMIT_M
                                  for s in t["seeds"])


def test_the_chosen_loop_holds_still(choice):
    """Noise off, plasticity frozen: after settling, the hand moves < 0.1 mm over 20 s (at the
    paper's slopes, past the onset, the same hold circles by tens of millimetres)."""
    start = new_loop("static", 1)
    try:
        hands = hold(start, choice.multiplier, seconds=50.0)
    finally:
        start.plant.close()
    last = hands[-2000:]                        # the last 20 s at 10 ms
    assert float(np.max(np.ptp(last, axis=0))) < 1e-4


def test_progress_lines_say_what_it_does(choice, lines):
    assert any("linearising" in line for line in lines)
    assert any("calibration trial" in line for line in lines)


def test_second_call_reads_the_cache(choice, cache, protocol):
    again = gain.choose_gain("static", protocol=protocol)
    assert again.cache["hit"] is True and choice.cache["hit"] is False
    assert again.multiplier == choice.multiplier
    assert again.seconds == pytest.approx(choice.seconds)
    stored = json.loads((cache / "gain" / f"{choice.key}.json").read_text())
    assert stored["multiplier"] == choice.multiplier


def test_the_key_changes_with_the_fmu_configuration_and_margin(tmp_path, protocol):
    from brain import load_config
    from plant_fmu.build import ensure_fmu

    cfg = load_config("static")
    fmu = ensure_fmu()
    base = gain.cache_key(cfg, fmu, "map", {}, protocol, 10.0)
    other = tmp_path / "arm6.fmu"
    shutil.copy(fmu, other)
    assert gain.cache_key(cfg, other, "map", {}, protocol, 10.0) == base   # same bytes, same key
    with zipfile.ZipFile(other, "a") as zf:
        zf.writestr("documentation/note.txt", "changed")
    assert gain.cache_key(cfg, other, "map", {}, protocol, 10.0) != base
    assert gain.cache_key(load_config("spinal"), fmu, "map", {}, protocol, 10.0) != base
    assert gain.cache_key(cfg, fmu, "map", {}, protocol, 20.0) != base
    assert gain.cache_key(cfg, fmu, "other map", {}, protocol, 10.0) != base


def test_a_fixed_gain_past_the_onset_warns_once_with_the_onset():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        text = gain.fixed_gain_warning("static", 1.0)
        quiet = gain.fixed_gain_warning("static", 0.6)
    assert quiet is None
    assert text is not None and "\n" not in text and "--gain auto" in text
    onset = float(text.split("onset at k = ")[1].split(",")[0])
    assert onset == pytest.approx(KNOWN_ONSET, rel=5e-3)


def test_hold_motion_measures_the_end_of_each_hold():
    class Run:
        t = np.arange(0.0, 10.0, 0.01)
        hand = np.zeros((t.size, 2))
        presentations = [{"phase": "center", "t_start": 0.0, "t_end": 5.0},
                         {"phase": "target", "t_start": 5.0, "t_end": 10.0},
                         {"phase": "train", "t_start": 0.0, "t_end": 10.0}]
    run = Run()
    run.hand[(run.t >= 3.5) & (run.t < 5.0), 0] = 0.02    # moves by 2 cm late in the first hold
    run.hand[(run.t >= 6.0) & (run.t < 7.5), 1] = 0.05    # the second hold is still at its end
    assert gain.hold_motion(run, ("center",)) == pytest.approx(0.02)
    assert gain.hold_motion(run, ("center", "target")) == pytest.approx(0.01)   # median of 0.02, 0
    assert gain.hold_motion(run, ("center", "target"), last_fraction=0.5) == 0.0  # the 2nd only
    with pytest.raises(ValueError):
        gain.hold_motion(run, ("drift",))


@pytest.mark.parametrize("text", ["abc", "0", "-1", "nan", "inf"])
def test_bad_gain_values_are_refused_with_their_name(text):
    with pytest.raises(gain.GainError, match="--gain"):
        gain.parse_gain(text)


def test_gain_values_parse():
    assert gain.parse_gain("auto") == "auto" and gain.parse_gain("AUTO") == "auto"
    assert gain.parse_gain("0.7") == 0.7


def test_a_resume_matches_the_gain_choice_not_its_cache_hit(choice):
    """``cosim run --gain auto --resume`` reads the choice from the cache (hit) where the killed
    run computed it (no hit): the run's identity must not change with that."""
    from cosim.core.simulation import gain_identity

    first = {"multiplier": choice.multiplier, "mode": "fixed", **choice.as_dict()}
    again = {**first, "cache": {**first["cache"], "hit": True}, "seconds": 0.0}
    assert gain_identity(first) == gain_identity(again)
    other = {**first, "multiplier": 0.5 * first["multiplier"]}
    assert gain_identity(other) != gain_identity(first)


def test_configuration_4_alpha_scale_reaches_the_loop_once(monkeypatch):
    """choose_gain hands the caller's map on; new_loop and the trials compose configuration 4's
    ``[motor] alpha_scale`` onto it, so the plant sees each factor once (it used to be squared)."""
    from brain import load_config
    from cosim.core.portmap import config_port_map, load_port_map
    from plant_fmu.build import ensure_fmu

    seen = {}

    class Stop(Exception):
        pass

    def capture(config, *, port_map=None, **kwargs):
        seen["port_map"] = port_map
        raise Stop

    monkeypatch.setattr(gain, "linear_gain", capture)
    with pytest.raises(Stop):
        gain.choose_gain("synergistic", use_cache=False)
    arm6 = ensure_fmu()
    cfg = load_config("synergistic")
    reached = config_port_map(cfg, seen["port_map"], arm6)      # what new_loop builds from it
    base = load_port_map(None, arm6)
    factors = cfg.values["motor"]["alpha_scale"]
    assert [s.scale for s in reached.inputs] == [b.scale * f for b, f in zip(base.inputs, factors)]


def _scripted_choice(monkeypatch, tmp_path, margin_at_1, outcomes):
    """choose_gain with the margins step and the calibration trials replaced by a script:
    ``outcomes`` maps a multiplier (rounded to 4 digits) to (still, learned, error_cm)."""
    monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path))
    k0 = 1.0 if margin_at_1 >= gain.DEFAULT_MARGIN_DEG else 0.75
    monkeypatch.setattr(gain, "linear_gain", lambda *a, **k: {
        "multiplier": k0, "disk_phase_margin_deg": margin_at_1, "operating_point": None})
    asked = []

    def trials(config, k, **kwargs):
        asked.append(round(k, 4))
        still, learned, error = outcomes[round(k, 4)]
        return {"multiplier": k, "passed": still and learned, "still": still, "error_cm": error,
                "seeds": []}

    monkeypatch.setattr(gain, "calibration_trials", trials)
    return gain.choose_gain("cortical", use_cache=False), asked


def test_headroom_raises_the_gain_while_the_trained_loop_holds_still_and_reaches_better(monkeypatch, tmp_path):
    """arm26's cortical network: 48° of disk margin at k = 1, seed 1001 never learns; 1.25
    holds still and reaches 0.4 cm better, 1.5625 circles its targets: 1.25 is kept."""
    choice, asked = _scripted_choice(monkeypatch, tmp_path, 48.0, {
        1.0: (True, False, 3.28), 1.25: (True, False, 2.86), 1.5625: (False, False, 3.91)})
    assert asked == [1.0, 1.25, 1.5625]
    assert choice.multiplier == pytest.approx(1.25) and not choice.confirmed


def test_no_rise_without_a_clear_gain_then_the_usual_descent(monkeypatch, tmp_path):
    """1.25 oscillates: the search goes down from 1 as before and keeps 1 (0.8 is no better)."""
    choice, asked = _scripted_choice(monkeypatch, tmp_path, 71.0, {
        1.0: (True, True, 2.74), 1.25: (False, True, 4.94), 0.8: (True, True, 2.9)})
    assert asked == [1.0, 1.25, 0.8]
    assert choice.multiplier == pytest.approx(1.0) and choice.confirmed
    # a rise that holds still but reaches no better by IMPROVEMENT_CM is not taken either
    choice, asked = _scripted_choice(monkeypatch, tmp_path, 71.0, {
        1.0: (True, True, 2.74), 1.25: (True, True, 2.74 - 0.5 * gain.IMPROVEMENT_CM), 0.8: (True, True, 2.9)})
    assert asked == [1.0, 1.25, 0.8] and choice.multiplier == pytest.approx(1.0)


def test_no_rise_where_the_margins_cap_the_gain(monkeypatch, tmp_path):
    """Below the margin target at k = 1 the margins' choice (< 1) is the ceiling."""
    choice, asked = _scripted_choice(monkeypatch, tmp_path, 4.0, {
        0.75: (True, True, 3.0), 0.6: (True, True, 3.1)})
    assert asked == [0.75, 0.6] and choice.multiplier == pytest.approx(0.75)


def test_the_default_gain_is_1_on_arm6_and_auto_on_another_calibrated_plant():
    from pathlib import Path

    from plant_fmu.build import ensure_fmu

    arm6, arm26 = ensure_fmu(), ensure_fmu(Path(__file__).resolve().parents[1] / "models" / "arm26.fmu")
    assert gain.resolve_gain(None) == 1.0 and gain.resolve_gain(None, arm6) == 1.0
    assert gain.resolve_gain(None, arm26) == "auto"
    assert gain.resolve_gain(None, arm26, calibrate=False) == 1.0      # the map as it is
    assert gain.resolve_gain("0.7", arm26) == 0.7 and gain.resolve_gain("auto", arm6) == "auto"
    # arm6 with other parameters is another arm: calibrated (needs_calibration), so auto by default
    assert gain.resolve_gain(None, arm6, plant_parameters={"L_upper": 0.34}) == "auto"
    assert gain.resolve_gain(None, None, plant_parameters={"m_fore": 1.2}) == "auto"
    with pytest.raises(gain.GainError, match="--gain"):
        gain.resolve_gain("-1", arm26)


def test_without_center_out_the_default_is_1_and_auto_is_refused_in_one_line():
    """The calibration trials are judged by their center-out holds: a protocol without any
    (a smoke run) keeps the configurations' slopes by default, and ``--gain auto`` says why not."""
    from pathlib import Path

    from plant_fmu.build import ensure_fmu

    arm26 = ensure_fmu(Path(__file__).resolve().parents[1] / "models" / "arm26.fmu")
    smoke = load_protocol(training_targets=1, training_presentation_s=1.0, center_out_repetitions=0)
    assert gain.resolve_gain(None, arm26, protocol=smoke) == 1.0
    with pytest.raises(gain.GainError, match="center-out") as error:
        gain.choose_gain("spinal", plant_path=arm26, protocol=smoke, use_cache=False)
    assert "\n" not in str(error.value)


def test_a_failed_margins_step_leaves_the_choice_to_the_trials(monkeypatch, tmp_path):
    """A loop the margins step cannot linearise (LinearisationError) is judged by the calibration
    trials from k = 1, without rises (no margin says there is headroom)."""
    from cosim.linear.brain_model import LinearisationError

    monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path))

    def fails(*args, **kwargs):
        raise LinearisationError("no rest at the center")

    asked = []

    def trials(config, k, **kwargs):
        asked.append(round(k, 4))
        return {"multiplier": k, "passed": True, "still": True, "error_cm": 3.0 + k, "seeds": []}

    monkeypatch.setattr(gain, "linear_gain", fails)
    monkeypatch.setattr(gain, "calibration_trials", trials)
    choice = gain.choose_gain("spinal", use_cache=False)
    assert asked == [1.0, 0.8]          # no rise; 0.8 is not better by IMPROVEMENT_CM
    assert choice.multiplier == 1.0 and choice.linear["notes"] == ["no rest at the center"]
    assert choice.disk_phase_margin_deg is None
