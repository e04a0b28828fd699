"""One trial with the stages after center-out: files per stage, the mass change taking effect
mid-run, and the per-trial analyses (cosim.study.trial_analysis)."""
import json

import numpy as np
import pytest

from brain import Network, load_config
from brain.spec import MIXING_R
from cosim.core.protocols import PAPER_STAGES, load_protocol
from cosim.core.record import load_run
from cosim.core.trial_setup import spa_to_m_matrix
from cosim.core.trial_spec import TrialSpec
from cosim.study.paper import SHORT_PROTOCOL
from cosim.trial import run_trial

SHORT = load_protocol(**SHORT_PROTOCOL)
LIGHT = ("training", "center_out", "light")


def short(config: str, seed: int, **fields) -> TrialSpec:
    """A trial of ``config`` and ``seed`` on the shortened protocol, without figures or a bar."""
    overrides = {**SHORT_PROTOCOL, **fields.pop("protocol_overrides", {})}
    return TrialSpec(config=config, seed=seed, protocol_overrides=overrides, progress=False, figures=False,
                     **fields)


def test_default_trial_is_unchanged_by_the_stages(tmp_path):
    summary = run_trial(short("static", 1), tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.h5", "summary.json"]
    assert "stages" not in summary and summary["n_reaches"] == 8
    assert summary["simulated_s"] == pytest.approx(SHORT.duration_s)


def test_mass_change_takes_effect_mid_run(tmp_path):
    """Same seed, same schedule: identical until the light stage begins, different after."""
    changed = run_trial(short("static", 3, stages=LIGHT), tmp_path / "light")
    run_trial(short("static", 3, stages=LIGHT, protocol_overrides={"mass_light": {"m_upper": 1.0, "m_fore": 1.0}}),
              tmp_path / "same")
    before = [load_run(tmp_path / d / "run.h5").hand for d in ("light", "same")]
    after = [load_run(tmp_path / d / "light.h5") for d in ("light", "same")]
    assert np.array_equal(before[0], before[1])
    assert after[0].meta["stage"] == "light" and after[0].t[0] == pytest.approx(SHORT.duration_s + 0.01)
    gap = np.linalg.norm(after[0].hand - after[1].hand, axis=1)
    # the lighter arm moves differently from the stage's first 10 ms block on, > 1 mm apart later
    assert gap[0] > 0 and gap.max() > 1e-3
    light = changed["stages"]["light"]
    assert light["n_reaches"] == 8 and light["center_out_error_cm"] > 0
    assert changed["simulated_s"] == pytest.approx(SHORT.stages_duration_s(LIGHT))


def test_paper_trial_analysis_has_every_measure(tmp_path):
    run_trial(short("spinal", 2, stages=PAPER_STAGES, analyse=True), tmp_path)
    analysis = json.loads((tmp_path / "analysis.json").read_text())
    summary = json.loads((tmp_path / "summary.json").read_text())
    co, drift = analysis["center_out"], analysis["drift"]
    assert co["errors"] == [] and drift["errors"] == []
    assert co["error_cm"] == pytest.approx(summary["center_out_error_cm"], rel=1e-5)
    assert drift["error_cm"] == pytest.approx(summary["stages"]["drift"]["center_out_error_cm"],
                                              rel=1e-5)
    assert drift["n_reaches"] == 10 and drift["targets"] == 10
    tuning = co["tuning"]
    assert 0 <= tuning["n_tuned"] <= 12 and len(tuning["pds_paper"]) == 12
    assert np.asarray(tuning["cond_means"]).shape == (8, 12)
    assert all(-180 < tuning[k] <= 180 for k in ("main_axis_paper_deg", "main_axis_original_deg"))
    assert set(co["jpca"]) == {"paper", "original"}
    assert np.asarray(co["jpca"]["paper"]["projections"]).shape == (8, 50, 2)
    for key in ("m_drift_deg", "tension_drift_deg", "alpha_drift_deg"):
        values = np.asarray(drift[key])
        assert values.shape == ((12,) if key.startswith("m_") else (6,))
        assert np.all((values >= 0) & (values <= 180))
    # the required contraction from the plant's own lengths is the notes' matrix (§1.2)
    from cosim.analysis import NOTES_REQUIRED_CONTRACTION
    assert np.asarray(analysis["contraction"]) == pytest.approx(NOTES_REQUIRED_CONTRACTION, abs=2e-4)
    # one-to-one S_PA -> M of configuration 1, realised
    assert np.asarray(co["spa_to_m"]) == pytest.approx(np.eye(12) * np.diag(co["spa_to_m"]))


def test_realised_spa_to_m_weights():
    one_to_one = spa_to_m_matrix(Network(load_config("spinal"), seed=1))
    weight = load_config("spinal").values["SPA_M"]["weight"]
    assert one_to_one == pytest.approx(weight * np.eye(12))
    r = MIXING_R / np.linalg.norm(MIXING_R, axis=1, keepdims=True)
    mixed = spa_to_m_matrix(Network(load_config("mixed"), seed=1))
    assert mixed == pytest.approx(np.block([[r, -r], [-r, r]]))
