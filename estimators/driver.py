"""The per-trial driver: one trial's arrays in, one results row per method out."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from dsest.errors import DegenerateFitError
from dsest.estimators.lsq import ratio
from dsest.estimators.regressions import DEFAULT_EPS_M
from dsest.estimators.schema import METHODS
from dsest.estimators.sums import trial_sums
from dsest.stats.ape import ape_pct


@dataclass(frozen=True)
class Trial:
    """One trial's identity and signals (1-D float64 arrays of shape (n,), SI units).

    ``x2`` and ``f2`` are None when the novice's own sensors were not recorded;
    ``k0_true`` is the realised stiffness when known (simulated trials).
    """

    trial_id: str
    axis: str
    delay_s: float
    k0_nominal: float | None
    repeat: int | None
    t: np.ndarray
    x1: np.ndarray
    f1: np.ndarray
    x2_hat: np.ndarray
    x1_tilde: np.ndarray
    x2: np.ndarray | None = None
    f2: np.ndarray | None = None
    k0_true: float | None = None

    def __post_init__(self) -> None:
        n = self.t.shape
        for name in ("x1", "f1", "x2_hat", "x1_tilde", "x2", "f2"):
            value = getattr(self, name)
            if value is not None and value.shape != n:
                raise ValueError(f"{name} has shape {value.shape}, t has {n}")


def estimate_trial(
    trial: Trial,
    methods: Sequence[str] = METHODS,
    eps: float = DEFAULT_EPS_M,
    warn: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """Results rows (dicts keyed by the results columns) for one trial, one per method.

    A degenerate fit gives ``k_hat = None``, a ``note`` and a call of ``warn``
    with a message naming the trial; the other methods still run.
    """
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise ValueError(f"unknown method {unknown[0]!r}; expected one of {', '.join(METHODS)}")
    notes: list[str] = []
    k_ref: float | None = None
    has_ref = trial.x2 is not None and trial.f2 is not None
    sums = trial_sums((*methods, "reference") if has_ref else methods, f1=trial.f1,
                      x1=trial.x1, x2_hat=trial.x2_hat, x1_tilde=trial.x1_tilde,
                      f2=trial.f2, x2=trial.x2, eps_m=eps)
    if has_ref:
        try:
            k_ref = ratio(*sums["reference"])
        except DegenerateFitError as exc:
            notes.append(f"reference: {exc}")
            if warn:
                warn(f"trial {trial.trial_id!r}: no reference stiffness: {exc}")
    rows = []
    for method in methods:
        note = list(notes)
        try:
            k_hat: float | None = ratio(*sums[method])
        except DegenerateFitError as exc:
            k_hat = None
            note.append(f"{method}: {exc}")
            if warn:
                warn(f"trial {trial.trial_id!r}: {method} estimate is null: {exc}")
        rows.append(
            {
                "trial_id": trial.trial_id,
                "axis": trial.axis,
                "delay_s": trial.delay_s,
                "k0_nominal": trial.k0_nominal,
                "repeat": trial.repeat,
                "method": method,
                "k_hat": k_hat,
                "k_ref": k_ref,
                "ape_pct": ape_pct(k_hat, k_ref),
                "n": int(len(trial.t)),
                "k0_true": trial.k0_true,
                "eps_m": eps if method == "nwls" else None,
                "duration_s": float(trial.t[-1] - trial.t[0]),
                "note": "; ".join(note) or None,
            }
        )
    return rows
