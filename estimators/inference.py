"""Least squares from Gram matrices: coefficients, a cluster-robust standard error, R².

Every fit of :mod:`dsest.estimators.sums` is summarised by the weighted Gram matrix
``A_c = sum_{i in c} w_i z_i z_i^T`` of its columns ``z = (x, y)`` over each cluster
``c`` of consecutive samples. With ``A = sum_c A_c``, the weighted least-squares
coefficients solve ``A_xx beta = A_xy``, and the score of cluster ``c`` at the solution
is ``s_c = A_c,xy - A_c,xx beta`` (the cluster's sum of ``w x (y - x^T beta)``).

The variance is a batch-means estimate with one batch per half-swing of the movement
(:func:`dsest.estimators.diagnostics.movement_cycles`). The samples of a trial are
strongly autocorrelated (1 kHz, a few movement cycles) and their residuals are
dominated by a model misfit (damping, friction) that repeats every cycle. Each
batch's influence on k̂, ``u_c = (A_xx^-1 s_c)_0``, is therefore the same deterministic
misfit term for every upward (or every downward) half-swing plus that batch's share
of the sensor noise. Removing the mean of the upward and of the downward half-swings
leaves the noise, whose variance per sample the whole batches estimate:

    Var(k̂) = (n / b) * sum_c (u_c - mean_parity(c))^2 / (B - 2),

with ``n`` samples in the trial, ``B`` whole half-swings of mean length ``b`` samples
(the partial pieces at either end count in ``n`` but not in the estimate), and the
interval ``k̂ ± t_{B-2} se``. This is the non-overlapping batch-means estimator of
simulation output analysis, with batches aligned to the motion. Everything is
computed from (G, q, q) arrays.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dsest.errors import DegenerateFitError

__all__ = [
    "GramFit",
    "MAX_CONDITION",
    "batch_means_se",
    "fit_gram",
    "influences",
    "interval",
    "normal_inverse",
    "t_quantile",
]

#: Largest condition number of the (column-scaled) normal matrix of a fit with offsets:
#: beyond it the offsets cannot be told apart from k (the regressors are collinear).
MAX_CONDITION = 1e10


@dataclass(frozen=True)
class GramFit:
    """A fit from Gram matrices: ``coef`` (p,), in the units of y per column of x;
    ``se`` the cluster-robust standard error of ``coef[0]`` (None with fewer than 2
    clusters) and ``df`` its degrees of freedom (G - 1); ``r2`` the weighted,
    centred coefficient of determination (None without a unit column)."""

    coef: np.ndarray
    se: float | None
    df: int
    r2: float | None


def fit_gram(
    grams: np.ndarray,
    x: Sequence[int],
    y: int,
    one: int | None = None,
    coef: np.ndarray | None = None,
    lengths: np.ndarray | None = None,
) -> GramFit:
    """Fit column ``y`` on the columns ``x`` of per-batch Gram matrices (B, q, q).

    ``one`` is the index of the unit column (for the centred R²), ``coef`` the
    coefficients if already known (the paper's one-parameter estimate, computed
    bit for bit elsewhere), ``lengths`` the samples in each batch (for the standard
    error; the first and last batch are the partial pieces, the others alternate
    between upward and downward half-swings). Raises :class:`DegenerateFitError`
    when the normal matrix is singular, ill-conditioned or not finite.
    """
    grams = np.asarray(grams, dtype=np.float64)
    total = grams.sum(axis=0)
    xi = list(x)
    axx = total[np.ix_(xi, xi)]
    axy = total[xi, y]
    if not (math.isfinite(float(axx.sum())) and math.isfinite(float(axy.sum()))):
        raise DegenerateFitError(
            "the regression sums overflowed (values too large for "
            "float64: check the units of the positions and forces)"
        )
    inv = normal_inverse(axx)
    if coef is None:
        coef = inv @ axy
    coef = np.asarray(coef, dtype=np.float64)
    if not math.isfinite(float(coef.sum())):
        raise DegenerateFitError("the estimate is not finite")
    se, df = None, 0
    if lengths is not None and grams.shape[0] >= 5:
        scores = grams[:, xi, y] - grams[:, xi][:, :, xi] @ coef  # (B, p)
        se, df = batch_means_se(scores @ inv[0], np.asarray(lengths))
    r2 = None
    if one is not None:
        syy = total[y, y]
        sw = total[one, one]
        sst = syy - total[one, y] ** 2 / sw if sw > 0 else math.nan
        ssr = syy - 2 * float(coef @ axy) + float(coef @ axx @ coef)
        if math.isfinite(sst) and sst > 0 and math.isfinite(ssr):
            r2 = 1.0 - max(ssr, 0.0) / sst
    return GramFit(coef=coef, se=se, df=df, r2=r2)


def normal_inverse(axx: np.ndarray) -> np.ndarray:
    """The inverse of a normal matrix ``axx`` (p, p), computed on its column-scaled form.

    Raises :class:`DegenerateFitError` when a regressor is zero throughout, or the
    scaled matrix's condition number exceeds :data:`MAX_CONDITION` (collinear regressors).
    """
    diag = np.diag(axx)
    if not bool((diag > 0).all()):
        raise DegenerateFitError("a regressor is zero throughout (no excitation)")
    scale = np.sqrt(diag)
    normed = axx / np.outer(scale, scale)
    if axx.shape[0] > 1:
        eig = np.linalg.eigvalsh(normed)  # ascending; the condition number of a Gram matrix
        if not eig[0] > eig[-1] / MAX_CONDITION:
            raise DegenerateFitError(
                "the regressors are collinear: the motion does not "
                "separate the stiffness from the offsets"
            )
    inverse: np.ndarray = np.linalg.inv(normed) / np.outer(scale, scale)
    return inverse


def influences(grams: np.ndarray, x: Sequence[int], y: int, coef: np.ndarray) -> np.ndarray:
    """Each batch's influence on every coefficient, ``A_xx^-1 s_c``: shape (B, p).

    ``grams`` (B, q, q) and the columns ``x``, ``y`` as in :func:`fit_gram`; ``coef``
    (p,) the fitted coefficients. Feeds :func:`batch_means_se` for any coefficient, or
    for a smooth function of them by the delta method.
    """
    grams = np.asarray(grams, dtype=np.float64)
    xi = list(x)
    inv = normal_inverse(grams.sum(axis=0)[np.ix_(xi, xi)])
    scores = grams[:, xi, y] - grams[:, xi][:, :, xi] @ np.asarray(coef, dtype=np.float64)
    return np.asarray(scores @ inv.T)


def batch_means_se(u: np.ndarray, lengths: np.ndarray) -> tuple[float | None, int]:
    """Standard error and degrees of freedom from the batches' influences ``u`` (B,).

    ``lengths`` (B,) are the batches' sample counts; batches 1..B-2 are whole
    half-swings, alternately up and down, and their mean is removed per direction
    (see the module docstring). Needs at least 3 whole half-swings (df >= 1).
    """
    whole = u[1:-1]
    df = whole.size - 2
    if df < 1:
        return None, 0
    dev = whole.copy()
    dev[0::2] -= whole[0::2].mean()
    dev[1::2] -= whole[1::2].mean()
    per_batch = float(dev @ dev) / df
    var = float(lengths.sum()) / float(lengths[1:-1].mean()) * per_batch
    if not (math.isfinite(var) and var >= 0):
        return None, 0
    return math.sqrt(var), df


def interval(k: float, se: float | None, df: int, level: float) -> tuple[float, float] | None:
    """The two-sided ``level`` interval ``k ± t_{df} se`` (None without an se)."""
    if se is None or df < 1:
        return None
    h = t_quantile(0.5 + level / 2, df) * se
    return k - h, k + h


@functools.lru_cache(maxsize=256)
def t_quantile(p: float, df: int) -> float:
    """The ``p`` quantile (0.5 < p < 1) of Student's t with an integer ``df`` >= 1.

    Bisection on the elementary closed form of the t distribution for integer degrees
    of freedom (Abramowitz & Stegun 26.7.3-4), to 1e-12; no scipy import.

    Ours, not ``scipy.special.stdtrit``, for two measured reasons (#23): stdtrit agrees
    to 5e-13 (relative; df 1..1000, levels 0.5..0.999) but not to the bit, and on the
    paper protocol 6 of 480 interval ends then move by one ulp (the results files would
    change); and importing scipy.special takes 0.12 s, which ``dsest estimate`` (no
    scipy otherwise; 0.4 s for 16 one-minute trials) would pay. A call takes 0.1-0.4 ms
    (df 17-120), once per (p, df): the cache.
    """
    if not (0.5 < p < 1) or df < 1:
        raise ValueError(f"need 0.5 < p < 1 and df >= 1, got p={p!r}, df={df!r}")
    target = 2 * p - 1  # P(|T| <= t)
    lo, hi = 0.0, math.pi / 2
    for _ in range(200):
        mid = (lo + hi) / 2
        if _abs_cdf_theta(mid, df) < target:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-15:
            break
    theta = (lo + hi) / 2
    return math.sqrt(df) * math.tan(theta)


def _abs_cdf_theta(theta: float, df: int) -> float:
    """``P(|T| <= sqrt(df) tan(theta))`` for Student's t with integer ``df``."""
    s, c = math.sin(theta), math.cos(theta)
    c2 = c * c
    if df % 2 == 1:
        total, term = 0.0, c
        for j in range(1, (df - 1) // 2 + 1):
            total += term
            term *= c2 * (2 * j) / (2 * j + 1)
        return 2 / math.pi * (theta + s * total) if df > 1 else 2 * theta / math.pi
    total, term = 0.0, 1.0
    for j in range(1, df // 2 + 1):
        total += term
        term *= c2 * (2 * j - 1) / (2 * j)
    return s * total
