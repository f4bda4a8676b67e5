"""Sensor models: what the robots' encoders and force sensors report of the true signals.

Each function writes into ``out`` when given (an array of the same shape; it may
not be the input) and returns it, so callers can use pre-allocated or pooled
memory; the noise is drawn from ``rng`` in one call per signal.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "force",
    "position",
]


def position(
    true_m: np.ndarray,
    rng: np.random.Generator,
    sd_m: float,
    resolution_m: float,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """An encoder reading of ``true_m`` (m, shape (n,)): white noise, then quantisation.

    ``sd_m`` is the standard deviation of the additive Gaussian noise (m; e.g.
    structural vibration and cable stretch seen by the encoder), and
    ``resolution_m`` the encoder's quantum (m): readings are whole multiples of
    it (rounded to nearest). Either may be 0 (off).
    """
    out = _with_noise(true_m, rng, sd_m, out)
    if resolution_m > 0:
        np.divide(out, resolution_m, out=out)
        np.rint(out, out=out)
        np.multiply(out, resolution_m, out=out)
    return out


def force(
    true_n: np.ndarray, rng: np.random.Generator, sd_n: float, out: np.ndarray | None = None
) -> np.ndarray:
    """A force-sensor reading of ``true_n`` (N, shape (n,)): white Gaussian noise of ``sd_n`` N."""
    return _with_noise(true_n, rng, sd_n, out)


def _with_noise(
    true: np.ndarray, rng: np.random.Generator, sd: float, out: np.ndarray | None
) -> np.ndarray:
    """``true`` plus white Gaussian noise of standard deviation ``sd`` (0: a copy), in ``out``."""
    true = np.asarray(true, dtype=np.float64)
    out = np.empty_like(true) if out is None else out
    if sd > 0:
        rng.standard_normal(out=out)
        out *= sd
        out += true
    else:
        out[...] = true
    return out
