"""The as-run variants (``static@as-run``, ``mixed@as-run``): overlays of the text configurations
with what the authors' batch actually ran (notes §3.5, §3.9). Structure only, no simulation."""
from __future__ import annotations

import numpy as np
import pytest

from brain import ConfigError, load_config
from brain.config import CONFIG_DIR, config_variants, parse_config
from brain.spec import IC, MIXING_R, STATIC, build_spec
from brain.summary import format_summary, network_summary


def _projection(spec, name):
    return next(p for p in spec.projections if p.name == name)


def _matrix(proj, n_post, n_pre):
    """W[target, source] of a projection."""
    w = np.zeros((n_post, n_pre))
    for (i, j), value in zip(proj.pairs, proj.weights):
        w[j, i] = value
    return w


def test_the_shipped_variants_and_how_they_are_named():
    assert config_variants() == ("static@as-run", "mixed@as-run")
    assert config_variants("as-run") == config_variants() and config_variants("other") == ()
    for name in config_variants():
        cfg = load_config(name)
        base = name.partition("@")[0]
        assert cfg.name == name and cfg.base == base
        assert cfg.number == load_config(base).number
        assert cfg.path == CONFIG_DIR / "as_run" / f"{base}.toml"
        assert cfg.base_path == CONFIG_DIR / f"{base}.toml"
        header = cfg.path.read_text().split("\nbase =")[0]
        assert "AS RUN" in header and "model-notes.md §3." in header  # each cites the notes
        # every way of naming it gives the same configuration, and its name round-trips
        assert load_config(f"{cfg.number}@as-run").source_text == cfg.source_text
        assert load_config(cfg.path).source_text == cfg.source_text
        assert load_config(cfg.name).values == cfg.values


def test_static_as_run_has_plastic_input_correlation_afferents_with_the_noted_rule():
    text, as_run = build_spec(load_config("static")), build_spec(load_config("static@as-run"))
    for name in ("A->CE", "A->CI", "A->M"):
        assert _projection(text, name).rule == STATIC
    a_c = {name: _projection(as_run, name) for name in ("A->CE", "A->CI")}
    for proj in a_c.values():     # all 18 A units (Ib, Ia, II) onto the 6 C units (notes §3.6)
        assert proj.rule == IC and len(proj.pairs) == 18 * 6
        assert proj.lrate == 22.5 and proj.w_sum == 2.0 and proj.w_max == pytest.approx(0.64)
        assert set(proj.weights) == {0.1}
    a_m = _projection(as_run, "A->M")   # A[0:12] (Ib, Ia) onto the 12 M units
    assert a_m.rule == IC and len(a_m.pairs) == 12 * 12
    assert {i for i, _ in a_m.pairs} == set(range(12))
    assert a_m.lrate == 26.17 and a_m.w_sum == 1.0 and a_m.w_max == pytest.approx(0.2)
    assert set(a_m.weights) == {0.1}
    # the error ports of the IC rule are set on the targets; nothing else changes
    pops = {p.name: p for p in as_run.populations}
    assert pops["M"].ic_error_port == 1 and pops["CE"].ic_error_port == 0
    text_pops = {p.name: p for p in text.populations}
    assert text_pops["M"].ic_error_port == -1
    names = {p.name for p in text.projections}
    assert names == {p.name for p in as_run.projections}
    for name in names - {"A->CE", "A->CI", "A->M"}:
        assert _projection(text, name) == _projection(as_run, name)


def _realised_mixing_matrix() -> np.ndarray:
    """The original's S_PA->M matrix (notes §3.5): R^T with columns normalised by R's row norms,
    four flattened blocks (+, -, -, +) in one list, synapse k = (S_PA s, M t) with k = 12 s + t."""
    r_star_t = (MIXING_R / np.linalg.norm(MIXING_R, axis=1, keepdims=True)).T
    flat = np.concatenate([r_star_t.ravel(), -r_star_t.ravel(), -r_star_t.ravel(),
                           r_star_t.ravel()])
    w = np.empty((12, 12))
    for s in range(12):
        for t in range(12):
            w[t, s] = flat[12 * s + t]
    return w


def test_mixed_as_run_has_the_realised_matrix_of_the_notes():
    cfg = load_config("mixed@as-run")
    w = np.array(cfg["SPA_M"]["matrix"])
    np.testing.assert_allclose(w, _realised_mixing_matrix(), rtol=0, atol=1e-15)
    np.testing.assert_allclose(w[0, :4], [0.408, 0.408, 0.408, -0.408], atol=5e-4)  # notes §3.5
    assert not np.allclose(w[:6, :6] @ w[:6, :6].T, np.eye(6))   # "not orthogonal" (notes §3.5)
    built = _matrix(_projection(build_spec(cfg), "S_PA->M"), 12, 12)
    np.testing.assert_array_equal(built, w)
    r_star = MIXING_R / np.linalg.norm(MIXING_R, axis=1, keepdims=True)
    paper = np.block([[r_star, -r_star], [-r_star, r_star]])
    text = _matrix(_projection(build_spec(load_config("mixed")), "S_PA->M"), 12, 12)
    np.testing.assert_allclose(text, paper)
    assert not np.allclose(w, paper)
    np.testing.assert_allclose(np.sort(w.ravel()), np.sort(paper.ravel()))  # same entries
    assert [k for k, _, _ in cfg.overrides] == ["SPA_M.matrix"]


