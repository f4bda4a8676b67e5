"""Power of the report's rank-sum test by Monte Carlo: arrays of estimates in, power out.

An *experiment* compares ``n`` estimates of a stiffness ``k_a`` with ``n`` of ``k_b`` by the
two-sided Wilcoxon rank-sum test (:func:`dsest.stats.ranktests.rank_sum`, R's rule for
exact p-values) at level ``alpha``; it detects the change when ``p < alpha``. Given
simulated estimates for many independent experiments, the power at ``n`` is the fraction
of experiments that detect the change, with a Clopper–Pearson interval (scipy's exact
binomial interval). Experiment ``s`` at ``n`` uses the first ``n`` estimates of row ``s``,
so the counts share their trials (common random numbers: the curve is smooth in ``n``,
each point is still an unbiased estimate).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.stats import binomtest

from dsest.stats.ranktests import rank_sum

__all__ = [
    "POWER_CI_LEVEL",
    "PowerPoint",
    "binomial_interval",
    "detects",
    "power_curve",
    "smallest_n",
]

#: Confidence level of the power's binomial interval.
POWER_CI_LEVEL = 0.95


@dataclass(frozen=True)
class PowerPoint:
    """The estimated power at ``n`` estimates per group: ``detected`` of ``experiments``
    (``power`` = their ratio) with the Clopper–Pearson interval ``[low, high]`` at
    :data:`POWER_CI_LEVEL`."""

    n: int
    experiments: int
    detected: int
    power: float
    low: float
    high: float


def binomial_interval(
    successes: int, trials: int, level: float = POWER_CI_LEVEL
) -> tuple[float, float]:
    """The exact (Clopper–Pearson) interval of a proportion ``successes / trials``."""
    if trials < 1 or not 0 <= successes <= trials:
        raise ValueError(f"need 0 <= successes <= trials and trials >= 1, got {successes}/{trials}")
    ci = binomtest(successes, trials).proportion_ci(confidence_level=level, method="exact")
    return float(ci.low), float(ci.high)


def detects(a: ArrayLike, b: ArrayLike, alpha: float) -> bool:
    """Whether the two-sided rank-sum test of ``a`` against ``b`` rejects at ``alpha``
    (non-finite values dropped; a group with no value left detects nothing)."""
    x = np.asarray(a, dtype=float)
    y = np.asarray(b, dtype=float)
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    if x.size == 0 or y.size == 0:
        return False
    return rank_sum(x, y).p_value < alpha


def power_curve(
    k_a: ArrayLike,
    k_b: ArrayLike,
    ns: Sequence[int],
    alpha: float = 0.05,
    level: float = POWER_CI_LEVEL,
) -> list[PowerPoint]:
    """The power of the rank-sum test at each ``n`` of ``ns`` from simulated estimates.

    ``k_a``, ``k_b``: shape (experiments, n_max), N/m (any unit: the test is on ranks),
    one row per independent experiment; ``n`` <= n_max estimates of each row are used.
    Raises ValueError for shapes that differ or an ``n`` out of range.
    """
    a = np.atleast_2d(np.asarray(k_a, dtype=float))
    b = np.atleast_2d(np.asarray(k_b, dtype=float))
    if a.shape != b.shape:
        raise ValueError(f"the two groups' shapes differ: {a.shape} vs {b.shape}")
    if not 0 < alpha < 1:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    experiments, n_max = a.shape
    out = []
    for n in ns:
        if not 1 <= n <= n_max:
            raise ValueError(f"n = {n} is outside 1..{n_max}")
        hits = sum(detects(a[s, :n], b[s, :n], alpha) for s in range(experiments))
        low, high = binomial_interval(hits, experiments, level)
        out.append(PowerPoint(int(n), experiments, hits, hits / experiments, low, high))
    return out


def smallest_n(
    points: Sequence[PowerPoint], target: float, conservative: bool = False
) -> int | None:
    """The smallest ``n`` whose power reaches ``target`` (``conservative``: whose interval's
    lower end does), or None when none does. ``points`` in increasing ``n``."""
    for p in points:
        if (p.low if conservative else p.power) >= target:
            return p.n
    return None
