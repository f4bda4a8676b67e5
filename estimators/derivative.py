"""Velocities of the measured positions, for the damping regressors (``--model kb``).

A Savitzky–Golay differentiator (:func:`scipy.signal.savgol_filter` with ``deriv=1``):
at every sample, the slope at its centre of the least-squares polynomial of degree
:data:`POLYORDER` fitted to the samples within ± half a window. The window is centred,
so the velocity has **no lag**: the velocity at sample i belongs to time t_i, aligned with
the position it is paired with in the regressions. Within half a window of either end of
the trial the polynomial fitted to the first (last) full window is differentiated at the
sample (``mode="interp"``): still no lag, a little more noise. The trials start at rest,
so the first samples' velocities are near zero anyway.

Accuracy for a sinusoid of angular frequency ω: the fitted slope of a degree-2
polynomial over a window of half-length T is the true slope times
``3 (sin u − u cos u) / u³ ≈ 1 − u²/10`` with ``u = ω T``; with the default 50 ms
window it is off by 0.01 % at 1 rad/s and 1 % at 2 Hz. Against white position noise of
standard deviation σ the velocity's noise is about ``σ √(12 / N³) / h`` (N samples of
step h in the window): 0.03 mm/s for the 10 µm encoder of the simulator at 1 kHz.
"""

from __future__ import annotations

import math

import numpy as np

from dsest.estimators.defaults import (  # re-exported
    DEFAULT_VELOCITY_WINDOW_S as DEFAULT_VELOCITY_WINDOW_S,
)

__all__ = [
    "DEFAULT_VELOCITY_WINDOW_S",
    "NonUniformSampling",
    "POLYORDER",
    "UNIFORM_TOLERANCE",
    "acceleration",
    "own_velocity",
    "sampling_step",
    "savgol_derivative",
    "velocity",
    "window_samples",
]

#: Degree of the local polynomial (2: exact for quadratics; the centred slope of a
#: degree-2 fit equals that of a degree-1 fit, the least noisy choice).
POLYORDER = 2

#: Largest relative deviation of a sampling step from the trial's median step for the
#: sampling to count as uniform (a Savitzky–Golay filter assumes a uniform grid).
UNIFORM_TOLERANCE = 1e-3


class NonUniformSampling(ValueError):
    """The samples are not on a uniform time grid (the differentiator needs one)."""


def window_samples(window_s: float, step_s: float) -> int:
    """The samples of a window of ``window_s`` seconds at step ``step_s`` (s).

    ``window_s / step_s`` rounded to a whole number, then up to an odd one (a centred
    window), and at least ``POLYORDER + 1`` (odd), so that the polynomial is determined.
    """
    if not (math.isfinite(window_s) and window_s > 0):
        raise ValueError(
            f"the velocity window must be a positive number of seconds, got {window_s!r}"
        )
    samples = int(round(window_s / step_s))
    return max(2 * (samples // 2) + 1, POLYORDER + 1 + (POLYORDER % 2 == 1))


def sampling_step(t: np.ndarray) -> float:
    """The uniform sampling step of ``t`` (s, shape (n,), n >= 2): its median step.

    Raises :class:`NonUniformSampling` when a step deviates from it by more than
    :data:`UNIFORM_TOLERANCE` of it.
    """
    t = np.asarray(t, dtype=np.float64)
    steps = np.diff(t)
    h = float(np.median(steps))
    if not h > 0:
        raise NonUniformSampling("the times are not increasing")
    worst = float(np.max(np.abs(steps - h))) / h
    if worst > UNIFORM_TOLERANCE:
        i = int(np.argmax(np.abs(steps - h)))
        raise NonUniformSampling(
            f"the samples are not uniformly spaced (step {steps[i]:.6g} s at t = {t[i]:.6g} s "
            f"against the median {h:.6g} s): the velocity needs a uniform grid (resample "
            f"the trial)"
        )
    return h


def _fitted_window(n: int, window_s: float, step_s: float) -> int:
    """The window in samples for ``n`` samples: :func:`window_samples`, or all of a
    shorter trial's (odd)."""
    w = window_samples(window_s, step_s)
    return w if w <= n else (n if n % 2 == 1 else n - 1)


def savgol_derivative(x: np.ndarray, window: int, step_s: float, deriv: int) -> np.ndarray:
    """The ``deriv``-th derivative (1: m/s, 2: m/s²; shape (n,)) of positions ``x`` (m,
    shape (n,)) every ``step_s`` s by the centred degree-:data:`POLYORDER` Savitzky–Golay
    filter of ``window`` samples (odd, > POLYORDER): the one filter of this module and of
    :mod:`dsest.estimators.velocity_stream`."""
    from scipy.signal import savgol_filter  # start-up time: ~1 s, only for models with velocity

    return np.asarray(savgol_filter(x, window, POLYORDER, deriv=deriv, delta=step_s, mode="interp"))


def velocity(
    x: np.ndarray, step_s: float, window_s: float = DEFAULT_VELOCITY_WINDOW_S
) -> np.ndarray:
    """The velocity (m/s, shape (n,)) of positions ``x`` (m, shape (n,)) sampled every ``step_s`` s.

    Centred Savitzky–Golay derivative (module docstring); a trial shorter than the window
    is differentiated with a window of all its samples (odd), or, below ``POLYORDER + 1``
    samples, by finite differences (``numpy.gradient``).
    """
    x = np.asarray(x, dtype=np.float64)
    n, w = x.size, _fitted_window(x.size, window_s, step_s)
    if w <= POLYORDER:
        return np.gradient(x, step_s) if n >= 2 else np.zeros(n)
    return savgol_derivative(x, w, step_s, 1)


def own_velocity(
    x: np.ndarray | None,
    logged: np.ndarray | None,
    step_s: float,
    window_s: float = DEFAULT_VELOCITY_WINDOW_S,
) -> np.ndarray | None:
    """A signal's velocity (m/s, shape (n,)): the ``logged`` one when the log has it (the
    device's own, which its force was computed from, lag and filter included), else
    :func:`velocity` of the positions ``x`` (m); None without positions."""
    if x is None:
        return None
    if logged is not None:
        return np.asarray(logged, dtype=np.float64)
    return velocity(x, step_s, window_s)


def acceleration(
    x: np.ndarray, step_s: float, window_s: float = DEFAULT_VELOCITY_WINDOW_S
) -> np.ndarray:
    """The acceleration (m/s², shape (n,)) of positions ``x`` (m, shape (n,)), every ``step_s`` s.

    The second derivative of the same centred degree-2 polynomials as :func:`velocity`
    (no lag; exact for quadratics). With the default 50 ms window it is within 0.005 % of
    a sinusoid's at 1 rad/s, 0.04 % at 3 rad/s and 0.7 % at 2 Hz. Below
    ``POLYORDER + 1`` samples it is 0 (too few samples for a curvature).
    """
    x = np.asarray(x, dtype=np.float64)
    n, w = x.size, _fitted_window(x.size, window_s, step_s)
    if w <= POLYORDER:
        return np.zeros(n)
    return savgol_derivative(x, w, step_s, 2)
