"""Wilcoxon rank tests, two-sided, as R's ``wilcox.test``: thin wrappers over scipy.

* :func:`rank_sum` — rank-sum (Mann–Whitney U) test of two groups,
  ``scipy.stats.mannwhitneyu``; R's ``wilcox.test(a, b)``.
* :func:`signed_rank` — signed-rank test of paired samples, ``scipy.stats.wilcoxon``
  with ``zero_method="wilcox"``; R's ``wilcox.test(a, b, paired = TRUE)``.

scipy computes the statistics' distributions; what these wrappers add is R's choice
between them (scipy's own ``method="auto"`` rule differs: it goes exact up to 8
values only, and its exact signed-rank test keeps going when there are zero
differences) and the reporting conventions of the report's tables:

* Exact p-value when there are no ties (and, paired, no zero differences) and the
  groups have fewer than :data:`EXACT_MAX_N` values — R's default; otherwise the
  normal approximation with the tie-corrected variance and a continuity correction
  of 1/2 towards the centre (R's ``correct = TRUE``).
* The statistic is U of group ``a`` (pairs ``a_i > b_j``, ties 1/2: R's ``W``) or V,
  the sum of the ranks of ``|a - b|`` over the positive differences (R's ``V``; scipy
  reports ``min(V, n (n + 1) / 2 - V)`` instead).
* The effect size is the rank-biserial correlation (:mod:`dsest.stats.effect`).
* Where R returns NaN — every value identical, every difference zero — the p-value
  is 1: the statistic sits at the centre of a degenerate distribution.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.stats import mannwhitneyu, rankdata, wilcoxon

from dsest.stats.effect import matched_pairs_rank_biserial, rank_biserial

__all__ = [
    "EXACT_MAX_N",
    "TestResult",
    "min_exact_p",
    "min_exact_p_paired",
    "rank_sum",
    "signed_rank",
]

#: R's ``wilcox.test`` uses the exact distribution below this group size (and no ties).
EXACT_MAX_N = 50


@dataclass(frozen=True)
class TestResult:
    """One two-sided test.

    ``statistic`` is U of group a (rank-sum) or V, the sum of positive ranks
    (signed-rank); ``n_a``/``n_b`` the group sizes used (for signed-rank both are
    the number of non-zero pairs); ``exact`` tells which p-value was computed;
    ``effect_size`` is the rank-biserial correlation in [-1, 1], positive when
    group a tends to be larger.
    """

    __test__ = False  # not a pytest test class, despite the name

    statistic: float
    p_value: float
    exact: bool
    n_a: int
    n_b: int
    effect_size: float


def _finite(values: ArrayLike, what: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float).ravel()
    if arr.size == 0:
        raise ValueError(f"{what} is empty")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} has non-finite values")
    return arr


def _has_ties(values: np.ndarray) -> bool:
    return bool(np.unique(values).size < values.size)


def rank_sum(a: ArrayLike, b: ArrayLike) -> TestResult:
    """Two-sided Wilcoxon rank-sum test of ``a`` (shape (n_a,)) against ``b`` (shape (n_b,)).

    Exact when the pooled values have no ties and both groups have fewer than 50
    values, else normal with continuity correction (R's rule). Raises ValueError
    for an empty or non-finite group.
    """
    x = _finite(a, "group a")
    y = _finite(b, "group b")
    m, n = x.size, y.size
    pooled = np.concatenate([x, y])
    exact = m < EXACT_MAX_N and n < EXACT_MAX_N and not _has_ties(pooled)
    if exact:
        res = mannwhitneyu(x, y, alternative="two-sided", method="exact")
    else:
        res = mannwhitneyu(x, y, alternative="two-sided", method="asymptotic", use_continuity=True)
    u = float(res.statistic)
    p = 1.0 if np.all(pooled == pooled[0]) else float(res.pvalue)
    return TestResult(
        statistic=u, p_value=p, exact=exact, n_a=m, n_b=n, effect_size=rank_biserial(u, m, n)
    )


def signed_rank(a: ArrayLike, b: ArrayLike) -> TestResult:
    """Two-sided Wilcoxon signed-rank test of the pairs ``(a_i, b_i)``, shapes (n,) and (n,).

    Zero differences are dropped (``n_a = n_b`` counts the rest). Exact when fewer
    than 50 remain and there were neither zero differences nor ties among
    ``|a - b|``, else normal with continuity correction (R's rule). Every difference
    zero gives V = 0, p = 1, n = 0. Raises ValueError for unequal lengths, empty or
    non-finite input.
    """
    x = _finite(a, "the first sample")
    y = _finite(b, "the second sample")
    if x.size != y.size:
        raise ValueError(f"paired samples differ in length ({x.size} vs {y.size})")
    d = x - y
    nonzero = d[d != 0]
    n = int(nonzero.size)
    if n == 0:
        return TestResult(statistic=0.0, p_value=1.0, exact=False, n_a=0, n_b=0, effect_size=0.0)
    absd = np.abs(nonzero)
    v = float(rankdata(absd)[nonzero > 0].sum())
    exact = n < EXACT_MAX_N and n == d.size and not _has_ties(absd)
    with warnings.catch_warnings():  # scipy < 1.13 warns below n = 10; R's rule decides here
        warnings.filterwarnings("ignore", "Sample size too small for normal approximation")
        res = wilcoxon(
            x,
            y,
            zero_method="wilcox",
            correction=True,
            alternative="two-sided",
            method="exact" if exact else "approx",
        )
    return TestResult(
        statistic=v,
        p_value=float(res.pvalue),
        exact=exact,
        n_a=n,
        n_b=n,
        effect_size=matched_pairs_rank_biserial(v, n),
    )


def min_exact_p(n_a: int, n_b: int) -> float:
    """The smallest two-sided exact p-value of a rank-sum test with group sizes n_a, n_b.

    ``2 / C(n_a + n_b, n_a)`` (both extreme orderings), capped at 1.
    """
    return min(1.0, 2.0 / math.comb(n_a + n_b, n_a))


def min_exact_p_paired(n: int) -> float:
    """The smallest two-sided exact p-value of a signed-rank test with ``n`` non-zero pairs.

    ``2 / 2^n`` (all signs alike), capped at 1; 1 for n = 0.
    """
    return min(1.0, 2.0 / 2**n) if n > 0 else 1.0
