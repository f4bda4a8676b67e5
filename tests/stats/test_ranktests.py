"""The scipy wrappers follow R's wilcox.test: exact/normal switch, continuity correction,
statistic conventions, degenerate inputs. The references here are computed independently
of scipy (enumeration, closed forms, R's normal formula written out); the R fixtures
themselves are in test_against_r.py."""

import itertools
import math

import numpy as np
import pytest
from scipy.stats import norm, rankdata

from dsest.stats.ranktests import (
    min_exact_p,
    min_exact_p_paired,
    rank_sum,
    signed_rank,
)


def u_of(a: np.ndarray, b: np.ndarray) -> float:
    """U of a by its definition: pairs a_i > b_j, ties 1/2."""
    return float(sum((x > y) + 0.5 * (x == y) for x in a for y in b))


def r_normal_p(z: float, var: float) -> float:
    """R's two-sided normal p with continuity correction: z = statistic - its mean."""
    z = (z - math.copysign(0.5, z) * (z != 0)) / math.sqrt(var)
    return min(1.0, 2 * min(norm.cdf(z), norm.sf(z)))


def tie_sum(values: np.ndarray) -> float:
    _, t = np.unique(values, return_counts=True)
    return float(np.sum(t.astype(float) ** 3 - t))


def rank_sum_normal_p(a: np.ndarray, b: np.ndarray) -> float:
    m, n = a.size, b.size
    big = m + n
    var = m * n / 12 * ((big + 1) - tie_sum(np.concatenate([a, b])) / (big * (big - 1)))
    return r_normal_p(u_of(a, b) - m * n / 2, var)


def signed_rank_normal_p(d: np.ndarray) -> float:
    d = d[d != 0]
    n = d.size
    v = rankdata(np.abs(d))[d > 0].sum()
    var = n * (n + 1) * (2 * n + 1) / 24 - tie_sum(np.abs(d)) / 48
    return r_normal_p(v - n * (n + 1) / 4, var)


def rank_sum_enumerated_p(a: np.ndarray, b: np.ndarray) -> float:
    pooled = np.concatenate([a, b])
    m, n = a.size, b.size
    u_obs = u_of(a, b)
    us = []
    for idx in itertools.combinations(range(m + n), m):
        mask = np.zeros(m + n, bool)
        mask[list(idx)] = True
        us.append(u_of(pooled[mask], pooled[~mask]))
    us_arr = np.array(us)
    tail = np.mean(us_arr >= u_obs) if u_obs > m * n / 2 else np.mean(us_arr <= u_obs)
    return min(1.0, 2 * tail)


def signed_rank_enumerated_p(d: np.ndarray) -> float:
    ranks = rankdata(np.abs(d))
    n = d.size
    v_obs = ranks[d > 0].sum()
    vs = np.array(
        [
            sum(r for r, s in zip(ranks, signs, strict=True) if s)
            for signs in itertools.product([0, 1], repeat=n)
        ]
    )
    tail = np.mean(vs >= v_obs) if v_obs > n * (n + 1) / 4 else np.mean(vs <= v_obs)
    return min(1.0, 2 * tail)


# --- rank-sum ----------------------------------------------------------------------------


@pytest.mark.parametrize("m,n", [(1, 1), (1, 5), (2, 2), (3, 4), (5, 5), (4, 7), (6, 3)])
def test_rank_sum_exact_equals_enumeration(m, n):
    rng = np.random.default_rng(m * 100 + n)
    for _ in range(3):
        a, b = rng.normal(size=m), rng.normal(0.7, size=n)
        res = rank_sum(a, b)
        assert res.exact
        assert res.statistic == u_of(a, b)
        assert res.p_value == pytest.approx(rank_sum_enumerated_p(a, b), rel=1e-12)


