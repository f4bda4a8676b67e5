"""The per-trial driver: one trial's arrays in, one results row per method out.

Every method is fitted in both offset modes from one pass over the trial
(:func:`dsest.estimators.sums.trial_grams`): ``start``, the paper's form (bit for bit
the one-parameter estimate), and ``fit``, with the novice's rest position and the
force-sensor bias as extra linear unknowns (docs/estimators.md). The row reports the
mode asked for; the other mode only feeds the ``offset_suspect`` flag.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from dsest.errors import DegenerateFitError, InputError
from dsest.estimators.ape import ape_pct
from dsest.estimators.damping import DampedEstimate, fit_kb, trial_grams_kb
from dsest.estimators.defaults import DEFAULT_CI_LEVEL as DEFAULT_CI_LEVEL  # re-exported
from dsest.estimators.derivative import (
    DEFAULT_VELOCITY_WINDOW_S,
    NonUniformSampling,
    sampling_step,
    velocity,
)
from dsest.estimators.diagnostics import movement_cycles, null_warning, trial_flags
from dsest.estimators.inference import GramFit, fit_gram, interval
from dsest.estimators.lsq import ratio
from dsest.estimators.methods import METHODS, MODELS, OFFSETS
from dsest.estimators.regressions import DEFAULT_EPS_M
from dsest.estimators.robot import RobotDynamics, compensated_force, novice_robot_force
from dsest.estimators.sums import GRAM_COLUMNS, FitSums, trial_grams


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


@dataclass(frozen=True)
class Estimate:
    """One fit in one offsets mode: k (N/m), its interval and R², the offsets (fit mode:
    ``rest_m`` in m, ``f_bias_n`` in N; None where the model cannot tell them)."""

    k: float
    se: float | None = None
    ci: tuple[float, float] | None = None
    r2: float | None = None
    rest_m: float | None = None
    f_bias_n: float | None = None


def fit_one(
    fit: str, sums: FitSums, offsets: str, ci_level: float | None, lengths: np.ndarray | None = None
) -> Estimate:
    """The estimate of one fit (``naive``, ``ols``, ``nwls``, ``reference``) in one mode.

    ``lengths``: the samples of each batch of ``sums.grams`` (for the interval).
    Raises :class:`DegenerateFitError` when the fit has no solution.
    """
    cols = GRAM_COLUMNS[fit]
    y, one = cols.index("y"), cols.index("one")
    if offsets == "start":
        if not all(math.isfinite(v) for v in sums.start):
            raise DegenerateFitError(
                "the regression sums overflowed (values too large "
                "for float64: check the units of the positions and "
                "forces)"
            )
        k = ratio(*sums.start)
        g = fit_gram(sums.grams, [0], y, one, coef=np.array([k]), lengths=lengths)
        rest = bias = None
    else:
        if fit in ("naive", "reference"):
            g = fit_gram(sums.grams, [0, 1], y, one, lengths=lengths)
            separate = False
        else:
            try:
                g = fit_gram(sums.grams, [0, 1, 2], y, one, lengths=lengths)
                separate = True
            except DegenerateFitError:
                # Without delay x1_tilde = x1: the rest position and the force bias enter
                # through one regressor and only their combination can be fitted.
                g = fit_gram(sums.grams, [0, 1], y, one, lengths=lengths)
                separate = False
        k = float(g.coef[0])
        rest, bias = _offsets(g, sums.origin, separate)
    ci = interval(k, g.se, g.df, ci_level) if ci_level is not None else None
    return Estimate(
        k=k, se=g.se if ci_level is not None else None, ci=ci, r2=g.r2, rest_m=rest, f_bias_n=bias
    )


def _offsets(g: GramFit, origin: float, separate: bool) -> tuple[float | None, float | None]:
    """``(rest_m, f_bias_n)`` from the coefficients of a fit with offsets.

    OLS, NWLS (``separate``): ``Y = k Phi + c1 (x1 - x2_hat) + c2 (x1_tilde - x2_hat)``
    with ``c1 = k (origin - rest)`` and ``c2`` the bias of f1. Naive, the reference,
    and OLS/NWLS without delay: ``y = k phi + c z`` where the bias and the rest position
    are one coefficient; the row reports the position where the fitted force is zero
    (the rest position if the force sensor has no bias) and no bias.
    """
    k = float(g.coef[0])
    if not k != 0:
        return None, None
    rest = origin - float(g.coef[1]) / k
    return rest, float(g.coef[2]) if separate else None


def estimate_trial(
    trial: Trial,
    methods: Sequence[str] = METHODS,
    eps: float = DEFAULT_EPS_M,
    warn: Callable[[str], None] | None = None,
    *,
    offsets: str = "start",
    ci_level: float | None = DEFAULT_CI_LEVEL,
    model: str = "k",
    velocity_window_s: float = DEFAULT_VELOCITY_WINDOW_S,
    robot: RobotDynamics | None = None,
) -> list[dict[str, Any]]:
    """Results rows (dicts keyed by the results columns) for one trial, one per method.

    ``offsets`` is ``start`` (the paper's form) or ``fit`` (rest position and force
    bias fitted); ``ci_level`` the confidence level of the intervals (None: none).
    ``model`` is ``k`` (stiffness only, the paper's) or ``kb`` (stiffness and damping:
    :mod:`dsest.estimators.damping`; the rows gain the damping columns, with velocities
    from a centred differentiator of window ``velocity_window_s`` seconds; the trial
    must be uniformly sampled, else :class:`InputError` naming it). ``robot``: the
    robots' own dynamics on this trial's axis, removed from the kb expert-side
    regressions (:mod:`dsest.estimators.robot`); None: the paper's balance.
    A degenerate fit gives ``k_hat = None``, a ``note`` and a call of ``warn``
    with a message naming the trial; the other methods still run. ``flags`` lists
    this trial's diagnostic flags, comma-separated (``outlier`` is added by the
    caller, which sees the other repeats: :func:`dsest.estimators.diagnostics.outlier_flags`).
    """
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise ValueError(f"unknown method {unknown[0]!r}; expected one of {', '.join(METHODS)}")
    if offsets not in OFFSETS:
        raise ValueError(f"offsets must be one of {', '.join(OFFSETS)}, got {offsets!r}")
    if ci_level is not None and not 0 < ci_level < 1:
        raise ValueError(f"ci_level must be in (0, 1), got {ci_level!r}")
    if model not in MODELS:
        raise ValueError(f"model must be one of {', '.join(MODELS)}, got {model!r}")
    if robot is not None and model != "kb":
        raise ValueError("the robots' dynamics are removed by the kb model only")
    other_mode = "fit" if offsets == "start" else "start"
    notes: list[str] = []
    k_ref: float | None = None
    has_ref = trial.x2 is not None and trial.f2 is not None
    with np.errstate(all="ignore"):
        motion = movement_cycles(trial.x2_hat)
        with_ci = ci_level is not None
        fits = (*methods, "reference") if has_ref else tuple(methods)
        clusters = motion.batches if with_ci else None
        fit: Callable[..., Estimate | DampedEstimate]
        if model == "k":
            sums = trial_grams(
                fits,
                f1=trial.f1,
                x1=trial.x1,
                x2_hat=trial.x2_hat,
                x1_tilde=trial.x1_tilde,
                f2=trial.f2,
                x2=trial.x2,
                eps_m=eps,
                clusters=clusters,
            )
            fit = fit_one
        else:
            sums = _kb_sums(trial, fits, eps, clusters, velocity_window_s, robot)
            fit = fit_kb
        n = len(trial.t)
        lengths = np.diff(np.append(motion.batches, n)) if with_ci else None
        b_ref: float | None = None
        if has_ref:
            try:
                ref = fit("reference", sums["reference"], offsets, None)
                k_ref = ref.k
                b_ref = ref.b if isinstance(ref, DampedEstimate) else None
            except DegenerateFitError as exc:
                notes.append(f"reference: {exc}")
                if warn:
                    warn(f"trial {trial.trial_id!r}: no reference stiffness: {exc}")
        duration = float(trial.t[-1] - trial.t[0]) if len(trial.t) else 0.0
        rows = []
        for method in methods:
            note = list(notes)
            est: Estimate | DampedEstimate | None = None
            try:
                est = fit(method, sums[method], offsets, ci_level, lengths)
            except DegenerateFitError as exc:
                note.append(f"{method}: {exc}")
                if warn:
                    warn(null_warning(trial.trial_id, method, str(exc)))
            other: Estimate | DampedEstimate | None = None
            if est is not None:
                try:
                    other = fit(method, sums[method], other_mode, ci_level, lengths)
                except DegenerateFitError:
                    other = None
            k_hat = None if est is None else est.k
            widths = [(e.ci[1] - e.ci[0]) / 2 for e in (est, other) if e and e.ci]
            flags = trial_flags(
                k_hat,
                cycles=motion.count,
                range_m=motion.range_m,
                delay_s=trial.delay_s,
                duration_s=duration,
                other_k=None if other is None else other.k,
                half_width=max(widths) if widths else None,
            )
            row: dict[str, Any] = {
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
                "offsets": offsets,
                "rest_m": None if est is None else est.rest_m,
                "f_bias_n": None if est is None else est.f_bias_n,
                "se": None if est is None else est.se,
                "ci_low": None if est is None or est.ci is None else est.ci[0],
                "ci_high": None if est is None or est.ci is None else est.ci[1],
                "ci_level": ci_level if est is not None and est.ci is not None else None,
                "r2": None if est is None else est.r2,
                "disp_range_m": motion.range_m,
                "cycles": motion.count,
                "flags": ",".join(flags),
                "k0_true": trial.k0_true,
                "eps_m": eps if method == "nwls" else None,
                "duration_s": duration,
                "note": "; ".join(note) or None,
            }
            if model == "kb":
                row.update(
                    _damping_columns(est if isinstance(est, DampedEstimate) else None, b_ref)
                )
            rows.append(row)
    return rows


def _kb_sums(
    trial: Trial,
    fits: tuple[str, ...],
    eps: float,
    clusters: np.ndarray | None,
    window_s: float,
    robot: RobotDynamics | None,
) -> dict[str, FitSums]:
    """The kb Gram sums of a trial, with the velocities of its received and own positions
    (and, given ``robot``, the robots' own forces taken off the expert-side balance)."""
    try:
        step = sampling_step(trial.t)
    except NonUniformSampling as exc:
        raise InputError(str(exc), trial=trial.trial_id, column="t") from None
    has_ref = "reference" in fits
    v2_hat = velocity(trial.x2_hat, step, window_s)
    f1, robot2 = trial.f1, None
    if robot is not None:
        f1 = compensated_force(trial.f1, trial.x1, step, robot, window_s)
        robot2 = novice_robot_force(trial.x2_hat, v2_hat, step, robot, window_s)
    return trial_grams_kb(
        fits,
        f1=f1,
        x1=trial.x1,
        x2_hat=trial.x2_hat,
        x1_tilde=trial.x1_tilde,
        v2_hat=v2_hat,
        f2=trial.f2,
        x2=trial.x2,
        v2=velocity(trial.x2, step, window_s) if has_ref and trial.x2 is not None else None,
        robot2=robot2,
        eps_m=eps,
        clusters=clusters,
        reference_clusters=None,
    )


def _damping_columns(est: DampedEstimate | None, b_ref: float | None) -> dict[str, Any]:
    """The damping columns of a kb row (:data:`dsest.estimators.schema.DAMPING_COLUMNS`)."""
    return {
        "b_hat": None if est is None else est.b,
        "b_ref": b_ref,
        "b_se": None if est is None else est.b_se,
        "b_ci_low": None if est is None or est.b_ci is None else est.b_ci[0],
        "b_ci_high": None if est is None or est.b_ci is None else est.b_ci[1],
    }
