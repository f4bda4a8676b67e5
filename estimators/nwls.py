"""The delay-compensated estimator with normalised weights (NWLS), the paper's method."""

from __future__ import annotations

import numpy as np

from dsest.estimators.lsq import slope
from dsest.estimators.regressions import DEFAULT_EPS_M, regression_terms, weights

__all__ = ["DEFAULT_EPS_M", "nwls", "nwls_weights", "weights"]


def nwls_weights(
    x1: np.ndarray, x2_hat: np.ndarray, x1_tilde: np.ndarray, eps: float = DEFAULT_EPS_M
) -> np.ndarray:
    """NWLS weights in 1/m: ``1 / (sqrt((x1_tilde - x2_hat)^2 + (x1 - x2_hat)^2) + eps)``.

    Positions in m, 1-D arrays of shape (n,); ``eps`` in m, > 0. Shape (n,).
    """
    x2_hat = np.asarray(x2_hat, dtype=np.float64)
    return weights(
        np.asarray(x1_tilde, dtype=np.float64) - x2_hat,
        np.asarray(x1, dtype=np.float64) - x2_hat,
        eps,
    )


def nwls(
    f1: np.ndarray,
    x1: np.ndarray,
    x2_hat: np.ndarray,
    x1_tilde: np.ndarray,
    eps: float = DEFAULT_EPS_M,
) -> float:
    """NWLS stiffness estimate in N/m: ``sum w Phi Y / sum w Phi^2``.

    ``Y`` and ``Phi`` as in :func:`dsest.estimators.ols.ols_regressors`; ``w`` from
    :func:`nwls_weights` with regularisation ``eps`` (m). Inputs 1-D, shape (n,).
    As ``eps`` grows the weights become uniform and the estimate tends to OLS.
    """
    x2_hat = np.asarray(x2_hat, dtype=np.float64)
    return slope(
        *regression_terms(
            "nwls",
            f1=f1,
            x1=x1,
            x2_hat=x2_hat,
            x1_tilde=x1_tilde,
            x2_hat_0=float(x2_hat[0]),
            eps_m=eps,
        )
    )
