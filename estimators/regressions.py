"""The regressions of the estimators (docs/estimators.md): scalar least squares ``Y = k Phi``.

naive: ``Y = f1``, ``Phi = d = x2_hat - x2_hat_0``; OLS: ``Y = f1 (x1_tilde - x2_hat)``,
``Phi = (x1 - x2_hat) d``; NWLS: the OLS terms with weights
``w = 1 / (sqrt(geom^2 + local^2) + eps)``; the reference (novice's own sensors):
``Y = -f2``, ``Phi = x2 - x2_0``. The batch estimators, the blocked per-trial sums
and the recursive trackers all build their terms here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dsest.estimators.defaults import DEFAULT_EPS_M
from dsest.estimators.methods import FITS, check_fits
from dsest.estimators.trial import Signal

__all__ = [
    "DEFAULT_EPS_M",
    "FITS",
    "Regressors",
    "TrackTerms",
    "regression_set",
    "regression_terms",
    "regressors",
    "weights",
]

#: One tracked fit's terms over a chunk of samples, ``(Y, Phi, w, extra)`` (shape (n,)
#: each): ``w`` None for unit weights, ``extra`` the regressors fitted with ``Phi`` (the
#: offsets, a model's other parameters), None for the paper's one-parameter fit.
TrackTerms = tuple[Signal, Signal, Signal | None, list[Signal] | None]


def weights(
    geom: np.ndarray, local: np.ndarray, eps: float = DEFAULT_EPS_M, overwrite: bool = False
) -> np.ndarray:
    """NWLS weights in 1/m from the deflections ``geom`` and ``local`` (m, shape (n,)).

    ``1 / (sqrt(geom^2 + local^2) + eps)``, ``eps`` in m, > 0. With ``overwrite`` the
    result is computed in the buffers of ``geom`` and ``local`` (no allocation; both
    are destroyed).
    """
    if not eps > 0:
        raise ValueError(f"eps must be > 0 (metres), got {eps!r}")
    # sqrt of the sum of squares rather than np.hypot: 3x faster, and metres cannot overflow;
    # in place on one temporary (this runs on every trial and every tracked chunk).
    w = np.multiply(geom, geom, out=geom if overwrite else None)
    w += np.multiply(local, local, out=local if overwrite else None)
    np.sqrt(w, out=w)
    w += eps
    out: np.ndarray = np.reciprocal(w, out=w)
    return out


@dataclass(frozen=True)
class Regressors:
    """The delay-compensated regression of one trial; every field has shape (n,).

    ``d = x2_hat - x2_hat[0]`` (m), ``geom = x1_tilde - x2_hat`` and
    ``local = x1 - x2_hat`` (m, the paper's x_geom and x_local), ``y = f1 geom``
    (N·m) and ``phi = local d`` (m²), so that ``y = k phi``.
    """

    d: np.ndarray
    geom: np.ndarray
    local: np.ndarray
    y: np.ndarray
    phi: np.ndarray


def regressors(
    f1: np.ndarray,
    x1: np.ndarray,
    x2_hat: np.ndarray,
    x1_tilde: np.ndarray,
    x2_hat_0: float | None = None,
) -> Regressors:
    """Build :class:`Regressors` from a trial's signals.

    Inputs are 1-D arrays of shape (n,): ``f1`` in N, positions in m (``x1`` expert,
    ``x2_hat`` received novice, ``x1_tilde`` the round-trip-delayed expert position).
    ``x2_hat_0`` (m) is the trial's first received position, ``x2_hat[0]`` by
    default; a trial streamed in chunks passes its first sample's.
    """
    x2_hat = np.asarray(x2_hat, dtype=np.float64)
    d = x2_hat - (x2_hat[0] if x2_hat_0 is None else x2_hat_0)
    geom = np.asarray(x1_tilde, dtype=np.float64) - x2_hat
    local = np.asarray(x1, dtype=np.float64) - x2_hat
    return Regressors(
        d=d, geom=geom, local=local, y=np.asarray(f1, dtype=np.float64) * geom, phi=local * d
    )


def regression_terms(
    method: str,
    *,
    f1: np.ndarray | None = None,
    x1: np.ndarray | None = None,
    x2_hat: np.ndarray | None = None,
    x1_tilde: np.ndarray | None = None,
    x2_hat_0: float | None = None,
    f2: np.ndarray | None = None,
    x2: np.ndarray | None = None,
    x2_0: float | None = None,
    eps_m: float = DEFAULT_EPS_M,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """``(Y, Phi, w)`` of one regression for samples of one trial (shape (n,)).

    ``x2_hat_0`` (``x2_0`` for the reference) is the trial's first received novice
    position (m): passed explicitly so that a trial streamed in chunks uses its
    first sample, not the chunk's. ``method`` is ``naive``, ``ols``, ``nwls`` or
    ``reference`` (``Y = -f2``, ``Phi = x2 - x2_0``: the novice's own sensors).
    ``w`` is None for unit weights.
    """
    if method == "reference":
        if f2 is None or x2 is None:
            raise ValueError("the reference needs f2 and x2")
        x2 = np.asarray(x2, dtype=np.float64)
        return -np.asarray(f2, dtype=np.float64), x2 - (x2[0] if x2_0 is None else x2_0), None
    check_fits((method,), "method")
    if f1 is None or x2_hat is None:
        raise ValueError(f"{method} needs f1 and x2_hat")
    x2_hat = np.asarray(x2_hat, dtype=np.float64)
    return regression_set(
        (method,),
        f1=f1,
        x1=x1,
        x2_hat=x2_hat,
        x1_tilde=x1_tilde,
        x2_hat_0=float(x2_hat[0]) if x2_hat_0 is None else x2_hat_0,
        eps_m=eps_m,
    )[method]


def regression_set(
    methods: tuple[str, ...] | list[str],
    *,
    f1: np.ndarray,
    x1: np.ndarray | None,
    x2_hat: np.ndarray,
    x1_tilde: np.ndarray | None,
    x2_hat_0: float,
    eps_m: float = DEFAULT_EPS_M,
) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray | None]]:
    """``{method: (Y, Phi, w)}`` for several expert-side methods, sharing their common terms.

    Equal to :func:`regression_terms` per method; OLS and NWLS share ``Y`` and ``Phi``.
    """
    out: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray | None]] = {}
    if "ols" in methods or "nwls" in methods:
        if x1 is None or x1_tilde is None:
            raise ValueError("ols and nwls need x1 and x1_tilde")
        r = regressors(f1, x1, x2_hat, x1_tilde, x2_hat_0=x2_hat_0)
        d = r.d
        if "ols" in methods:
            out["ols"] = (r.y, r.phi, None)
        if "nwls" in methods:
            # geom and local are not needed afterwards: the weights may take their memory
            out["nwls"] = (r.y, r.phi, weights(r.geom, r.local, eps_m, overwrite=True))
    else:
        d = np.subtract(np.asarray(x2_hat, dtype=np.float64), x2_hat_0)
    if "naive" in methods:
        out["naive"] = (np.asarray(f1, dtype=np.float64), d, None)
    unknown = [m for m in methods if m not in ("naive", "ols", "nwls")]
    if unknown:
        raise ValueError(f"unknown method {unknown[0]!r}; expected naive, ols or nwls")
    return {m: out[m] for m in methods}