def test_rank_sum_switches_to_normal_at_fifty_like_r():
    # complete separation: exact p is 2 / C(m + n, m), far below the normal approximation
    a49, b49 = np.arange(49.0), np.arange(49.0) + 100
    res = rank_sum(a49, b49)
    assert res.exact and res.statistic == 0.0
    assert res.p_value == pytest.approx(2 / math.comb(98, 49), rel=1e-12)
    for a, b in [(np.arange(50.0), b49), (a49, np.arange(50.0) + 100)]:
        res = rank_sum(a, b)
        assert not res.exact
        assert res.p_value == pytest.approx(rank_sum_normal_p(a, b), rel=1e-12)
        assert res.p_value > 1e6 * 2 / math.comb(a.size + b.size, a.size)


def test_rank_sum_ties_use_corrected_normal_even_when_small():
    rng = np.random.default_rng(4)
    checked = 0
    for _ in range(60):
        m, n = rng.integers(2, 20, size=2)
        a, b = np.round(rng.normal(size=m), 1), np.round(rng.normal(0.5, size=n), 1)
        if np.unique(np.concatenate([a, b])).size == m + n:
            continue
        res = rank_sum(a, b)
        assert not res.exact
        assert res.statistic == u_of(a, b)
        assert res.p_value == pytest.approx(rank_sum_normal_p(a, b), rel=1e-12)
        checked += 1
    assert checked > 30


def test_rank_sum_continuity_correction_is_applied():
    a = np.array([1.0, 2.0, 2.0, 4.0, 5.0, 7.0])
    b = np.array([3.0, 6.0, 8.0, 9.0, 9.0, 10.0])
    res = rank_sum(a, b)
    m, n = a.size, b.size
    var = m * n / 12 * ((m + n + 1) - tie_sum(np.concatenate([a, b])) / ((m + n) * (m + n - 1)))
    z = u_of(a, b) - m * n / 2
    uncorrected = 2 * norm.sf(abs(z) / math.sqrt(var))
    corrected = 2 * norm.sf((abs(z) - 0.5) / math.sqrt(var))
    assert res.p_value == pytest.approx(corrected, rel=1e-12)
    assert res.p_value > 1.2 * uncorrected  # the correction moves p by about a fifth here


def test_rank_sum_statistic_is_u_of_group_a_and_effect_size():
    a = np.array([1.0, 2.0, 3.0])
    b = np.array([4.0, 5.0, 6.0, 7.0])
    ab, ba = rank_sum(a, b), rank_sum(b, a)
    assert ab.statistic == 0.0 and ba.statistic == 12.0
    assert ab.p_value == ba.p_value == pytest.approx(2 / math.comb(7, 3))
    assert ab.effect_size == -1.0 and ba.effect_size == 1.0
    assert (ab.n_a, ab.n_b) == (3, 4)
    tied = rank_sum([1.0, 2.0, 2.0], [2.0, 3.0])
    assert tied.statistic == 1.0  # 2 > 2 counts 1/2, twice
    assert tied.effect_size == pytest.approx(2 * 1.0 / 6 - 1)


def test_rank_sum_all_tied_is_p_one():
    res = rank_sum([2.0, 2.0], [2.0, 2.0, 2.0])
    assert res.p_value == 1.0 and res.statistic == 3.0 and res.effect_size == 0.0


def test_min_exact_p_is_attained():
    assert min_exact_p(2, 2) == pytest.approx(1 / 3)
    assert min_exact_p(1, 1) == 1.0
    assert min_exact_p(10, 10) == pytest.approx(2 / 184756)
    assert rank_sum([1.0, 2.0, 3.0], [4.0, 5.0, 6.0]).p_value == pytest.approx(
        min_exact_p(3, 3), rel=1e-12
    )


@pytest.mark.parametrize("a,b", [([], [1.0]), ([1.0], []), ([np.nan], [1.0]), ([1.0], [np.inf])])
def test_rank_sum_bad_groups_raise(a, b):
    with pytest.raises(ValueError):
        rank_sum(a, b)


