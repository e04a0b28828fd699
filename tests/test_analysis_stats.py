"""Summaries, the one-sided t-test and the paper band (cosim.analysis.stats), with hand-computed
answers."""
import math

import numpy as np
import pytest

from cosim.analysis import stats as st


def test_mean_sd_population_and_sample():
    values = [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]
    summary = st.mean_sd(values)
    assert (summary.mean, summary.sd, summary.n) == (5.0, 2.0, 8)
    assert st.mean_sd(values, ddof=1).sd == pytest.approx(math.sqrt(32 / 7))
    assert st.mean_sd([12.0]).sd == 0.0
    with pytest.raises(ValueError, match="nan"):
        st.mean_sd([1.0, float("nan")])


def test_one_sided_t_test_matches_the_hand_computation():
    ablated = [1.0, 2.0, 3.0, 4.0, 5.0]
    intact = [0.0, 1.0, 2.0, 3.0, 4.0]
    # pooled variance 2.5, t = 1 / sqrt(2.5 (1/5 + 1/5)) = 1, df = 8; P(T_8 > 1) = 0.17330
    greater = st.one_sided_t_test(ablated, intact, "greater")
    assert greater.statistic == pytest.approx(1.0)
    assert greater.df == 8
    assert greater.p_value == pytest.approx(0.173296, abs=1e-6)
    assert st.one_sided_t_test(ablated, intact, "less").p_value == pytest.approx(1 - 0.173296,
                                                                                 abs=1e-6)


def test_welch_variant_uses_the_welch_satterthwaite_df():
    a = [10.0, 12.0, 14.0, 30.0, 34.0]
    b = [9.0, 10.0, 11.0, 10.0, 10.0]
    result = st.one_sided_t_test(a, b, equal_var=False)
    va, vb = np.var(a, ddof=1) / 5, np.var(b, ddof=1) / 5
    assert result.statistic == pytest.approx((np.mean(a) - np.mean(b)) / math.sqrt(va + vb))
    assert result.df == pytest.approx((va + vb) ** 2 / (va ** 2 / 4 + vb ** 2 / 4))


def test_t_test_on_constant_groups_and_too_small_groups():
    assert math.isnan(st.one_sided_t_test([12.0, 12.0], [12.0, 12.0]).p_value)
    with pytest.raises(ValueError, match="at least 2"):
        st.one_sided_t_test([1.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="alternative"):
        st.one_sided_t_test([1.0, 2.0], [1.0, 2.0], "two-sided")


def test_inside_the_paper_band():
    assert st.inside_paper_band(3.3 + 4.8, 3.3, 2.4)          # exactly 2 sigma
    assert not st.inside_paper_band(3.3 + 4.81, 3.3, 2.4)
    assert st.inside_paper_band(12.0, 12.0, 0.0)              # "12 ± 0"
    assert not st.inside_paper_band(11.95, 12.0, 0.0)
    assert st.inside_paper_band(0.30, 0.42, 0.04, n_sigma=3)
    with pytest.raises(ValueError):
        st.inside_paper_band(1.0, 1.0, -0.1)


def test_compare_with_paper_summarises_our_trials():
    comparison = st.compare_with_paper([0.40, 0.44, 0.42, 0.46, 0.38], 0.42, 0.04)
    assert comparison.ours.mean == pytest.approx(0.42)
    assert comparison.ours.n == 5
    assert comparison.inside_two_sigma
    assert not st.compare_with_paper([0.2, 0.25], 0.42, 0.04).inside_two_sigma
