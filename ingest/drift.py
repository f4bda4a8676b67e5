"""Clock drift between the expert's and the novice's loggers (docs/clock-drift.md).

Pure numerics (numpy): timestamps and samples in, a drift estimate or corrected
timestamps out.

The model. Every novice-side clock (each ``role = "novice"`` source, and the
packet stamps whose ``clock`` is such a source) runs at a rate ``1 + ρ`` of the
expert's, ``ρ`` in parts per million (ppm)::

    t_n = (1 + ρ) · t_e + c

The clock offset of the mapping or manifest puts the novice clock on the
expert clock at one instant, the trial's reference time ``t0`` (expert clock:
the start of the trial window when given, else the expert's first ``x1``
sample); the drift is what accumulates from there. With the offset added, a
novice timestamp ``t`` therefore corresponds to the expert time
:func:`to_expert_clock`: ``t0 + (t - t0) / (1 + ρ)``. Expert sources are the
reference; several novice sources are taken to share the novice's clock (one
robot, one clock) and get the same correction.

The estimate (``auto``), per trial:

- with packet stamps of the novice's clock (``x2_hat_sent``):
  :func:`drift_from_stamps`. A packet sent at expert time ``s`` arrives at
  ``t = s + d`` and carries the stamp ``t0 + (1 + ρ)(s - t0)``; so
  ``stamp - t = ρ (t - t0) - d (1 + ρ) + ...``: a line in the receive time whose
  slope is ρ, the delay (jitter, the age of a held packet, loss) being the
  stationary scatter around it. A robust (Huber) line fit keeps late packets
  and loss bursts from tilting it.
- without: :func:`drift_from_lags`. The received ``x2_hat`` (expert clock) and
  the novice's own ``x2`` (novice clock) are cut into windows; the lag of the
  cross-correlation in each is ``δ (1 + ρ) - ρ (t - t0)``, a line in the window
  time whose slope is ``-ρ``, fitted robustly too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dsest.errors import ConfigError, InputError
from dsest.ingest.align import correlation_lag

__all__ = [
    "DEFAULT_WINDOW_S",
    "HUBER_T",
    "MAX_DRIFT_PPM",
    "MIN_WINDOWS",
    "MODES",
    "PPM",
    "WARN_DRIFT_PPM",
    "DriftEstimate",
    "DriftSetting",
    "LineFit",
    "drift_from_lags",
    "drift_from_stamps",
    "parse_drift",
    "refine_lag",
    "robust_line",
    "to_expert_clock",
    "window_lags",
]

#: ``--drift`` settings besides a number of ppm.
MODES: tuple[str, ...] = ("none", "auto")
#: Largest drift accepted, given or estimated (ppm): 1 %; beyond that the clocks are not
#: drifting but misconfigured (a wrong unit or rate).
MAX_DRIFT_PPM = 10_000.0
#: An estimated drift beyond this (ppm) is warned about: quartz clocks keep within
#: ±20-50 ppm, so more points at a logger whose clock is off (or a bad estimate).
WARN_DRIFT_PPM = 100.0
#: Window length of the cross-correlation estimate (s) and the fewest windows fitted.
DEFAULT_WINDOW_S = 5.0
MIN_WINDOWS = 3
#: Huber's tuning constant (95 % efficiency at the normal distribution), as statsmodels'.
HUBER_T = 1.345
PPM = 1e-6


@dataclass(frozen=True)
class DriftSetting:
    """A parsed drift setting: ``mode`` ``none``, ``auto`` or ``given`` (with ``ppm``)."""

    mode: str
    ppm: float | None = None

    @property
    def active(self) -> bool:
        """Whether the drift is corrected (and reported) at all."""
        return self.mode != "none"


def parse_drift(value: str | float | None) -> DriftSetting:
    """``none`` (or None), ``auto``, or a drift in ppm (a number, or text such as ``"200"``,
    ``"-35.5"`` or ``"200ppm"``). Raises :class:`ConfigError` (``key="drift"``)."""
    if value is None:
        return DriftSetting("none")
    if isinstance(value, str):
        text = value.strip().lower()
        if text in MODES:
            return DriftSetting(text)
        number = text.removesuffix("ppm").strip()
        try:
            ppm = float(number)
        except ValueError:
            raise ConfigError(
                f"must be none, auto or a clock drift in ppm (e.g. 35 or -12.5), got {value!r}",
                key="drift",
            ) from None
    elif isinstance(value, bool):
        raise ConfigError(f"must be none, auto or a number of ppm, got {value!r}", key="drift")
    else:
        ppm = float(value)
    if not (np.isfinite(ppm) and abs(ppm) <= MAX_DRIFT_PPM):
        raise ConfigError(
            f"must be a finite drift of at most ±{MAX_DRIFT_PPM:g} ppm, got {ppm:g}", key="drift"
        )
    return DriftSetting("given", ppm)


def to_expert_clock(t: np.ndarray, drift_ppm: float, t0: float) -> np.ndarray:
    """Novice timestamps ``t`` (s, offset already added: equal to the expert clock at ``t0``)
    on the expert clock: ``t0 + (t - t0) / (1 + ρ)``, shape of ``t``. ``drift_ppm`` 0 returns
    ``t`` itself."""
    if drift_ppm == 0:
        return t
    rho = drift_ppm * PPM
    expert: np.ndarray = t0 + (t - t0) / (1.0 + rho)
    return expert


@dataclass(frozen=True)
class LineFit:
    """``y ≈ intercept + slope · x``; ``scale`` is the robust residual scale (unit of y),
    ``n`` the number of points."""

    slope: float
    intercept: float
    scale: float
    n: int


def _weighted_line(x: np.ndarray, y: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    sw = w.sum()
    xm = float((w * x).sum() / sw)
    ym = float((w * y).sum() / sw)
    dx = x - xm
    sxx = float((w * dx * dx).sum())
    if not sxx > 0:
        raise ValueError("x does not vary")
    slope = float((w * dx * (y - ym)).sum()) / sxx
    return slope, ym - slope * xm


def robust_line(
    x: np.ndarray, y: np.ndarray, *, max_iterations: int = 50, tol: float = 1e-10
) -> LineFit:
    """Huber M-estimate of a straight line through ``(x, y)`` (shapes (n,), n >= 3).

    Iteratively reweighted least squares from the ordinary fit: weights
    ``min(1, c s / |r|)`` with ``c`` = :data:`HUBER_T` and the scale ``s`` the
    median absolute residual / 0.6745, re-estimated every step (as statsmodels'
    ``RLM`` with ``HuberT`` does). Stops when the slope changes by less than ``tol``
    relative to the residual scale over the x range.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 1 or x.size < 3:
        raise ValueError("x and y must be 1-d of the same length, at least 3")
    w = np.ones_like(x)
    slope, intercept = _weighted_line(x, y, w)
    scale = 0.0
    span = float(np.ptp(x))
    for _ in range(max_iterations):
        r = y - (intercept + slope * x)
        scale = float(np.median(np.abs(r))) / 0.6745
        if not scale > 0:  # (more than half) exact: nothing to down-weigh
            break
        a = np.abs(r)
        w = np.where(a <= HUBER_T * scale, 1.0, HUBER_T * scale / np.maximum(a, 1e-300))
        new_slope, intercept = _weighted_line(x, y, w)
        done = abs(new_slope - slope) * span <= tol * scale
        slope = new_slope
        if done:
            break
    return LineFit(slope, intercept, scale, int(x.size))


