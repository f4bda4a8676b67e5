"""A generated study for the study tests: hive-partitioned session files of exact-spring
trials with sensor noise (independent of the simulator)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa

from dsest.ingest import schema
from dsest.jobs.context import JobContext
from tests.builders import spring_signals, write_trials

#: (delay_s, k0) of the trials of a session, in order.
CONDITIONS = ((0.0, 60.0), (0.16, 120.0))


def _with_noise(signals: dict[str, np.ndarray], rng: np.random.Generator) -> dict[str, np.ndarray]:
    """The signals with 0.1 mm of noise on the positions and 0.01 N on the forces (not t)."""
    return {
        k: v if k == "t" else v + rng.normal(scale=1e-2 if k.startswith("f") else 1e-4, size=v.size)
        for k, v in signals.items()
    }


def session_trials(seed: int, n: int = 1250) -> list[pa.Table]:
    """The trials of one session: one per condition, 25 s at 50 Hz (two movement cycles),
    positions with 0.1 mm and forces with 0.01 N of noise drawn from ``seed``."""
    rng = np.random.default_rng(seed)
    tables = []
    for i, (delay, k0) in enumerate(CONDITIONS):
        s = spring_signals(k0=k0, delay_s=delay, n=n, rate_hz=50.0)
        s = _with_noise(s, rng)
        tables.append(
            schema.trial_table(
                trial_id=f"c{i}", axis="x", delay_s=delay, k0_nominal=k0, repeat=0, signals=s
            )
        )
    return tables


def session_path(root: Path, subject: int, session: int) -> Path:
    """Where a session file lives: ROOT/subject=S01/session=3/trials.parquet."""
    return root / f"subject=S{subject:02d}" / f"session={session}" / "trials.parquet"


def write_session(root: Path, subject: int, session: int, n: int = 1250) -> Path:
    """Write one session file (its noise seeded by subject and session); returns its path."""
    path = session_path(root, subject, session)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_trials(path, session_trials(1000 * subject + session, n))


def write_study(root: Path, subjects: int, sessions: int, n: int = 1250) -> list[Path]:
    """``subjects`` x ``sessions`` session files under ``root``; their paths."""
    return [
        write_session(root, s, k, n) for s in range(1, subjects + 1) for k in range(1, sessions + 1)
    ]


def estimated_study(tmp: Path, subjects: int, sessions: int, n: int = 1250) -> tuple[Path, Path]:
    """:func:`write_study` into ``tmp/study`` and its estimate (default options) into the
    results dataset ``tmp/results``; the two folders."""
    from dsest.jobs.estimate import EstimateConfig
    from dsest.jobs.study import estimate_study

    root, results = tmp / "study", tmp / "results"
    write_study(root, subjects, sessions, n)
    estimate_study(root, results, EstimateConfig(), JobContext("dsest estimate study/ -o results/"))
    return root, results


def long_session_trials(
    trials: int, n: int = 500, seed: int = 7, outlier: int | None = None
) -> list[pa.Table]:
    """``trials`` short trials (``n`` samples at 50 Hz) cycling over :data:`CONDITIONS`, as
    repeats ``0, 1, …`` of each; trial ``outlier`` (an index) has a stiffness 1.6 times
    its nominal one, so that its estimates are flagged ``outlier`` among its repeats."""
    rng = np.random.default_rng(seed)
    tables = []
    for i in range(trials):
        delay, k0 = CONDITIONS[i % len(CONDITIONS)]
        s = spring_signals(k0=k0 * (1.6 if i == outlier else 1.0), delay_s=delay, n=n, rate_hz=50.0)
        s = _with_noise(s, rng)
        tables.append(
            schema.trial_table(
                trial_id=f"t{i:03d}",
                axis="x",
                delay_s=delay,
                k0_nominal=k0,
                repeat=i // len(CONDITIONS),
                signals=s,
            )
        )
    return tables


def write_long_session(
    path: Path, trials: int, n: int = 500, seed: int = 7, outlier: int | None = None
) -> Path:
    """Write one session file of :func:`long_session_trials` (one row group per trial)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_trials(path, long_session_trials(trials, n, seed, outlier))
