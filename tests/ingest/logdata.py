"""Test data for the log readers: a small delayed-dyad simulation (not dsest.ingest.synth).

``dyad_trials`` integrates the dyad model for several trials at once with
semi-implicit Euler at 1 kHz (the delay is a whole number of steps), which is
all the readers and the alignment need: smooth, physically shaped signals with
the right delay relations, optionally with sensor noise.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from dsest.ingest import schema


def dyad_trials(
    conditions: list[tuple[str, float, float]],
    duration_s: float = 20.0,
    rate_hz: float = 1000.0,
    seed: int = 0,
    force_sd: float = 0.0,
    position_sd: float = 0.0,
    m: float = 1.5,
    b: float = 20.0,
    k: float = 200.0,
    kc: float = 120.0,
    amplitude: float = 0.05,
    omega: float = 0.518,
) -> list[pa.Table]:
    """One trials-schema table per (axis, k0, delay_s) condition, with ``k0_true``.

    Trial ids are ``{axis}-k{k0:03.0f}-d{delay_ms:03.0f}-r{i:02d}``.
    """
    dt = 1.0 / rate_hz
    n = int(round(duration_s * rate_hz)) + 1
    c = len(conditions)
    k0 = np.array([cond[1] for cond in conditions])
    lag = np.array([int(round(cond[2] * rate_hz)) for cond in conditions])
    x1 = np.zeros((n, c))
    x2 = np.zeros((n, c))
    v1 = np.zeros(c)
    v2 = np.zeros(c)
    f1 = np.zeros((n, c))
    cols = np.arange(c)
    for i in range(n - 1):
        t = i * dt
        j = i - lag
        x2_del = np.where(j >= 0, x2[np.maximum(j, 0), cols], 0.0)
        x1_del = np.where(j >= 0, x1[np.maximum(j, 0), cols], 0.0)
        f1[i] = kc * (amplitude * np.sin(omega * t) - x1[i])
        f2 = -k0 * x2[i]
        v1 += dt * (k * (x2_del - x1[i]) + f1[i] - b * v1) / m
        v2 += dt * (k * (x1_del - x2[i]) + f2 - b * v2) / m
        x1[i + 1] = x1[i] + dt * v1
        x2[i + 1] = x2[i] + dt * v2
    f1[n - 1] = kc * (amplitude * np.sin(omega * (n - 1) * dt) - x1[n - 1])
    t = np.arange(n) * dt
    rng = np.random.default_rng(seed)
    tables = []
    for ci, (axis, k0c, delay) in enumerate(conditions):
        d = lag[ci]

        def delayed(x, steps):
            out = np.zeros(n)
            out[steps:] = x[: n - steps]
            return out

        def noisy(x, sd):
            return x + rng.normal(scale=sd, size=n) if sd else x

        signals = {
            "t": t,
            "x1": noisy(x1[:, ci], position_sd),
            "f1": noisy(f1[:, ci], force_sd),
            "x2_hat": noisy(delayed(x2[:, ci], d), position_sd),
            "x1_tilde": noisy(delayed(x1[:, ci], 2 * d), position_sd),
            "x2": noisy(x2[:, ci], position_sd),
            "f2": noisy(-k0c * x2[:, ci], force_sd),
        }
        tid = f"{axis}-k{k0c:03.0f}-d{delay * 1000:03.0f}-r{ci:02d}"
        tables.append(
            schema.trial_table(
                trial_id=tid,
                axis=axis,
                delay_s=delay,
                k0_nominal=k0c,
                repeat=ci,
                signals=signals,
                extra={"k0_true": float(k0c)},
            )
        )
    return tables


def protocol16(**kwargs) -> list[pa.Table]:
    """A 16-trial protocol: axes x, y x k0 60, 120 x delays 0, 80, 160, 320 ms."""
    conditions = [
        (axis, k0, d)
        for axis in ("x", "y")
        for k0 in (60.0, 120.0)
        for d in (0.0, 0.08, 0.16, 0.32)
    ]
    return dyad_trials(conditions, **kwargs)