@dataclass(frozen=True)
class DriftEstimate:
    """An estimated drift: ``ppm``, the ``method`` (``packet stamps`` or
    ``cross-correlation``), the number of points fitted and their robust scatter (s)."""

    ppm: float
    method: str
    n: int
    scatter_s: float


def _checked(ppm: float, method: str, column: str) -> float:
    if not (np.isfinite(ppm) and abs(ppm) <= MAX_DRIFT_PPM):
        raise InputError(
            f"the clock drift estimated from the {method} is {ppm:.4g} ppm, "
            f"beyond ±{MAX_DRIFT_PPM:g} ppm: check the clocks' units and "
            "offsets, or give the drift",
            column=column,
        )
    return ppm


def drift_from_stamps(t_recv: np.ndarray, sent: np.ndarray, t0: float) -> DriftEstimate:
    """The drift of the clock of packet stamps ``sent`` (s, that clock with its offset
    added, shape (n,)) from the expert receive times ``t_recv`` (s, expert clock, shape
    (n,)): the robust slope of ``sent - t_recv`` against ``t_recv - t0`` (module doc).

    Raises :class:`InputError` (``column="x2_hat_sent"``) for fewer than 3 rows or an
    estimate beyond :data:`MAX_DRIFT_PPM`.
    """
    t_recv = np.asarray(t_recv, dtype=np.float64)
    if t_recv.size < 3:
        raise InputError(
            "needs at least 3 stamped rows to estimate the clock drift", column="x2_hat_sent"
        )
    fit = robust_line(t_recv - t0, np.asarray(sent, dtype=np.float64) - t_recv)
    ppm = _checked(fit.slope / PPM, "packet stamps", "x2_hat_sent")
    return DriftEstimate(ppm, "packet stamps", fit.n, fit.scale)


