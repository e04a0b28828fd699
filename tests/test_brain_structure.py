"""Network structure: unit and connection counts, the hand-set matrices, heterogeneity."""
from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from brain import Network, load_config
from brain.spec import ANTAGONIST, MIXING_R, ago_core, antag_core
from brain.summary import format_summary, network_summary

DATA = np.load(Path(__file__).parent / "data" / "original_open_loop.npz")


def _projection_counts(name):
    return {p["name"]: p["connections"] for p in network_summary(name)["projections"]}


@pytest.mark.parametrize("name,n_units", [("spinal", 74), ("cortical", 74), ("static", 74),
                                          ("synergistic", 86), ("mixed", 74)])
def test_unit_counts(name, n_units):
    net = Network(load_config(name), seed=1)
    assert net.n_units == n_units == len(net.unit_names) == len(net.activities)
    sizes = {k: len(v) for k, v in net.populations.items()}
    c = ("SYNE", "SYNI") if name == "synergistic" else ("CE", "CI")
    n_c = 12 if name == "synergistic" else 6
    assert sizes == {"A": 18, "S_A": 6, "S_P": 6, "S_PA": 12, "M": 12, c[0]: n_c, c[1]: n_c,
                     "alpha": 6, "ACT": 1, "CHG": 1}
    assert network_summary(name)["n_units"] == n_units


def test_connection_counts_of_the_spinal_network_match_the_notes():
    counts = _projection_counts("spinal")
    # notes §3.5-3.6: all-to-all DH M->C/alpha, IC from all 18 A units to C and from Ib/Ia to M,
    # M->M all-to-all with zeros, C->C lateral lists with the unrelated null links.
    assert counts == {
        "A->S_A": 6, "S_A->S_PA": 12, "S_P->S_PA": 12, "S_P->CHG": 6, "S_PA->ACT": 12,
        "CHG->ACT": 1, "ACT->CE": 6, "ACT->CI": 6, "S_PA->M": 12, "M->M": 144,
        "M->CE": 72, "M->CI": 72, "M->alpha": 72, "A->CE": 108, "A->CI": 108, "A->M": 144,
        "CE->CE": 16, "CE->CI": 24, "CI->CE": 10, "CI->CI": 4, "alpha->alpha": 30,
        "CE->alpha": 6, "CI->alpha": 6}
    summary = network_summary("spinal")
    assert summary["n_plastic_synapses"] == 582   # the original's B2 build: 582 non-static
    assert summary["n_synapses"] == 889           # 907 with the 18 plant->A connections


def test_connection_counts_of_the_other_configurations():
    cortical = _projection_counts("cortical")
    assert cortical["S_PA->M"] == 144 and "M->M" not in cortical and cortical["ACT->M"] == 12
    static = _projection_counts("static")
    assert static["A->CE"] == static["A->CI"] == 72 and static["A->M"] == 144
    assert network_summary("static")["n_plastic_synapses"] == 6   # only the CHG detector
    syn = _projection_counts("synergistic")
    assert syn["M->SYNE"] == syn["M->SYNI"] == 144 and syn["SYNE->alpha"] == 24
    assert syn["SYNE->SYNI"] == 24 and syn["SYNI->SYNE"] == 12 and "alpha->alpha" not in syn
    mixed = _projection_counts("mixed")
    assert mixed["S_PA->M"] == 144 and "M->M" not in mixed
    text = format_summary(network_summary("synergistic"))
    assert "n_units 86" in text and "M->SYNE" in text


@pytest.mark.parametrize("name,tag", [("static", "B1"), ("spinal", "B2")])
def test_every_synapse_of_the_original_build_exists_here(name, tag):
    """The fixture's synapse table (plant->A excluded) equals ours, pair for pair and rule."""
    net = Network(load_config(name), seed=1)
    table = net.synapse_table()
    ours = Counter(zip(table["pre"], table["post"]))
    theirs = Counter(zip(DATA[f"{tag}_pre"], DATA[f"{tag}_post"]))
    assert ours == theirs
    rule_of = {"static": "static", "rga_21": "dh", "inp_sel": "ic", "chg": "chg"}
    ours_rule = dict(zip(zip(table["pre"], table["post"]), table["rule"]))
    for pre, post, kind in zip(DATA[f"{tag}_pre"], DATA[f"{tag}_post"], DATA[f"{tag}_type"]):
        expected = rule_of[kind]
        if tag == "B1" and kind == "rga_21":
            expected = "static"   # the original's frozen (rate 0) DH synapses: static here
        assert ours_rule[(pre, post)] == expected, (pre, post)


