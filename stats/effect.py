"""Rank-biserial correlations: the effect sizes reported next to the Wilcoxon tests."""

from __future__ import annotations

__all__ = ["matched_pairs_rank_biserial", "rank_biserial"]


def rank_biserial(u: float, n_a: int, n_b: int) -> float:
    """Rank-biserial correlation ``2 U / (n_a n_b) - 1`` of a rank-sum test, in [-1, 1].

    ``u`` is U of group a. +1: every value of a exceeds every value of b;
    -1: every value of a is below every value of b; 0: no tendency.
    """
    if n_a <= 0 or n_b <= 0:
        raise ValueError("group sizes must be positive")
    return 2.0 * u / (n_a * n_b) - 1.0


def matched_pairs_rank_biserial(v: float, n: int) -> float:
    """Matched-pairs rank-biserial correlation of a signed-rank test, in [-1, 1].

    ``(T+ - T-) / (T+ + T-)`` with ``T+ = v`` the sum of the ranks of the positive
    differences a - b and ``T+ + T- = n (n + 1) / 2`` over the ``n`` non-zero
    differences. 0 when every difference is zero (n = 0).
    """
    if n < 0:
        raise ValueError("n must be >= 0")
    if n == 0:
        return 0.0
    return 4.0 * v / (n * (n + 1)) - 1.0