def refine_lag(
    received: np.ndarray, own: np.ndarray, dt: float, part: slice, lag_s: float, iterations: int = 8
) -> tuple[float, float]:
    """Least-squares refinement of the lag ``lag_s`` (s) of the window ``part`` of
    ``received`` behind ``own`` (one uniform grid of step ``dt`` s, shapes (n,)):
    Gauss-Newton on ``received(t) ≈ c + own(t - L)`` (``own`` interpolated linearly, so
    the samples outside the window serve the shift). Returns (L in s, the time L holds
    for in s from the grid start).

    Where the lag changes within the window (drift), the fitted L is a weighted average
    of the local lags: to first order, with ``d`` the slope of ``own`` and ``d̄`` its
    window mean, ``L = Σ (d - d̄) d L(t) / Σ (d - d̄)²`` (the regression of
    ``d L(t)`` on ``[1, d]``). For a lag linear in t the fit is therefore the lag at
    ``Σ (d - d̄) d t / Σ (d - d̄)²``, the time returned (with a 12 s motion in 5 s
    windows, up to seconds away from the window's midpoint).
    """
    t = np.arange(received.size) * dt
    slope = np.gradient(own, dt)
    window = t[part]
    target = received[part]
    lag = float(lag_s)
    c = 0.0
    for _ in range(iterations):
        at = window - lag
        inside = (at >= 0) & (at <= t[-1])
        shifted = np.interp(at[inside], t, own)
        d = np.interp(at[inside], t, slope)
        r = target[inside] - c - shifted
        design = np.column_stack([np.ones_like(d), -d])
        (dc, dlag), *_ = np.linalg.lstsq(design, r, rcond=None)
        c += float(dc)
        lag += float(dlag)
        if abs(dlag) < 1e-9 * dt:
            break
    d = np.interp(window - lag, t, slope)
    centred = d - d.mean()
    total = float((centred * centred).sum())
    centre = float((centred * d * window).sum()) / total if total > 0 else float(window.mean())
    return lag, centre


def window_lags(
    received: np.ndarray, own: np.ndarray, dt: float, window_s: float, max_lag_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """The lag (s) of ``received`` behind ``own`` (same uniform grid of step ``dt`` s,
    shape (n,)) in consecutive windows of ``window_s``: found by cross-correlation
    (:func:`dsest.ingest.align.correlation_lag`) and refined by least squares
    (:func:`refine_lag`). Returns (the time each lag holds for, in s from the grid start;
    the lags in s), shapes (w,). A window too short for the lag search (less than 4
    ``max_lag_s``) is an :class:`InputError`.
    """
    per = int(round(window_s / dt))
    if per * dt < 4 * max_lag_s:
        raise InputError(
            f"windows of {window_s:g} s are too short for lags up to "
            f"{max_lag_s:g} s (at least 4 times longer are needed); lower "
            "the largest delay searched",
            column="x2_hat",
        )
    count = received.size // per
    lo = (received.size - count * per) // 2  # centre the windows in the span

    centres = np.empty(count)
    lags = np.empty(count)
    for i in range(count):
        part = slice(lo + i * per, lo + (i + 1) * per)
        try:
            coarse = correlation_lag(received[part], own[part], dt, max_lag_s)
        except InputError as exc:
            raise InputError(
                f"cannot estimate the clock drift: in the window from "
                f"{(lo + i * per) * dt:.3f} s to {(lo + (i + 1) * per) * dt:.3f} s "
                f"(expert clock, from the first sample of x2_hat): "
                f"{exc.problem}",
                column="x2_hat",
            ) from exc
        lags[i], centres[i] = refine_lag(received, own, dt, part, coarse)
    return centres, lags


def drift_from_lags(
    t_recv: np.ndarray,
    received: np.ndarray,
    t_own: np.ndarray,
    own: np.ndarray,
    t0: float,
    *,
    max_lag_s: float,
    window_s: float = DEFAULT_WINDOW_S,
) -> DriftEstimate:
    """The drift of the novice's clock from its own samples ``own`` at ``t_own`` (s, novice
    clock with its offset added) and the received ones ``received`` at ``t_recv`` (s, expert
    clock): both sampled on one uniform grid over their common span (the median interval
    of ``t_recv``), the lag in every window of ``window_s``, minus the robust slope of lag
    against window time (module doc). Shapes (n,) and (m,).

    Raises :class:`InputError` (``column="x2_hat"``) when the span holds fewer than
    :data:`MIN_WINDOWS` windows, when a window's lag cannot be found, or for an
    estimate beyond :data:`MAX_DRIFT_PPM`.
    """
    start = max(float(t_recv[0]), float(t_own[0]))
    end = min(float(t_recv[-1]), float(t_own[-1]))
    dt = float(np.median(np.diff(t_recv)))
    if not (dt > 0 and end - start >= MIN_WINDOWS * window_s):
        raise InputError(
            f"cannot estimate the clock drift by cross-correlation: x2 and "
            f"x2_hat overlap for {max(end - start, 0.0):.3g} s, fewer than "
            f"{MIN_WINDOWS} windows of {window_s:g} s; give the drift instead",
            column="x2_hat",
        )
    grid = start + np.arange(int(np.floor((end - start) / dt)) + 1) * dt
    a = np.interp(grid, t_recv, received)
    b = np.interp(grid, t_own, own)
    centres, lags = window_lags(a, b, dt, window_s, max_lag_s)
    fit = robust_line(centres + (start - t0), lags)
    ppm = _checked(-fit.slope / PPM, "cross-correlation of x2 and x2_hat", "x2_hat")
    return DriftEstimate(ppm, "cross-correlation", fit.n, fit.scale)