def test_static_weights_equal_the_original_ones():
    """Hand-set matrices (notes §3.5) and every fixed weight, against the original's build."""
    for name, tag in (("static", "B1"), ("spinal", "B2")):
        net = Network(load_config(name), seed=1)
        table = net.synapse_table()
        ours = dict(zip(zip(table["pre"], table["post"]), net.weights))
        static = [r == "static" for r in table["rule"]]
        fixed = {k for k, s in zip(zip(table["pre"], table["post"]), static) if s}
        for pre, post, w in zip(DATA[f"{tag}_pre"], DATA[f"{tag}_post"], DATA[f"{tag}_w0"]):
            if (pre, post) in fixed:
                assert ours[(pre, post)] == pytest.approx(w, abs=1e-12), (name, pre, post)


def test_hand_set_cores():
    ago, antag = ago_core(), antag_core()
    assert np.allclose(ago, ago.T) and np.all(np.diag(ago) == 1)
    for i in range(6):
        assert antag[i, ANTAGONIST[i]] == 1.0     # each unit gets 1 from its antagonist
    assert np.allclose(antag[:, 0], ago[:, 3])


def test_mixed_errors_matrix_is_the_papers_block_matrix():
    net = Network(load_config("mixed"), seed=1)
    b = net.built
    w = np.zeros((12, 12))
    m0, spa0 = b.populations["M"][0], b.populations["S_PA"][0]
    sel = (b.post >= m0) & (b.post < m0 + 12) & (b.pre >= spa0) & (b.pre < spa0 + 12)
    w[b.post[sel] - m0, b.pre[sel] - spa0] = b.w0[sel]
    r_star = w[:6, :6]
    assert np.allclose(r_star @ r_star.T, np.eye(6))          # orthonormal rows
    assert np.allclose(r_star * np.linalg.norm(MIXING_R, axis=1, keepdims=True), MIXING_R)
    assert np.allclose(w, np.block([[r_star, -r_star], [-r_star, r_star]]))


def test_thresholds_include_the_A_M_offset_and_heterogeneity_is_half_a_percent():
    cfg = load_config("spinal")
    flat = Network(cfg, seed=1, heterogeneity=False).built
    m = flat.populations["M"]
    assert np.allclose(flat.eta[m], 1.3 + 0.85 / 2)           # notes §3.2: M_thresh + w_sum/2
    het = Network(cfg, seed=1).built
    for pop in ("alpha", "M", "S_PA"):
        idx = het.populations[pop]
        for het_v, flat_v in ((het.beta, flat.beta), (het.tau, flat.tau)):
            ratio = het_v[idx] / flat_v[idx]
            assert np.all(np.abs(ratio - 1) <= 0.005) and np.ptp(ratio) > 0
    for pop in ("A", "S_A", "CE", "CI", "CHG"):
        idx = het.populations[pop]
        assert np.array_equal(het.tau[idx], flat.tau[idx])
        assert np.array_equal(het.eta[idx], flat.eta[idx])
    # switching heterogeneity off changes nothing else: same initial weights and CE/CI values
    assert np.array_equal(het.w0, flat.w0)
    c = np.concatenate([het.populations["CE"], het.populations["CI"]])
    assert np.array_equal(het.init[c], flat.init[c])


def test_ablations_change_what_they_name():
    cfg = load_config("spinal")
    base = Network(cfg, seed=2).built
    rules = base.rule

    def weights(net, source, target):
        b = net.built
        sel = np.isin(b.pre, b.populations[source]) & np.isin(b.post, b.populations[target])
        return b.w0[sel], b.lrate[sel], b.pre[sel]

    act = Network(cfg, seed=2, ablate={"act"})
    assert np.all(weights(act, "ACT", "CE")[0] == 0) and np.all(weights(act, "ACT", "CI")[0] == 0)
    dh = Network(cfg, seed=2, ablate={"dh"}).built
    assert np.all(dh.lrate[rules == 1] == 0) and np.array_equal(dh.w0, base.w0)
    ic = Network(cfg, seed=2, ablate={"ic"})
    w, lrate, _ = weights(ic, "A", "CE")
    assert np.all(lrate == 0) and np.allclose(w, 1.68 / 18)
    ia_ib = Network(cfg, seed=2, ablate={"ia_ib"})
    for target in ("CE", "M"):
        pre = weights(ia_ib, "A", target)[2]
        assert set(np.array(ia_ib.unit_names)[pre]) == {f"A{i}" for i in range(12, 18)}
    agon = Network(cfg, seed=2, ablate={"agonist_antagonist"})
    assert np.all(weights(agon, "CE", "CE")[0] == 0)
    w_ce_ci = weights(agon, "CE", "CI")[0]
    assert sorted(set(np.round(w_ce_ci, 6))) == [0.0, 0.5]     # only the trio links remain
    noise = Network(cfg, seed=2, ablate={"noise"})
    noise.set_noise(True)
    assert np.all(noise.built.noise_sigma == 0)
    with pytest.raises(ValueError, match="unknown ablation"):
        Network(cfg, seed=2, ablate={"cerebellum"})
