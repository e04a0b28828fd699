"""Summaries and tests across trials: mean +- sd, the Appendix's one-sided t-test, and the check
of our numbers against the paper's (Appendix "The model fails when elements are removed" and
"Comparison of the 5 configurations")."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats as _scipy_stats


def _sample(values, name: str) -> np.ndarray:
    values = np.asarray(values, dtype=float).ravel()
    if values.size == 0:
        raise ValueError(f"{name} is empty")
    if not np.all(np.isfinite(values)):
        raise ValueError(f"{name} contains nan or inf")
    return values


@dataclass(frozen=True)
class MeanSD:
    mean: float
    sd: float
    n: int

    def __str__(self) -> str:
        return f"{self.mean:.3g} ± {self.sd:.2g} (n={self.n})"


def mean_sd(values, ddof: int = 0) -> MeanSD:
    """Mean and standard deviation over trials, as the paper's "mean ± sd".

    ``ddof=0`` (numpy's default, the population sd) is assumed for the paper's numbers; pass
    ``ddof=1`` for the sample sd. A single value gets sd 0 with ddof=0.
    """
    values = _sample(values, "values")
    if values.size <= ddof:
        raise ValueError(f"need more than ddof={ddof} values, got {values.size}")
    return MeanSD(mean=float(values.mean()), sd=float(values.std(ddof=ddof)), n=values.size)


@dataclass(frozen=True)
class TTest:
    statistic: float
    p_value: float
    df: float
    alternative: str


def one_sided_t_test(sample, reference, alternative: str = "greater",
                     equal_var: bool = True) -> TTest:
    """Two-sample one-sided t-test of ``sample`` against ``reference`` (the intact model).

    ``alternative="greater"``: H1 is mean(sample) > mean(reference) (an ablation raising the
    error); ``"less"`` the opposite. Student's pooled-variance test by default (scipy's default;
    the Appendix only says "one-sided t-test"); ``equal_var=False`` gives Welch's. When both
    groups have zero variance the statistic is undefined and p is nan.
    """
    if alternative not in ("greater", "less"):
        raise ValueError(f"alternative must be 'greater' or 'less', got {alternative!r}")
    a = _sample(sample, "sample")
    b = _sample(reference, "reference")
    if a.size < 2 or b.size < 2:
        raise ValueError(f"each group needs at least 2 values, got {a.size} and {b.size}")
    if a.var() == 0 and b.var() == 0:
        return TTest(statistic=float("nan"), p_value=float("nan"),
                     df=float(a.size + b.size - 2), alternative=alternative)
    result = _scipy_stats.ttest_ind(a, b, equal_var=equal_var, alternative=alternative)
    return TTest(statistic=float(result.statistic), p_value=float(result.pvalue),
                 df=float(result.df), alternative=alternative)


def inside_paper_band(ours_mean: float, paper_mean: float, paper_sd: float,
                      n_sigma: float = 2.0) -> bool:
    """Whether our mean lies within ``n_sigma`` of the paper's sd around the paper's mean.

    A paper sd of 0 (e.g. "12 ± 0") asks for equality up to rounding.
    """
    if paper_sd < 0 or n_sigma <= 0:
        raise ValueError(f"need paper_sd >= 0 and n_sigma > 0, got {paper_sd}, {n_sigma}")
    if not all(math.isfinite(x) for x in (ours_mean, paper_mean, paper_sd)):
        raise ValueError("means and sd must be finite")
    tolerance = n_sigma * paper_sd + 1e-9 * max(1.0, abs(paper_mean))
    return abs(ours_mean - paper_mean) <= tolerance


@dataclass(frozen=True)
class PaperComparison:
    paper_mean: float
    paper_sd: float
    ours: MeanSD
    inside_two_sigma: bool


def compare_with_paper(values, paper_mean: float, paper_sd: float,
                       ddof: int = 0) -> PaperComparison:
    """Our mean ± sd over trials beside the paper's, and whether ours is inside its ±2σ."""
    ours = mean_sd(values, ddof=ddof)
    return PaperComparison(paper_mean=float(paper_mean), paper_sd=float(paper_sd), ours=ours,
                           inside_two_sigma=inside_paper_band(ours.mean, paper_mean, paper_sd))
