"""A quasi-static delayed dyad with a time-varying k0, solved exactly (test data for tracking).

The dyad model of docs/simulator.md without inertia and damping (the quasi-static assumption):

    0 = kc (r(t) - x1(t)) + k (x2(t - delay) - x1(t))       expert, r = A sin(w t)
    0 = k (x1(t - delay) - x2(t)) - k0(t) x2(t)             novice as a spring

with zero history. Each robot's position at t depends only on the other's at
t - delay, so with a delay of D whole samples the solution is computed exactly,
D samples at a time. In this model the delay-compensated regression is exact:
``Y(t) = k0(t - delay) Phi(t)``, so OLS and NWLS track k0 delayed by the one-way
delay, and the naive estimator is biased by the delay.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from dsest.ingest import schema

K, KC, A, OMEGA = 200.0, 120.0, 0.05, 0.518


def step_k0(
    t: np.ndarray, before: float = 60.0, after: float = 120.0, at_s: float = 30.0
) -> np.ndarray:
    """k0(t): ``before`` until ``at_s``, then ``after`` (N/m)."""
    return np.where(t < at_s, before, after)


def dyad(
    k0: np.ndarray | float,
    delay_s: float = 0.16,
    duration_s: float = 60.0,
    rate_hz: float = 1000.0,
    noise_m: float = 0.0,
    noise_n: float = 0.0,
    seed: int = 0,
) -> dict[str, np.ndarray]:
    """Signals of the quasi-static dyad (trials-file columns plus ``k0_true``).

    ``k0`` is a constant or an array over the samples ``t = arange(n) / rate_hz``;
    ``delay_s`` must be a whole number of samples. Optional white sensor noise
    (``noise_m`` on positions, ``noise_n`` on forces).
    """
    n = int(round(duration_s * rate_hz))
    t = np.arange(n) / rate_hz
    d = int(round(delay_s * rate_hz))
    if abs(d - delay_s * rate_hz) > 1e-9:
        raise ValueError("delay_s must be a whole number of samples")
    k0 = np.broadcast_to(np.asarray(k0, dtype=np.float64), (n,)).copy()
    r = A * np.sin(OMEGA * t)
    x1 = np.zeros(n)
    x2 = np.zeros(n)
    if d == 0:
        x1 = KC * r / ((K + KC) - K * K / (K + k0))
        x2 = K * x1 / (K + k0)
    else:
        for b in range(0, n, d):
            e = min(b + d, n)
            src = slice(b - d, e - d) if b >= d else None
            x2_del = x2[src] if src is not None else 0.0
            x1_del = x1[src] if src is not None else 0.0
            x1[b:e] = (K * x2_del + KC * r[b:e]) / (K + KC)
            x2[b:e] = K * x1_del / (K + k0[b:e])

    def delayed(x: np.ndarray, m: int) -> np.ndarray:
        out = np.zeros(n)
        out[m:] = x[: n - m] if m else x
        return out if m else x.copy()

    rng = np.random.default_rng(seed)

    def pos(x):
        return x + rng.normal(scale=noise_m, size=n) if noise_m else x

    def force(f):
        return f + rng.normal(scale=noise_n, size=n) if noise_n else f

    f1 = K * (x1 - delayed(x2, d))
    return {
        "t": t,
        "x1": pos(x1),
        "f1": force(f1),
        "x2_hat": pos(delayed(x2, d)),
        "x1_tilde": pos(delayed(x1, 2 * d)),
        "x2": pos(x2),
        "f2": force(-k0 * (x2 - x2[0])),
        "k0_true": k0,
    }


def dyad_trial(
    trial_id: str = "d0",
    axis: str = "x",
    delay_s: float = 0.16,
    k0: np.ndarray | float | None = None,
    k0_nominal: float | None = 60.0,
    repeat: int | None = 0,
    **kwargs,
) -> pa.Table:
    """One dyad trial as a trials-schema table with a ``k0_true`` column (default: a step)."""
    duration = kwargs.get("duration_s", 60.0)
    rate = kwargs.get("rate_hz", 1000.0)
    if k0 is None:
        k0 = step_k0(np.arange(int(round(duration * rate))) / rate)
    s = dyad(k0, delay_s=delay_s, **kwargs)
    k0_true = s.pop("k0_true")
    return schema.trial_table(
        trial_id=trial_id,
        axis=axis,
        delay_s=delay_s,
        k0_nominal=k0_nominal,
        repeat=repeat,
        signals=s,
        extra={"k0_true": k0_true},
    )


def damped_signals(
    k0: float = 60.0,
    b0: float = 5.0,
    delay_s: float = 0.16,
    duration_s: float = 40.0,
    rate_hz: float = 500.0,
    amplitude_m: float = 0.02,
    omegas: tuple[float, ...] = (0.518, 1.7),
    noise_m: float = 0.0,
    noise_n: float = 0.0,
    seed: int = 0,
    reflex_gain: float = 0.0,
    reflex_threshold_m_s: float = 0.05,
    reflex_delay_s: float = 0.05,
    robot: tuple[float, float, float, float, float] | None = None,
) -> dict[str, np.ndarray]:
    """A spring-damper novice in the quasi-static delayed dyad, analytic (trials columns).

    The novice moves as ``x2(t) = A sum_j (1 - cos(w_j t)) / J`` from rest at t = 0 (its
    velocity starts at 0 too) and resists with ``f2 = -(k0 x2 + b0 x2' + reflex)``, where
    the optional stretch reflex (as the simulator's limb) is
    ``reflex_gain sign(v_d) max(|v_d| - reflex_threshold_m_s, 0)``, ``v_d = x2'(t -
    reflex_delay_s)`` (gain in N·s/m). The expert
    position follows from the novice's balance ``K (x1(t - delay) - x2) = k0 x2 + b0 x2'``
    and ``f1 = K (x1 - x2_hat)`` from the expert's, so the kb regressions of every method
    (naive at zero delay) hold exactly: stiffness k0 (N/m), damping b0 (N·s/m). Optional
    white sensor noise (``noise_m`` on positions, ``noise_n`` on forces). ``robot`` =
    ``(m1, b1, coulomb1, m2, b2)`` (kg, N·s/m, N) adds the robots' own dynamics: the novice
    robot's ``m2 x2'' + b2 x2'`` to the novice's balance and the expert robot's
    ``m1 x1'' + b1 x1' + coulomb1 sign(x1')`` to ``f1`` (derivatives in closed form; no
    reflex then).
    """
    if robot is not None and reflex_gain:
        raise ValueError("the robot's dynamics are built without a reflex")
    n = int(round(duration_s * rate_hz))
    t = np.arange(n) / rate_hz
    w = np.asarray(omegas, dtype=np.float64)

    def x2_at(tt: np.ndarray) -> np.ndarray:
        c = (1 - np.cos(np.multiply.outer(tt, w))).mean(axis=1)
        return amplitude_m * c * (tt >= 0)

    def v2_at(tt: np.ndarray) -> np.ndarray:
        return amplitude_m * (w * np.sin(np.multiply.outer(tt, w))).mean(axis=1) * (tt >= 0)

    def deriv(tt: np.ndarray, order: int) -> np.ndarray:
        # d^n/dt^n (1 - cos wt) = -w^n cos(wt + n pi / 2), n >= 1
        c = -(w**order) * np.cos(np.multiply.outer(tt, w) + order * np.pi / 2)
        return amplitude_m * c.mean(axis=1) * (tt >= 0)

    m1, b1, c1, m2, b2 = robot if robot is not None else (0.0,) * 5

    def resist(tt: np.ndarray) -> np.ndarray:
        vd = v2_at(tt - reflex_delay_s)
        reflex = reflex_gain * np.sign(vd) * np.maximum(np.abs(vd) - reflex_threshold_m_s, 0)
        return k0 * x2_at(tt) + b0 * v2_at(tt) + reflex

    def x1_at(tt: np.ndarray, order: int = 0) -> np.ndarray:
        # x1(t) = x2(t + delay) + (k0 x2 + (b0 + b2) x2' + m2 x2'')(t + delay) / K
        lead = tt + delay_s
        if order == 0:
            return x2_at(lead) + (resist(lead) + m2 * deriv(lead, 2) + b2 * v2_at(lead)) / K
        return (
            deriv(lead, order)
            + (
                k0 * deriv(lead, order)
                + (b0 + b2) * deriv(lead, order + 1)
                + m2 * deriv(lead, order + 2)
            )
            / K
        )

    rng = np.random.default_rng(seed)

    def pos(x: np.ndarray) -> np.ndarray:
        return x + rng.normal(scale=noise_m, size=n) if noise_m else x

    def force(f: np.ndarray) -> np.ndarray:
        return f + rng.normal(scale=noise_n, size=n) if noise_n else f

    x2_hat = x2_at(t - delay_s)
    x1 = x1_at(t)
    return {
        "t": t,
        "x1": pos(x1),
        "f1": force(
            K * (x1 - x2_hat) + m1 * x1_at(t, 2) + b1 * x1_at(t, 1) + c1 * np.sign(x1_at(t, 1))
        ),
        "x2_hat": pos(x2_hat),
        "x1_tilde": pos(x1_at(t - 2 * delay_s)),
        "x2": pos(x2_at(t)),
        "f2": force(-resist(t)),
    }