def test_the_merged_text_is_the_base_with_the_overrides_marked():
    cfg = load_config("static@as-run")
    base = load_config("static")
    assert [k for k, _, _ in cfg.overrides] == [
        "A_C.rule", "A_C.sources", "A_C.lrate", "A_C.w_max_frac", "A_C.init",
        "A_M.rule", "A_M.lrate", "A_M.w_max_frac", "A_M.init"]
    assert ("A_C.rule", "static", "ic") in cfg.overrides
    for section in base.values:         # everything the overlay does not name is the base's
        if section not in ("A_C", "A_M", "name", "description"):
            assert cfg.values[section] == base.values[section], section
    assert 'rule = "ic"   # <- as_run/static.toml' in cfg.source_text
    assert "base =" not in cfg.source_text      # a complete configuration, loadable on its own
    assert parse_config(cfg.source_text, "x.toml").values == cfg.values


def test_info_shows_the_difference():
    text = format_summary(network_summary("static@as-run"))
    assert "variant of 'static'" in text and "A_C.rule: 'static' -> 'ic'" in text
    assert "IC (eq:inp_corr)" in text
    d = network_summary("mixed@as-run")
    assert d["variant_of"]["config"] == "mixed"
    assert [o["key"] for o in d["variant_of"]["overrides"]] == ["SPA_M.matrix"]
    assert network_summary("static")["variant_of"] is None


@pytest.mark.parametrize("name,words", [
    ("static@as_rn", ["'static' has no variant 'as_rn'", "static@as-run, mixed@as-run"]),
    ("spinal@as-run", ["'spinal' has no variant 'as-run'", "available"]),
    ("brainstem@as-run", ["unknown configuration 'brainstem'", "before the '@'"]),
    ("static@", ["no variant ''"]),
    ("static@../static", ["no variant '../static'"]),
    ("static@as-run@as-run", ["no variant"]),
    ("statik", ["NAME@VARIANT (static@as-run, mixed@as-run)"]),
])
def test_bad_variant_names_give_a_clear_error(name, words):
    with pytest.raises(ConfigError) as info:
        load_config(name)
    for word in words:
        assert word in str(info.value)


@pytest.mark.parametrize("body,words", [
    ('base = "static"\nname = "x"\n[A_C]\nlratte = 1.0\n', ["unknown key", "A_C.lratte"]),
    ('base = "static"\nname = "x"\n[A_C]\nrule = "hebb"\n', ["expected one of", "A_C.rule"]),
    ('base = "static"\nname = "x"\n[A_M]\nrule = "ic"\n', None),   # lrate missing: at build
    ('base = "static"\nname = "x"\n[cerebellum]\nx = 1\n', ["unknown table", "cerebellum"]),
    ('base = "static"\nname = "x"\nA_C = 1\n', ["expected a table", "A_C"]),
    ('base = "brainstem"\nname = "x"\n', ["unknown base configuration", "base"]),
    ('base = "static"\n', ["must give its own name", "name"]),
    ('base = "static"\nname = "x"\n[SPA_M]\nmatrix = [[1.0]]\n', ["12 lists of 12", "SPA_M.matrix"]),
])
def test_a_bad_overlay_names_the_overlay_file_and_the_key(tmp_path, body, words):
    path = tmp_path / "overlay.toml"
    path.write_text(body)
    if words is None:
        cfg = load_config(path)
        with pytest.raises(ConfigError, match=r"required by this rule.*key 'A_M\."):
            build_spec(cfg)
        return
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert info.value.file == str(path)
    for word in words:
        assert word in str(info.value)


def test_an_overlay_may_name_a_base_file_and_add_a_table(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(f'base = "{CONFIG_DIR / "cortical.toml"}"\nname = "cortical, legacy arm"\n'
                    "[plant]\nlegacy_forearm_velocity = true\n[M]\nbeta = 1.6\n")
    cfg = load_config(path)
    assert cfg.base == "cortical" and cfg.values["plant"] == {"legacy_forearm_velocity": True}
    assert cfg["M"]["beta"] == 1.6 and ("M.beta", 1.5, 1.6) in cfg.overrides
    nested = tmp_path / "nested.toml"
    nested.write_text(f'base = "{path}"\nname = "y"\n')
    with pytest.raises(ConfigError, match="not another overlay"):
        load_config(nested)


def test_paper_variant_adds_the_as_run_rows_beside_the_text_rows():
    from cosim.study.paper import config_number, with_variant

    assert with_variant(("spinal", "static", "mixed"), "as-run") == (
        "spinal", "static", "static@as-run", "mixed", "mixed@as-run")
    assert with_variant(("static",)) == ("static",)
    assert config_number("static@as-run") == 3 and config_number("mixed") == 5
    with pytest.raises(ValueError, match="unknown --variant"):
        with_variant(("static",), "as-published")
