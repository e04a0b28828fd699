"""Issue 8: the brain against the original network's open-loop responses.

``tests/data/original_open_loop.npz`` is trimmed from the shared fixture
(``tests/data/trim_fixture.py``): the recorded afferent table, S_P, initial activities and
weights, the activities on a 10 ms grid and (B2) the plastic weights at 0 and 10 s.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from brain import Network, load_config
from brain.config import with_overrides
from brain.open_loop import run_open_loop

DATA = np.load(Path(__file__).parent / "data" / "original_open_loop.npz")
ORIGINAL_TIMING = (0.000625, 0.005)                        # substep, plasticity interval (s)
TEN_MS_OPTION = dict(timing__plasticity_interval=0.010)    # the cheaper documented option


def run_fixture(tag, name, duration, **timing):
    """Our network driven like the original in reference ``tag``; activities in its order."""
    cfg = load_config(name)
    if timing:
        cfg = with_overrides(cfg, **timing)
    net = Network(cfg, seed=0, heterogeneity=False)
    order = [net.unit_names.index(n) for n in DATA["unit_names"]]
    x0 = np.empty(net.n_units)
    x0[order] = DATA[f"{tag}_act"][0]
    x0[net.populations["S_P"]] = DATA[f"{tag}_SP"]
    rec = run_open_loop(net, DATA["aff_table"], duration, sp=DATA[f"{tag}_SP"],
                        initial_activities=x0,
                        initial_weights=(DATA[f"{tag}_pre"], DATA[f"{tag}_post"],
                                         DATA[f"{tag}_w0"]))
    rows = np.round(DATA[f"{tag}_t"] / net.built.timing.interval).astype(int)
    return rec, rec.activities[rows][:, order], DATA[f"{tag}_act"].astype(float)


def _by_population(err):
    pops = np.array([n.rstrip("0123456789") for n in DATA["unit_names"]])
    return {p: float(err[:, pops == p].max()) for p in dict.fromkeys(pops)}


def test_the_shipped_configurations_run_at_the_original_timing():
    for name in ("spinal", "cortical", "static", "synergistic", "mixed"):
        timing = load_config(name)["timing"]
        assert (timing["substep"], timing["plasticity_interval"]) == ORIGINAL_TIMING, name


def test_b1_static_network_at_the_default_timing():
    # The fixture holds float32 activities (resolution 6e-8 below 1): nothing else may differ.
    _, ours, ref = run_fixture("B1", "static", 5.0)
    assert np.abs(ours - ref).max() < 1e-6


def test_b1_static_network_at_the_10_ms_option():
    # A threshold-triggered event (ACT's adaptation trigger) may move by tens of ms (docs/brain.md).
    _, ours, ref = run_fixture("B1", "static", 5.0, **TEN_MS_OPTION)
    worst = _by_population(np.abs(ours - ref))
    assert max(worst.values()) < 2e-2
    assert all(e < 1e-3 for pop, e in worst.items() if pop not in ("ACT", "CHG")), worst


@pytest.fixture(scope="module")
def b2():
    return run_fixture("B2", "spinal", 10.0)


def test_b2_spinal_learning_activities_up_to_10_s(b2):
    # 5.5e-4 measured: the original's one-interval DH read delay (docs/brain.md, item 1).
    _, ours, ref = b2
    assert np.abs(ours - ref).max() < 2e-3


@pytest.mark.parametrize("rule,sources", [("dh", ("M",)), ("ic", ("A",))])
def test_b2_weight_changes_follow_the_original(b2, rule, sources):
    rec = b2[0]
    ours_index = {(pre, post): k for k, (pre, post, _) in enumerate(rec.plastic_synapses)}
    kind = {"dh": "rga_21", "ic": "inp_sel"}[rule]
    sel = DATA["B2_plastic_type"] == kind
    cols = [ours_index[(p, q)] for p, q in zip(DATA["B2_plastic_pre"][sel],
                                               DATA["B2_plastic_post"][sel])]
    assert {rec.plastic_synapses[c][2] for c in cols} == {rule}
    ref = DATA["B2_W_0_10"][1, sel] - DATA["B2_W_0_10"][0, sel]
    at_10 = int(np.flatnonzero(np.isclose(rec.t_blocks, 10.0))[0])
    ours = rec.plastic_weights[at_10, cols] - rec.plastic_weights[0, cols]
    assert np.array_equal(rec.plastic_weights[0, cols], DATA["B2_W_0_10"][0, sel])
    assert np.corrcoef(ours, ref)[0, 1] >= 0.95
    assert 0.8 <= np.linalg.norm(ours) / np.linalg.norm(ref) <= 1.25


@pytest.mark.parametrize("name", ["spinal", "static"])
def test_halving_the_substep_changes_a_20_s_response_by_less_than_one_percent(name):
    cfg = load_config(name)
    half = with_overrides(cfg, timing__substep=cfg["timing"]["substep"] / 2)
    runs = [run_open_loop(Network(c, seed=1), DATA["aff_table"], 20.0, sp=DATA["B2_SP"])
            for c in (cfg, half)]
    a, b = runs[0].activities, runs[1].activities
    assert np.sqrt(np.mean((a - b) ** 2)) < 0.01 * np.sqrt(np.mean(b ** 2))
    per_unit = np.sqrt(np.mean((a - b) ** 2, axis=0)) / np.sqrt(np.mean(b ** 2, axis=0))
    assert per_unit.max() < 0.01
