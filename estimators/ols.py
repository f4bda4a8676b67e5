"""The delay-compensated estimator solved by ordinary least squares (paper Eq. OLS)."""

from __future__ import annotations

import numpy as np

from dsest.estimators.lsq import slope
from dsest.estimators.regressions import regressors

__all__ = ["ols", "ols_regressors"]


def ols_regressors(
    f1: np.ndarray, x1: np.ndarray, x2_hat: np.ndarray, x1_tilde: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The delay-compensated regression ``Y = k Phi``; returns ``(Y, Phi)``.

    ``Y = f1 (x1_tilde - x2_hat)`` in N·m and ``Phi = (x1 - x2_hat) d`` in m², with
    ``d = x2_hat - x2_hat[0]``; inputs as in
    :func:`dsest.estimators.regressions.regressors`.
    """
    r = regressors(f1, x1, x2_hat, x1_tilde)
    return r.y, r.phi


def ols(f1: np.ndarray, x1: np.ndarray, x2_hat: np.ndarray, x1_tilde: np.ndarray) -> float:
    """Delay-compensated OLS stiffness estimate in N/m: ``sum Phi Y / sum Phi^2``.

    ``f1`` in N, positions in m (``x1`` expert, ``x2_hat`` received novice,
    ``x1_tilde`` round-trip-delayed expert); 1-D, shape (n,).
    """
    return slope(*ols_regressors(f1, x1, x2_hat, x1_tilde))
