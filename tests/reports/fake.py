"""Noisy trials for the report tests (independent of the simulator).

Positions are shifted sinusoids as in tests/builders.py, but the expert force
follows the novice's *current* displacement, so the naive estimate (which pairs
it with the delayed one) drifts low as the delay grows; force noise and a
per-trial spread of the realised k0 make repeats differ. ``omega`` is larger
than the paper's so a 2000-sample trial shows the effect.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa

from dsest.ingest import schema
from tests.builders import write_trials

PAPER = {"axes": ("x", "y"), "k0": (60.0, 120.0), "delays": (0.0, 0.08, 0.16, 0.32)}


def noisy_trial(
    trial_id: str,
    axis: str,
    k0: float,
    delay: float,
    repeat: int,
    rng: np.random.Generator,
    n: int = 2000,
    rate_hz: float = 100.0,
    omega: float = 3.0,
    amplitude: float = 0.025,
    with_reference: bool = True,
) -> pa.Table:
    t = np.arange(n) / rate_hz
    k_true = k0 * (1 + rng.normal(0, 0.03))

    def x2_at(tt):
        return amplitude * np.sin(omega * tt) * (tt >= 0)

    def x1_at(tt):
        return 1.6 * amplitude * np.sin(omega * (tt + 0.1)) * (tt >= -0.1)

    x2 = x2_at(t)
    noise = 0.05 * k0 * amplitude
    f1 = k_true * (x2 - x2[0]) + rng.normal(0, noise, n)
    f2 = -k_true * (x2 - x2[0]) + rng.normal(0, noise, n)
    signals = {
        "t": t,
        "x1": x1_at(t),
        "f1": f1,
        "x2_hat": x2_at(t - delay),
        "x1_tilde": x1_at(t - 2 * delay),
        "x2": x2 if with_reference else None,
        "f2": f2 if with_reference else None,
    }
    return schema.trial_table(
        trial_id=trial_id, axis=axis, delay_s=delay, k0_nominal=k0, repeat=repeat, signals=signals
    )


def trials(
    axes=PAPER["axes"],
    k0s=PAPER["k0"],
    delays=PAPER["delays"],
    repeats=5,
    seed=0,
    skip=(),
    **kwargs,
) -> list[pa.Table]:
    """Trial tables over the full factorial; ``skip`` lists (axis, k0, delay, repeat) to leave out.

    ``repeats`` may be an int or a dict {(axis, k0, delay): count}.
    """
    rng = np.random.default_rng(seed)
    out = []
    for axis in axes:
        for k0 in k0s:
            for delay in delays:
                count = repeats.get((axis, k0, delay), 0) if isinstance(repeats, dict) else repeats
                for r in range(count):
                    if (axis, k0, delay, r) in skip:
                        continue
                    tid = f"{axis}-k{k0:03.0f}-d{delay * 1000:03.0f}-r{r:02d}"
                    out.append(noisy_trial(tid, axis, k0, delay, r, rng, **kwargs))
    return out


def write(path: Path, tables: list[pa.Table]) -> Path:
    return write_trials(path, tables)