# --- signed-rank -------------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 3, 5, 8, 11])
def test_signed_rank_exact_equals_enumeration(n):
    rng = np.random.default_rng(n)
    for _ in range(3):
        a, b = rng.normal(size=n), rng.normal(0.4, size=n)
        res = signed_rank(a, b)
        assert res.exact
        assert res.p_value == pytest.approx(signed_rank_enumerated_p(a - b), rel=1e-12)


def test_signed_rank_statistic_is_v_not_scipys_minimum():
    a = np.array([5.0, 6.0, 7.0, 8.0, 1.0])
    b = np.array([1.0, 1.0, 1.0, 1.0, 2.0])  # differences 4, 5, 6, 7, -1
    res = signed_rank(a, b)
    assert res.statistic == 14.0  # ranks 2 + 3 + 4 + 5; scipy's statistic would be 1
    assert signed_rank(b, a).statistic == 1.0
    assert res.effect_size == pytest.approx((14 - 1) / 15)
    assert res.p_value == signed_rank(b, a).p_value


def test_signed_rank_switches_to_normal_at_fifty_like_r():
    b49 = np.zeros(49)
    a49 = np.arange(1.0, 50.0)  # all differences positive and distinct
    res = signed_rank(a49, b49)
    assert res.exact and res.statistic == 49 * 50 / 2
    assert res.p_value == pytest.approx(min_exact_p_paired(49), rel=1e-12)
    a50 = np.arange(1.0, 51.0)
    res = signed_rank(a50, np.zeros(50))
    assert not res.exact and res.n_a == 50
    assert res.p_value == pytest.approx(signed_rank_normal_p(a50), rel=1e-12)
    assert res.p_value > 1e3 * min_exact_p_paired(50)


def test_signed_rank_zero_difference_is_dropped_and_forces_normal():
    a = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    b = np.array([1.0, 1.5, 2.25, 3.0, 3.7, 4.4])  # first pair is a zero difference
    res = signed_rank(a, b)
    assert res.n_a == res.n_b == 5
    assert res.statistic == 15.0 and not res.exact
    assert res.p_value == pytest.approx(signed_rank_normal_p(a - b), rel=1e-12)
    # the exact p of the 5 non-zero differences would be 2 / 32; R does not use it
    assert res.p_value != pytest.approx(1 / 16, rel=0.05)
    assert res.effect_size == 1.0


def test_signed_rank_ties_use_corrected_normal():
    a = np.array([3.0, 5.0, 2.0, 8.0, 6.0, 9.0, 4.0])
    b = np.array([1.0, 3.0, 3.0, 4.0, 2.0, 2.0, 5.0])  # |d| = 2, 2, 1, 4, 4, 7, 1
    d = a - b
    res = signed_rank(a, b)
    assert not res.exact
    assert res.statistic == float(rankdata(np.abs(d))[d > 0].sum())
    assert res.p_value == pytest.approx(signed_rank_normal_p(d), rel=1e-12)
    n = d.size
    var = n * (n + 1) * (2 * n + 1) / 24 - tie_sum(np.abs(d)) / 48
    uncorrected = 2 * norm.sf(abs(res.statistic - n * (n + 1) / 4) / math.sqrt(var))
    assert abs(res.p_value - uncorrected) > 0.01


def test_signed_rank_all_zero_differences():
    res = signed_rank([1.0, 2.0], [1.0, 2.0])
    assert res.p_value == 1.0 and res.n_a == 0 and res.statistic == 0.0
    assert res.effect_size == 0.0


def test_min_exact_p_paired_and_errors():
    assert min_exact_p_paired(5) == pytest.approx(1 / 16)
    assert min_exact_p_paired(1) == 1.0 and min_exact_p_paired(0) == 1.0
    with pytest.raises(ValueError):
        signed_rank([1.0, 2.0], [1.0])
    with pytest.raises(ValueError):
        signed_rank([], [])
    with pytest.raises(ValueError):
        signed_rank([1.0, np.nan], [1.0, 2.0])
