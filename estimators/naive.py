"""The naive least-squares estimator: expert force against received novice displacement."""

from __future__ import annotations

import numpy as np

from dsest.estimators.lsq import slope
from dsest.estimators.regressions import regression_terms

__all__ = ["naive"]


def naive(f1: np.ndarray, x2_hat: np.ndarray) -> float:
    """Naive stiffness estimate in N/m: ``argmin_k sum [f1 - k d]^2``, ``d = x2_hat - x2_hat[0]``.

    ``f1``: force at the expert interface (N), shape (n,).
    ``x2_hat``: novice position as received by the expert (m), shape (n,).
    It ignores the delay, so under delay it misaligns force and position.
    """
    x2_hat = np.asarray(x2_hat, dtype=np.float64)
    return slope(*regression_terms("naive", f1=f1, x2_hat=x2_hat, x2_hat_0=float(x2_hat[0])))
