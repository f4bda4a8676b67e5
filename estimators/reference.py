"""The reference stiffness from the novice's own sensors."""

from __future__ import annotations

import numpy as np

from dsest.estimators.lsq import slope
from dsest.estimators.regressions import regression_terms

__all__ = ["reference"]


def reference(f2: np.ndarray, x2: np.ndarray) -> float:
    """Reference stiffness in N/m: ``-sum f2 e / sum e^2`` with ``e = x2 - x2[0]``.

    ``f2``: force the novice exerts on its robot (N), shape (n,); ``x2``: novice
    position at the same instants (m), shape (n,). A spring pushes back, so the
    slope of f2 against e is negative and the reference is its negation.
    """
    x2 = np.asarray(x2, dtype=np.float64)
    return slope(*regression_terms("reference", f2=f2, x2=x2, x2_0=float(x2[0])))
