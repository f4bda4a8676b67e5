"""The clock-drift correction of ``dsest ingest csv|mcap|mat`` (docs/clock-drift.md): which
channels are on the novice's clock, whether a mapping can estimate the drift, the drift
estimated per trial, and the novice's timestamps put on the expert's clock.
"""

from __future__ import annotations

import numpy as np

from dsest.errors import InputError
from dsest.ingest import drift
from dsest.ingest.manifest import ManifestEntry
from dsest.ingest.mapping import LogMapping

__all__ = ["correct_drift", "drift_problem", "estimate_drift", "reference_time"]


def _novice_clocked(mapping: LogMapping) -> tuple[set[str], set[str]]:
    """The channels whose timestamps are on the novice's clock (those of ``novice``
    sources) and the packet stamps whose values are (their ``clock`` is a novice source)."""
    times: set[str] = set()
    values: set[str] = set()
    for source in mapping.sources:
        for name, channel in source.channels.items():
            if source.role == "novice":
                times.add(name)
            if channel.clock is not None and mapping.source(channel.clock).role == "novice":
                values.add(name)
    return times, values


def reference_time(
    spec: ManifestEntry, channels: dict[str, tuple[np.ndarray, np.ndarray]]
) -> float:
    """The instant (s, expert clock) at which the clock offsets hold exactly and from which
    the drift accumulates: the trial window's start, else the expert's first x1 sample."""
    start = spec.window[0]
    return float(channels["x1"][0][0]) if start is None else float(start)


def drift_problem(mapping: LogMapping) -> str | None:
    """Why ``drift = auto`` cannot work with ``mapping`` (None: it can): it needs the packet
    stamps ``x2_hat_sent`` on a novice source's clock, or both a logged ``x2_hat`` and ``x2``."""
    if "x2_hat_sent" in _novice_clocked(mapping)[1]:
        return None
    if mapping.has("x2_hat") and mapping.has("x2"):
        return None
    missing = " and ".join(c for c in ("x2_hat", "x2") if not mapping.has(c))
    return (
        f"auto needs the packet stamps x2_hat_sent on the novice's clock, or both the "
        f"received x2_hat and the novice's own x2; the mapping {mapping.path} has no "
        f"{missing}: give the drift in ppm instead"
    )


def estimate_drift(
    spec: ManifestEntry,
    mapping: LogMapping,
    max_delay_s: float,
    channels: dict[str, tuple[np.ndarray, np.ndarray]],
) -> drift.DriftEstimate:
    """The novice clock's drift of one trial (``drift = auto``): from the packet stamps
    ``x2_hat_sent`` when they are on the novice's clock, else from the cross-correlation of
    the logged ``x2_hat`` and ``x2`` over windows; from the samples in the trial's window
    (``start_s``, ``end_s``) when the manifest cuts it out of longer logs (the novice's
    with a margin of ``max_delay_s`` for the lags). Raises :class:`InputError`."""
    t0 = reference_time(spec, channels)
    lo, hi = spec.window

    def cut(name: str, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        t, v = channels[name]
        keep = np.ones(t.size, dtype=bool)
        if lo is not None:
            keep &= t >= lo - margin
        if hi is not None:
            keep &= t <= hi + margin
        return t[keep], v[keep]

    _, stamped = _novice_clocked(mapping)
    if "x2_hat_sent" in stamped:
        return drift.drift_from_stamps(*cut("x2_hat_sent"), t0)
    if "x2_hat" not in channels or "x2" not in channels:
        missing = "x2" if "x2_hat" in channels else "x2_hat"
        raise InputError(
            f"the clock drift cannot be estimated without a logged {missing}: "
            "automatic drift needs the packet stamps x2_hat_sent, or both the "
            "novice's own x2 and the received x2_hat; give the drift in ppm "
            "instead",
            column=missing,
        )
    (t_recv, received), (t_own, own) = cut("x2_hat"), cut("x2", max_delay_s + 1.0)
    return drift.drift_from_lags(t_recv, received, t_own, own, t0, max_lag_s=max_delay_s)


def correct_drift(
    spec: ManifestEntry,
    mapping: LogMapping,
    channels: dict[str, tuple[np.ndarray, np.ndarray]],
    drift_ppm: float,
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``channels`` with the novice's timestamps and novice-clock stamps on the expert
    clock (:func:`dsest.ingest.drift.to_expert_clock`, from :func:`reference_time`)."""
    t0 = reference_time(spec, channels)
    times, values = _novice_clocked(mapping)
    out = {}
    for name, (t, v) in channels.items():
        out[name] = (
            drift.to_expert_clock(t, drift_ppm, t0) if name in times else t,
            drift.to_expert_clock(v, drift_ppm, t0) if name in values else v,
        )
    return out
