"""Linear stability of the delayed dyad without friction, by the argument principle.

With ``Pi(s) = mi s² + bi s + Ki`` (``K1 = k + kc``, ``K2 = k + k0``) the
characteristic function of the coupled robots is::

    Δ(s) = P1(s) P2(s) - k² exp(-s τ),     τ = d12 + d21 (the round-trip delay)

Both ``Pi`` are stable (positive coefficients), so ``Δ`` has as many zeros in
the right half-plane as the phase of ``Δ(jω)`` loses against 4·(π/2) per
side while ω sweeps the imaginary axis; :func:`unstable_roots` counts them on
a grid fine enough to follow both the polynomial and the delay's rotation.
Dry friction only dissipates energy, so a parameter set that is unstable here
oscillates at best in a friction-bounded limit cycle: the simulator refuses it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = [
    "MAX_STEP_FREQUENCY",
    "LinearDyad",
    "coupling_allowed",
    "damping_needed",
    "is_stable",
    "unstable_roots",
]

#: Largest step × natural frequency the explicit scheme resolves (stable and accurate).
MAX_STEP_FREQUENCY = 0.5


@dataclass(frozen=True)
class LinearDyad:
    """The friction-free dyad of one condition (SI units; delays in s)."""

    m1: float
    b1: float
    m2: float
    b2: float
    k: float
    kc: float
    k0: float
    round_trip_s: float


def unstable_roots(d: LinearDyad) -> int:
    """Number of characteristic roots with positive real part (0 means asymptotically stable)."""
    k1 = d.k + d.kc
    k2 = d.k + d.k0
    # Past w_max, |k² / (P1 P2)| < 1e-3: the delay term can no longer wind Δ around 0.
    w_res = math.sqrt(max(k1 / d.m1, k2 / d.m2))
    w_max = max(10.0 * w_res, (1e3 * d.k * d.k / (d.m1 * d.m2)) ** 0.25 * 2.0, 10.0)
    # Resolve the delay's rotation (τ rad per rad/s) and the resonances (width ~ b/m).
    width = max(min(d.b1 / d.m1, d.b2 / d.m2), 1e-3)
    dw = min(0.05 / max(d.round_trip_s, 1e-9), width / 20.0, w_max / 2000.0)
    n = int(min(max(w_max / dw, 2000), 2_000_000))
    w = np.linspace(0.0, w_max, n + 1)
    s = 1j * w
    delta = ((d.m1 * s + d.b1) * s + k1) * ((d.m2 * s + d.b2) * s + k2) - d.k * d.k * np.exp(
        -s * d.round_trip_s
    )
    phase = np.unwrap(np.angle(delta))
    # Along ω from 0 to +∞ a stable quartic gains 4·π/2; each RHP root costs π
    # over the whole axis, i.e. π/2 per side (conjugate symmetry).
    gained = (phase[-1] - phase[0]) / (math.pi / 2.0)
    # The phase keeps turning by the exact asymptote past w_max: add the rest.
    tail = 4.0 - _asymptotic_quarter_turns(d, w_max)
    total = gained + tail
    return max(0, int(round((4.0 - total) / 2.0)))


def _asymptotic_quarter_turns(d: LinearDyad, w: float) -> float:
    """Phase of P1(jw) P2(jw) in quarter turns, each factor's angle taken in [0, π).

    Past ``w`` the delay term is negligible, so this is where the unwrapped
    phase of Δ stands, up to whole turns already counted.
    """
    s = 1j * w
    a1 = float(np.angle((d.m1 * s + d.b1) * s + d.k + d.kc)) % (2 * math.pi)
    a2 = float(np.angle((d.m2 * s + d.b2) * s + d.k + d.k0)) % (2 * math.pi)
    return (a1 + a2) / (math.pi / 2.0)


def is_stable(d: LinearDyad) -> bool:
    """Whether every characteristic root has a negative real part."""
    return unstable_roots(d) == 0


def damping_needed(d: LinearDyad, max_scale: float = 50.0) -> float | None:
    """The smallest factor on (b1, b2) that makes the dyad stable (to 2 %).

    None if even ``max_scale`` is not enough.
    """

    def stable(f: float) -> bool:
        return is_stable(
            LinearDyad(d.m1, d.b1 * f, d.m2, d.b2 * f, d.k, d.kc, d.k0, d.round_trip_s)
        )

    if max(d.b1, d.b2) <= 0:
        return None
    if not stable(max_scale):
        return None
    return _boundary(stable, 1.0, max_scale, stable_above=True)


def coupling_allowed(d: LinearDyad) -> float | None:
    """The largest coupling stiffness k (to 2 %) below the given one that is stable, or None."""

    def stable(k: float) -> bool:
        return is_stable(LinearDyad(d.m1, d.b1, d.m2, d.b2, k, d.kc, d.k0, d.round_trip_s))

    lo, hi = d.k * 1e-3, d.k
    if not stable(lo):
        return None
    return _boundary(stable, lo, hi, stable_above=False)


def _boundary(
    stable: Callable[[float], bool], lo: float, hi: float, *, stable_above: bool
) -> float:
    """The stability boundary between ``lo`` and ``hi`` to 2 % by geometric bisection: the
    end of the last bracket on the stable side (``hi`` when ``stable_above`` it, else ``lo``)."""
    while hi / lo > 1.02:
        mid = math.sqrt(lo * hi)
        if stable(mid) == stable_above:
            hi = mid
        else:
            lo = mid
    return hi if stable_above else lo
