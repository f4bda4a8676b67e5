"""How well a stiffness track follows the truth: settling time, steady-state error, lag.

Pure functions on one track: ``t`` (s, increasing), ``k_hat`` (N/m, NaN where
there is no estimate yet) and the truth ``k_true`` (N/m) on the same samples,
all of shape (n,).

The truth is cut into *segments* where it is constant (to ``rel_tol``) and
*transitions* between them (a step is a transition of one sample; a ramp one of
many). Definitions:

* **settling time** after a transition: the time from the end of the
  transition (the step time, or the end of the ramp) until ``k_hat`` enters the
  band ``|k_hat - k| <= band |k|`` around the new value ``k`` and stays in it until
  the truth changes again (or the track ends); None when it never settles.
* **convergence time**: the same from the track's start to the first segment's value.
* **steady-state APE**: the mean of ``|k_hat - k_true| / |k_true| * 100`` over the
  samples at least ``steady_after_s`` after the start of their segment (after
  the start of the track, or the end of a transition); the signed mean is the
  steady-state bias.
* **lag**: the shift ``L >= 0`` that maximises the correlation between ``k_hat(t)``
  and ``k_true(t - L)`` (the delay the estimate lags the truth by; insensitive to
  a constant bias or gain error). None when the truth is constant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dsest.correlation import lagged_correlation

__all__ = [
    "Change",
    "DEFAULT_BAND",
    "REL_TOL",
    "Segment",
    "TrackMetrics",
    "changes",
    "convergence_time",
    "default_steady_after",
    "lag",
    "reference_metrics",
    "segments",
    "settling_index",
    "steady_mask",
    "steady_state_error",
    "track_metrics",
]

#: Relative change below which the truth counts as constant.
REL_TOL = 1e-6
#: Default half-width of the settling band, relative to the new value (10 %).
DEFAULT_BAND = 0.10


@dataclass(frozen=True)
class Segment:
    """Samples ``start..stop-1`` where the truth is constant at ``value`` (N/m)."""

    start: int
    stop: int
    value: float


def segments(k_true: np.ndarray, rel_tol: float = REL_TOL) -> list[Segment]:
    """The constant pieces of ``k_true`` (shape (n,)), in order; ramps fall between them.

    A sample belongs to a segment when it equals its neighbour to ``rel_tol``;
    a lone sample between two changes (the inside of a ramp) belongs to none.
    """
    k = np.asarray(k_true, dtype=np.float64)
    if k.size == 0:
        return []
    same = np.abs(np.diff(k)) <= rel_tol * np.maximum(np.abs(k[1:]), np.abs(k[:-1]))
    # Runs of equal values: a run ends where the next sample differs.
    ends = np.concatenate([np.flatnonzero(~same), [k.size - 1]])
    starts = np.concatenate([[0], ends[:-1] + 1])
    n = k.size
    out: list[Segment] = []
    for i, j in zip(starts.tolist(), ends.tolist(), strict=True):
        # A run of one sample inside a ramp is no segment, unless it starts or ends the track.
        if j > i or i == 0 or i == n - 1:
            out.append(Segment(i, j + 1, float(k[i])))
    return out


def settling_index(
    k_hat: np.ndarray, value: float, start: int, stop: int, band: float = DEFAULT_BAND
) -> int | None:
    """First index in ``start..stop-1`` from which ``k_hat`` stays within ``band`` of ``value``.

    NaN counts as outside the band. None when the last sample is outside.
    """
    seg = np.asarray(k_hat[start:stop], dtype=np.float64)
    if seg.size == 0:
        return None
    inside = np.abs(seg - value) <= band * abs(value)  # False for NaN
    if not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    return start if outside.size == 0 else start + int(outside[-1]) + 1


@dataclass(frozen=True)
class Change:
    """One transition of the truth: ``k_before`` -> ``k_after`` (N/m), complete at ``t_s``.

    ``settling_s`` is the settling time after it (None if it never settles).
    """

    t_s: float
    k_before: float
    k_after: float
    settling_s: float | None


def changes(
    t: np.ndarray,
    k_hat: np.ndarray,
    k_true: np.ndarray,
    band: float = DEFAULT_BAND,
    rel_tol: float = REL_TOL,
) -> list[Change]:
    """Every transition of ``k_true`` with the settling time of ``k_hat`` after it."""
    t = np.asarray(t, dtype=np.float64)
    segs = segments(k_true, rel_tol)
    out = []
    for prev, seg in zip(segs, segs[1:], strict=False):
        i = settling_index(k_hat, seg.value, seg.start, seg.stop, band)
        out.append(
            Change(
                t_s=float(t[seg.start]),
                k_before=prev.value,
                k_after=seg.value,
                settling_s=None if i is None else float(t[i] - t[seg.start]),
            )
        )
    return out


def convergence_time(
    t: np.ndarray,
    k_hat: np.ndarray,
    k_true: np.ndarray,
    band: float = DEFAULT_BAND,
    rel_tol: float = REL_TOL,
) -> float | None:
    """Time (s) from the track's start until ``k_hat`` stays within ``band`` of the first value.

    "Stays" means until the truth first changes (or the track ends); None if never.
    """
    segs = segments(k_true, rel_tol)
    if not segs:
        return None
    first = segs[0]
    i = settling_index(k_hat, first.value, first.start, first.stop, band)
    return None if i is None else float(t[i] - t[0])


def steady_mask(
    t: np.ndarray, k_true: np.ndarray, steady_after_s: float, rel_tol: float = REL_TOL
) -> np.ndarray:
    """Samples at least ``steady_after_s`` after the start of their constant segment."""
    t = np.asarray(t, dtype=np.float64)
    mask = np.zeros(t.size, dtype=bool)
    for seg in segments(k_true, rel_tol):
        begin = t[0] if seg.start == 0 else t[seg.start]
        mask[seg.start : seg.stop] = t[seg.start : seg.stop] >= begin + steady_after_s
    return mask


def steady_state_error(
    t: np.ndarray,
    k_hat: np.ndarray,
    k_true: np.ndarray,
    steady_after_s: float,
    rel_tol: float = REL_TOL,
) -> tuple[float | None, float | None]:
    """``(APE %, bias %)``: mean absolute and signed relative error over the steady samples.

    Samples without an estimate are left out; None when no sample is steady.
    """
    k_hat = np.asarray(k_hat, dtype=np.float64)
    k_true = np.asarray(k_true, dtype=np.float64)
    mask = steady_mask(t, k_true, steady_after_s, rel_tol) & np.isfinite(k_hat)
    mask &= k_true != 0
    if not mask.any():
        return None, None
    rel = (k_hat[mask] - k_true[mask]) / np.abs(k_true[mask]) * 100.0
    return float(np.mean(np.abs(rel))), float(np.mean(rel))


def lag(
    t: np.ndarray, k_hat: np.ndarray, k_true: np.ndarray, max_lag_s: float | None = None
) -> float | None:
    """The lag ``L >= 0`` (s) maximising ``corr(k_hat(t), k_true(t - L))`` on a uniform grid.

    ``t`` must be uniformly spaced (a track's output grid). Only the samples
    from the first estimate on are used. ``max_lag_s`` defaults to half the
    track. None when the truth (or the estimate) is constant over the overlap.
    """
    t = np.asarray(t, dtype=np.float64)
    x = np.asarray(k_hat, dtype=np.float64)
    y = np.asarray(k_true, dtype=np.float64)
    finite = np.flatnonzero(np.isfinite(x))
    if finite.size < 3:
        return None
    first = int(finite[0])
    if not np.isfinite(x[first:]).all():
        raise ValueError("k_hat must have no gaps after its first estimate")
    t, x, y = t[first:], x[first:], y[first:]
    n = t.size
    dt = (t[-1] - t[0]) / (n - 1)
    max_shift = n // 2 if max_lag_s is None else min(n - 2, int(round(max_lag_s / dt)))
    if max_shift < 0:
        return None
    shifts = np.arange(max_shift + 1)
    # Overlaps over which either series is constant (to rounding) have no correlation (-inf).
    r = lagged_correlation(x, y, shifts, floor=1e-12)
    if np.isneginf(r).all():
        return None
    return float(shifts[int(np.argmax(r))] * dt)


@dataclass(frozen=True)
class TrackMetrics:
    """The tracking metrics of one track (see the module docstring; times in s, errors in %)."""

    n_changes: int | None
    change_t_s: float | None
    k_before: float | None
    k_after: float | None
    settling_s: float | None
    settled: bool | None
    converge_s: float | None
    ss_ape_pct: float | None
    ss_bias_pct: float | None
    lag_s: float | None


def track_metrics(
    t: np.ndarray,
    k_hat: np.ndarray,
    k_true: np.ndarray,
    *,
    steady_after_s: float,
    band: float = DEFAULT_BAND,
    max_lag_s: float | None = None,
) -> TrackMetrics:
    """All metrics of one track (arrays of shape (n,) on a uniform grid).

    ``change_t_s``, ``k_before`` and ``k_after`` describe the first transition;
    ``settling_s`` is the longest settling time over all transitions and
    ``settled`` whether every transition settled (None without transitions).
    """
    t = np.asarray(t, dtype=np.float64)
    k_hat = np.asarray(k_hat, dtype=np.float64)
    k_true = np.asarray(k_true, dtype=np.float64)
    if not (t.shape == k_hat.shape == k_true.shape) or t.ndim != 1:
        raise ValueError("t, k_hat and k_true must be 1-D arrays of one shape")
    if t.size == 0 or not np.isfinite(k_true).all():
        return TrackMetrics(0, None, None, None, None, None, None, None, None, None)
    ch = changes(t, k_hat, k_true, band)
    settling = [c.settling_s for c in ch]
    settled = None if not ch else all(s is not None for s in settling)
    worst = None if not ch or not settled else max(s for s in settling if s is not None)
    ape, bias = steady_state_error(t, k_hat, k_true, steady_after_s)
    first = ch[0] if ch else None
    return TrackMetrics(
        n_changes=len(ch),
        change_t_s=None if first is None else first.t_s,
        k_before=None if first is None else first.k_before,
        k_after=None if first is None else first.k_after,
        settling_s=worst,
        settled=settled,
        converge_s=convergence_time(t, k_hat, k_true, band),
        ss_ape_pct=ape,
        ss_bias_pct=bias,
        lag_s=None if not ch else lag(t, k_hat, k_true, max_lag_s),
    )


def reference_metrics(
    t: np.ndarray,
    k_hat: np.ndarray,
    k_ref: np.ndarray,
    *,
    steady_after_s: float,
    max_lag_s: float | None = None,
) -> TrackMetrics:
    """Metrics against a *measured* reference track (no piecewise-constant truth).

    A reference such as the novice-side fit is a continuous, noisy track, so it
    has no segments or transitions: the change metrics are None, the
    steady-state error is over the samples ``steady_after_s`` after the start,
    and the lag is relative to the reference (which lags the true k0 itself).
    """
    t = np.asarray(t, dtype=np.float64)
    k_hat = np.asarray(k_hat, dtype=np.float64)
    k_ref = np.asarray(k_ref, dtype=np.float64)
    ok = (t >= t[0] + steady_after_s) & np.isfinite(k_hat) & np.isfinite(k_ref) & (k_ref != 0)
    ape = bias = None
    if ok.any():
        rel = (k_hat[ok] - k_ref[ok]) / np.abs(k_ref[ok]) * 100.0
        ape, bias = float(np.mean(np.abs(rel))), float(np.mean(rel))
    return TrackMetrics(
        n_changes=None,
        change_t_s=None,
        k_before=None,
        k_after=None,
        settling_s=None,
        settled=None,
        converge_s=None,
        ss_ape_pct=ape,
        ss_bias_pct=bias,
        lag_s=lag(t, k_hat, k_ref, max_lag_s),
    )


def default_steady_after(estimator: str, horizon_s: float, delay_s: float) -> float:
    """When a track counts as settled after a change (s): ``3 tau`` or one window, plus ``2 delay``.

    After ``3 tau`` of forgetting the old data keep ``e^-3`` (5 %) of their weight;
    a window is fully renewed after its length.
    """
    memory = horizon_s if estimator == "window" else 3.0 * horizon_s
    if math.isinf(memory):
        return math.inf
    return memory + 2.0 * delay_s
