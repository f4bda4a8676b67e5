"""Scalar (one-parameter) weighted least squares through the origin."""

from __future__ import annotations

import math

import numpy as np

from dsest.errors import DegenerateFitError

__all__ = ["BLAS_MAX", "dot", "ratio", "slope", "weighted_sums"]


def weighted_sums(
    y: np.ndarray, phi: np.ndarray, w: np.ndarray | None = None
) -> tuple[float, float]:
    """``(sum w phi y, sum w phi^2)``, the two sums of the fit ``y = k phi``.

    ``y``, ``phi`` and ``w`` are 1-D arrays of shape (n,); ``w`` defaults to ones.
    """
    y = np.asarray(y, dtype=np.float64)
    phi = np.asarray(phi, dtype=np.float64)
    wphi = phi if w is None else np.asarray(w, dtype=np.float64) * phi
    return dot(wphi, y), dot(wphi, phi)


#: Longest array summed with BLAS's dot; OpenBLAS's ddot stays single-threaded up to 10 000.
BLAS_MAX = 8192


def dot(a: np.ndarray, b: np.ndarray) -> float:
    """``sum a b`` of two 1-D arrays of one shape (n,), single-threaded at every length."""
    # Long arrays: einsum, the same single pass as np.dot but without BLAS threads, which
    # spin against the table reader's threads (bench/bench_estimate.py measures it).
    # Short ones (the blocked sums): np.dot, single-threaded there and faster.
    if len(a) <= BLAS_MAX:
        return float(np.dot(a, b))
    return float(np.einsum("i,i->", a, b))


def ratio(num: float, den: float) -> float:
    """The slope ``num / den`` from the sums of :func:`weighted_sums`.

    Raises :class:`DegenerateFitError` when the denominator is zero or not
    finite, or the result is not finite.
    """
    if not (math.isfinite(den) and math.isfinite(num)):
        raise DegenerateFitError(
            "the regression sums are not finite (an overflow: values "
            "too large for float64; check the units of the positions "
            "and forces)"
        )
    if den <= 0.0:
        raise DegenerateFitError(
            f"denominator {den!r}: the regressor has no excitation (no displacement)"
        )
    k = num / den
    if not math.isfinite(k):
        raise DegenerateFitError(f"estimate is not finite ({num!r} / {den!r})")
    return k


def slope(y: np.ndarray, phi: np.ndarray, w: np.ndarray | None = None) -> float:
    """``argmin_k sum w (y - k phi)^2 = sum w phi y / sum w phi^2``.

    ``y``, ``phi`` and ``w`` are 1-D arrays of shape (n,); ``w`` defaults to ones.
    The units of the result are those of ``y / phi``. Raises
    :class:`DegenerateFitError` when the denominator is zero or not finite, or the
    result is not finite.
    """
    return ratio(*weighted_sums(y, phi, w))
