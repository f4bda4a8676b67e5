"""Checks that catch a wrong model or a wrong unit: one trial's arrays in, a verdict out.

Pure functions (numpy only, no files, no printing). Each returns a :class:`Check`: the
flag's name, whether it applies, and a one-line reason in the trial's own units (mm, N,
N/m for a linear trial; rad, N·m, N·m/rad for a rotary one) for the results ``note`` or
the warning line. The rules and their thresholds (module constants):

``one_sided`` (:func:`one_sided`): a displacement ``d`` and the force ``f`` the model
says is ``k d`` (the restoring force: ``f1`` against ``x̂2 − x̂2(0)``, ``−f2`` against
``x2 − x2(0)``). The samples are split at ``d = 0`` when each side spans at least
:data:`MIN_SIDE_SPAN` of the displacement range, else at the mid-level of the range.
On each side the force's spread is ``P95 |f − median f|`` and its stiffness the slope of
the least-squares line ``f = a + k d`` (with an intercept, so that the split point does
not matter), with a cluster-robust 95 % interval over the half-swings (Student's t,
``G − 1`` degrees of freedom, ``G`` the half-swings that have samples on that side; none
with fewer than :data:`MIN_SIDE_BATCHES`). The flag applies when

* the force is near zero on one side: its spread there is below
  :data:`CONTACT_FRACTION` of its spread on the other side (a spring moved over a
  quarter and three quarters of its range gives 1/3), or
* the two stiffnesses differ beyond their intervals: ``|k₊ − k₋| > h₊ + h₋`` (the
  half-widths; 0 without an interval) **and** ``|k₊ − k₋| >``
  :data:`SLOPE_TOLERANCE` ``· max(|k₊|, |k₋|)`` (the intervals measure sensor noise
  only, while damping and friction alone move the two halves apart a little).

``misfit`` (:func:`misfit`): a RESET-like test of the straight line ``f = a + k d``.
With ``z = d / max|d|``, the terms ``z²`` and ``z|z|`` (together: a quadratic on each
side of ``d = 0``, which also stands for a cubic spring and a kink) are added, and their
two coefficients are tested jointly by a Wald test with the cluster-robust covariance
over the half-swings (statsmodels' ``cov_type="cluster"``: CR1 with the factor
``G/(G−1) · (n−1)/(n−p)``), ``F = W / 2`` on ``(2, G − 1)`` degrees of freedom, whose
p-value is exact in closed form, ``P(F₂,ₘ > F) = (1 + 2F/m)^(−m/2)``. The flag applies
when ``p <`` :data:`MISFIT_P` **and** the curvature matters: the RMS of the change of
the fitted force the two terms make is more than :data:`MISFIT_FRACTION` of the RMS of
the straight line's own variation (``k · sd(d)``). With fewer than
:data:`MIN_TEST_BATCHES` half-swings there is no p-value and the size rule decides alone.

``ref_gap`` (:func:`ref_gap`): an expert-side estimate ``k̂`` and the novice's own
reference ``k_ref`` (both positive) differ beyond both intervals, ``|k̂ − k_ref| > h +
h_ref`` (the half-widths of the two intervals; a missing interval counts as 0), **and**
by more than a factor :data:`REF_GAP_RATIO`: ``max(k̂/k_ref, k_ref/k̂) >`` 1.25 (the
intervals measure sensor noise only, while the delay's model misfit alone puts OLS up to
21 % and NWLS up to 16 % above ``k_ref`` on the simulator's protocols). A stiffness at
or below 0 is not tested (the ``negative`` flag speaks for it).

``implausible_units`` (:func:`implausible_units`): the trial's displacement range
(peak to peak) or force level (:func:`force_level`, the 99th percentile of ``|f|``) is
outside what a hand-held robot or a limb produces (:data:`PLAUSIBLE`: linear 0.1 mm to
2 m and 1 mN to 2 kN; rotary 0.1 mrad to 2π rad and 0.1 mN·m to 500 N·m), or ``k̂`` is
more than :data:`NOMINAL_RATIO` times above or below ``k0_nominal`` when that is given.

``negative`` (:func:`negative`): a stiffness (``k_ref`` here; ``k_hat`` has the rule in
:mod:`dsest.estimators.diagnostics`) at or below 0: not a spring, most often a force
sensor whose sign is the opposite of the model's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from dsest.estimators.diagnostics import movement_cycles
from dsest.estimators.inference import t_quantile

__all__ = [
    "CONTACT_FRACTION",
    "Check",
    "MIN_SIDE_BATCHES",
    "MIN_SIDE_SPAN",
    "MIN_TEST_BATCHES",
    "MISFIT_FRACTION",
    "MISFIT_P",
    "NOMINAL_RATIO",
    "PLAUSIBLE",
    "REF_GAP_RATIO",
    "SLOPE_TOLERANCE",
    "UNITS",
    "Plausible",
    "Units",
    "cluster_ols",
    "f_pvalue_2",
    "force_level",
    "implausible_units",
    "misfit",
    "negative",
    "one_sided",
    "ref_gap",
]

Array = npt.NDArray[np.float64]

#: ``one_sided``: a side of the split must span at least this fraction of the displacement
#: range for the split to be at ``d = 0`` (else it is at the mid-level of the range).
MIN_SIDE_SPAN = 0.25
#: ``one_sided``: the force's spread on one side below this fraction of its spread on the
#: other side is "near zero" (contact on one side only).
CONTACT_FRACTION = 0.1
#: ``one_sided``: the two sides' stiffnesses must differ by more than this fraction of the
#: larger one (as well as beyond their intervals).
SLOPE_TOLERANCE = 0.25
#: ``one_sided``: fewest half-swings with samples on a side for that side's interval.
MIN_SIDE_BATCHES = 3
#: ``misfit``: the p-value of the joint test of the curvature terms must be below this.
MISFIT_P = 0.01
#: ``misfit``: the curvature terms must change the fitted force by more than this fraction
#: of the straight line's own variation (RMS over the samples).
MISFIT_FRACTION = 0.05
#: ``misfit``: fewest half-swings for the cluster-robust test (else the size rule alone).
MIN_TEST_BATCHES = 5
#: ``ref_gap``: ``k_hat`` and ``k_ref`` must be more than this factor apart (as well as
#: beyond both intervals).
REF_GAP_RATIO = 1.25
#: ``implausible_units``: ``k_hat`` more than this many times above or below
#: ``k0_nominal`` is in the wrong unit (or not the trial's spring).
NOMINAL_RATIO = 30.0


@dataclass(frozen=True)
class Check:
    """The verdict of one check: ``flag`` (its name in the results' ``flags``), whether it
    ``applies``, and ``reason``: one line in the trial's own units saying what was
    measured (the note or warning when it applies; why not, otherwise)."""

    flag: str
    applies: bool
    reason: str


@dataclass(frozen=True)
class Units:
    """How a trial's quantities are shown: the displacement's display unit and its factor
    from SI (``disp_unit``, ``disp_scale``), the force's and the stiffness's units."""

    disp_unit: str
    disp_scale: float
    force_unit: str
    stiffness_unit: str

    def disp(self, value_si: float, digits: int = 3) -> str:
        """A displacement (SI) in the display unit, to ``digits`` significant digits."""
        return f"{value_si * self.disp_scale:.{digits}g} {self.disp_unit}"


#: The display units of a ``linear`` trial (m shown as mm, N, N/m) and a ``rotary`` one
#: (rad, N·m, N·m/rad).
UNITS: dict[str, Units] = {
    "linear": Units("mm", 1e3, "N", "N/m"),
    "rotary": Units("rad", 1.0, "N·m", "N·m/rad"),
}


@dataclass(frozen=True)
class Plausible:
    """The ranges a hand-held robot or a limb produces: peak-to-peak displacement
    (``disp_min``, ``disp_max``; m or rad) and force level (``force_min``, ``force_max``;
    N or N·m)."""

    disp_min: float
    disp_max: float
    force_min: float
    force_max: float


#: ``implausible_units``: linear 0.1 mm to 2 m and 1 mN to 2 kN (an encoder's resolution to
#: an arm's reach; a force sensor's noise floor to a strong push); rotary 0.1 mrad to one
#: turn and 0.1 mN·m to 500 N·m (a joint's torque, with a robot's margin).
PLAUSIBLE: dict[str, Plausible] = {
    "linear": Plausible(1e-4, 2.0, 1e-3, 2e3),
    "rotary": Plausible(1e-4, 2 * math.pi, 1e-4, 500.0),
}


def _units(units: str) -> Units:
    if units not in UNITS:
        raise ValueError(f"units must be one of {', '.join(UNITS)}, got {units!r}")
    return UNITS[units]


def _labels(displacement: Array, batches: npt.ArrayLike | None) -> npt.NDArray[np.intp]:
    """Each sample's batch number, from the batches' sorted first-sample indices (default:
    the half-swings of the displacement itself, :func:`movement_cycles`)."""
    n = displacement.size
    starts = movement_cycles(displacement).batches if batches is None else batches
    first = np.asarray(starts, dtype=np.intp)
    if first.ndim != 1 or (first.size and (first[0] != 0 or np.any(np.diff(first) <= 0))):
        raise ValueError("batches must be sorted first-sample indices starting with 0")
    if not first.size or first[-1] >= n:
        return np.asarray(np.searchsorted(first, np.arange(n), side="right") - 1, dtype=np.intp)
    return np.repeat(np.arange(first.size, dtype=np.intp), np.diff(first, append=n))


def _samples(
    displacement: npt.ArrayLike, force: npt.ArrayLike, batches: npt.ArrayLike | None
) -> tuple[Array, Array, npt.NDArray[np.intp]]:
    """The finite samples of a fit: displacement, force and each sample's batch number."""
    d = np.asarray(displacement, dtype=np.float64)
    f = np.asarray(force, dtype=np.float64)
    if d.ndim != 1 or d.shape != f.shape:
        raise ValueError(f"displacement {d.shape} and force {f.shape} must be 1-D, equal shapes")
    groups = _labels(d, batches)
    finite = np.isfinite(d) & np.isfinite(f)
    if bool(finite.all()):
        return d, f, groups
    return d[finite], f[finite], groups[finite]


def cluster_ols(
    x: Array, y: Array, groups: npt.NDArray[np.intp]
) -> tuple[Array, Array | None, int]:
    """Least squares ``y ≈ x β`` with its cluster-robust covariance over ``groups``.

    ``x`` (n, p), ``y`` (n,), ``groups`` (n,) integer labels. Returns ``β`` (p,), the
    covariance (p, p) as statsmodels' ``OLS(...).fit(cov_type="cluster")`` gives it (CR1:
    ``G/(G−1) · (n−1)/(n−p) · A⁻¹ (Σ_g s_g s_gᵀ) A⁻¹`` with ``A = xᵀx`` and ``s_g`` the
    cluster's score) or None with fewer than 2 clusters, and ``G``, the clusters.
    """
    n, p = x.shape
    gram = x.T @ x
    beta: Array = np.asarray(np.linalg.solve(gram, x.T @ y), dtype=np.float64)
    labels = np.asarray(groups)
    changes = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    if n and bool((labels[changes] > labels[changes - 1]).all()):
        # sorted labels (the half-swings in time order): each cluster is one run of samples
        starts = np.concatenate([[0], changes])
        count = starts.size
        if count < 2 or n <= p:
            return beta, None, count
        scores = np.add.reduceat(x * (y - x @ beta)[:, None], starts, axis=0)
    else:
        _, inverse_labels = np.unique(labels, return_inverse=True)
        count = int(inverse_labels.max()) + 1 if n else 0
        if count < 2 or n <= p:
            return beta, None, count
        contributions = x * (y - x @ beta)[:, None]
        scores = np.column_stack(
            [
                np.bincount(inverse_labels, weights=contributions[:, j], minlength=count)
                for j in range(p)
            ]
        )
    bread = np.linalg.inv(gram)
    factor = count / (count - 1) * (n - 1) / (n - p)
    cov = factor * bread @ (scores.T @ scores) @ bread
    return beta, np.asarray(cov, dtype=np.float64), count


def f_pvalue_2(f_stat: float, df_denom: int) -> float:
    """``P(F > f_stat)`` for Fisher's F on 2 and ``df_denom`` degrees of freedom, exact:
    ``(1 + 2 f / m)^(−m/2)``."""
    if not f_stat > 0:
        return 1.0
    return float((1.0 + 2.0 * f_stat / df_denom) ** (-df_denom / 2.0))


@dataclass(frozen=True)
class _Side:
    """One side of the split: its samples' stiffness, interval half-width, force spread and
    displacement span."""

    k: float
    half_width: float | None
    spread: float
    span: float


def _side(d: Array, f: Array, groups: npt.NDArray[np.intp]) -> _Side | None:
    if d.size < 3 or not np.ptp(d) > 0:
        return None
    x = np.column_stack([np.ones_like(d), d])
    beta, cov, count = cluster_ols(x, f, groups)
    half = None
    if cov is not None and count >= MIN_SIDE_BATCHES and cov[1, 1] >= 0:
        half = t_quantile(0.975, count - 1) * math.sqrt(float(cov[1, 1]))
    spread = _spread(f)
    return _Side(float(beta[1]), half, spread, float(np.ptp(d)))


def _order_statistics(a: Array, ranks: Sequence[int]) -> list[float]:
    """The values of ``a`` at ``ranks`` (0-based) in sorted order, from one partition."""
    part = np.partition(a, sorted(set(ranks)))
    return [float(part[r]) for r in ranks]


def _linear_quantile(a: Array, q: float) -> float:
    """``np.percentile(a, 100 q)`` (the linear method, numpy's interpolation formula) of a
    non-empty ``a``, from one partition instead of a sort."""
    h = q * (a.size - 1)
    lo = math.floor(h)
    hi = min(lo + 1, a.size - 1)
    below, above = _order_statistics(a, [lo, hi])
    g = h - lo
    diff = above - below
    return above - diff * (1 - g) if g >= 0.5 else below + diff * g


def _spread(f: Array) -> float:
    """``P95 |f − median f|``: the force's spread of :func:`one_sided`."""
    n = f.size
    middle = _order_statistics(f, [(n - 1) // 2, n // 2])
    median = (middle[0] + middle[1]) / 2
    return _linear_quantile(np.abs(f - median), 0.95)


def _rank(x: Array) -> int:
    """``np.linalg.matrix_rank(x)`` of a tall ``x`` (n, p), n ≥ p: the singular values of
    its QR's triangle are those of ``x``, at a fraction of the cost."""
    s = np.linalg.svd(np.linalg.qr(x, mode="r"), compute_uv=False)
    return int((s > s.max() * max(x.shape) * np.finfo(np.float64).eps).sum())


def _line(d: Array, f: Array) -> Array:
    """The least-squares line ``f ≈ a + k d``: ``(a, k)``, on the centred displacement."""
    mean_d = float(np.mean(d))
    dc = d - mean_d
    k = float(dc @ f) / float(dc @ dc)
    return np.array([float(np.mean(f)) - k * mean_d, k])


def _interval(side: _Side, u: Units) -> str:
    if side.half_width is None:
        return f"{side.k:.4g} {u.stiffness_unit}"
    return f"{side.k:.4g} ± {side.half_width:.2g} {u.stiffness_unit}"


def one_sided(
    displacement: npt.ArrayLike,
    force: npt.ArrayLike,
    batches: npt.ArrayLike | None = None,
    *,
    units: str = "linear",
) -> Check:
    """Whether the force answers the displacement on one side only (contact).

    ``displacement`` (m or rad, shape (n,)) and ``force`` (N or N·m: the restoring force
    the model takes as ``k · displacement``) are the samples of the fit; ``batches`` the
    sorted first-sample indices of its half-swings (default: those of ``displacement``).
    The rule, with :data:`MIN_SIDE_SPAN`, :data:`CONTACT_FRACTION` and
    :data:`SLOPE_TOLERANCE`, is in the module docstring.
    """
    u = _units(units)
    d, f, groups = _samples(displacement, force, batches)
    if d.size < 6 or not np.ptp(d) > 0:
        return Check("one_sided", False, "not testable: no displacement")
    lo, hi = float(d.min()), float(d.max())
    span = hi - lo
    split = 0.0 if min(-lo, hi) >= MIN_SIDE_SPAN * span else (lo + hi) / 2
    upper, lower = d > split, d <= split
    above = _side(d[upper], f[upper], groups[upper])
    below = _side(d[lower], f[lower], groups[lower])
    if above is None or below is None:
        return Check("one_sided", False, "not testable: no motion on one side of the split")
    at = u.disp(split)
    quiet, loud = (above, below) if above.spread < below.spread else (below, above)
    where = "above" if quiet is above else "below"
    if quiet.spread < CONTACT_FRACTION * loud.spread:
        return Check(
            "one_sided",
            True,
            f"the force stays within {quiet.spread:.3g} {u.force_unit} of its median for "
            f"displacements {where} {at} against {loud.spread:.3g} {u.force_unit} on the "
            "other side: contact on one side only (select the contact samples)",
        )
    gap = abs(above.k - below.k)
    widths = (above.half_width or 0.0) + (below.half_width or 0.0)
    stiffness = f"stiffness {_interval(above, u)} above {at}, {_interval(below, u)} below"
    if gap > widths and gap > SLOPE_TOLERANCE * max(abs(above.k), abs(below.k)):
        return Check(
            "one_sided",
            True,
            f"{stiffness}: they differ beyond their intervals (contact on one side, or "
            "a spring that is not linear)",
        )
    return Check("one_sided", False, stiffness)


def misfit(
    displacement: npt.ArrayLike,
    force: npt.ArrayLike,
    batches: npt.ArrayLike | None = None,
    *,
    units: str = "linear",
) -> Check:
    """Whether the force curves with the displacement where the model says it is straight.

    ``displacement``, ``force`` and ``batches`` as in :func:`one_sided`. The test (a
    cluster-robust F test of ``z²`` and ``z|z|``, ``z = d / max|d|``, added to
    ``f = a + k d``), its thresholds :data:`MISFIT_P`, :data:`MISFIT_FRACTION` and
    :data:`MIN_TEST_BATCHES` are in the module docstring.
    """
    u = _units(units)
    d, f, groups = _samples(displacement, force, batches)
    scale = float(np.max(np.abs(d))) if d.size else 0.0
    if d.size < 10 or not np.ptp(d) > 0 or not math.isfinite(scale):
        return Check("misfit", False, "not testable: no displacement")
    z = d / scale
    ones = np.ones_like(d)
    line = np.column_stack([ones, d])
    full = np.column_stack([ones, d, z * z, z * np.abs(z)])
    if _rank(full) < 4:
        return Check("misfit", False, "not testable: too few distinct displacements")
    beta0 = _line(d, f)
    beta, cov, count = cluster_ols(full, f, groups)
    change = full @ beta - line @ beta0
    size = math.sqrt(float(np.mean(change * change)))
    spring = abs(float(beta0[1])) * float(np.std(d))
    fraction = size / spring if spring > 0 else math.inf
    amount = (
        f"the curvature terms change the fitted force by {size:.3g} {u.force_unit} RMS, "
        f"{100 * fraction:.3g} % of the straight line's {spring:.3g} {u.force_unit}"
    )
    p_value: float | None = None
    test = ""
    if cov is not None and count >= MIN_TEST_BATCHES:
        b2, v22 = beta[2:], cov[2:, 2:]
        try:
            wald = float(b2 @ np.linalg.solve(v22, b2))
        except np.linalg.LinAlgError:
            wald = math.inf
        f_stat = wald / 2
        p_value = f_pvalue_2(f_stat, count - 1)
        test = f" (F = {f_stat:.3g} on 2 and {count - 1} df, p = {p_value:.2g})"
    applies = fraction > MISFIT_FRACTION and (p_value is None or p_value < MISFIT_P)
    if applies:
        return Check(
            "misfit",
            True,
            f"{amount}{test}: the force is not proportional to the displacement",
        )
    return Check("misfit", False, f"{amount}{test}")


def _half(ci: tuple[float, float] | None) -> float:
    if ci is None:
        return 0.0
    lo, hi = ci
    return (hi - lo) / 2 if math.isfinite(hi - lo) else math.inf


def _ci_text(ci: tuple[float, float] | None) -> str:
    return "" if ci is None else f" ({ci[0]:.4g} to {ci[1]:.4g})"


def ref_gap(
    k_hat: float,
    ci: tuple[float, float] | None,
    k_ref: float,
    ci_ref: tuple[float, float] | None,
    *,
    units: str = "linear",
) -> Check:
    """Whether an expert-side estimate and the novice's own reference disagree.

    ``k_hat`` and ``k_ref`` (N/m or N·m/rad) with their intervals ``ci``, ``ci_ref``
    (``(low, high)`` or None). Applies when both are positive, ``|k_hat − k_ref|`` exceeds
    the sum of the intervals' half-widths and one is more than :data:`REF_GAP_RATIO` times
    the other.
    """
    u = _units(units)
    if not (math.isfinite(k_hat) and math.isfinite(k_ref) and k_hat > 0 and k_ref > 0):
        return Check("ref_gap", False, "not testable: k_hat and k_ref must both be positive")
    gap = abs(k_hat - k_ref)
    factor = max(k_hat / k_ref, k_ref / k_hat)
    what = (
        f"k_hat = {k_hat:.4g}{_ci_text(ci)} and k_ref = {k_ref:.4g}{_ci_text(ci_ref)} "
        f"{u.stiffness_unit} are {factor:.3g} times apart ({100 * (k_hat / k_ref - 1):+.3g} %)"
    )
    if gap > _half(ci) + _half(ci_ref) and factor > REF_GAP_RATIO:
        return Check(
            "ref_gap",
            True,
            f"{what}, beyond both intervals (a sensor's calibration, the delay, or the "
            "model: the two sides do not see the same spring)",
        )
    return Check("ref_gap", False, what)


def force_level(force: npt.ArrayLike) -> float:
    """A trial's force level: the 99th percentile of ``|force|`` over its finite samples
    (N or N·m; 0 without any), robust to a few spikes."""
    f = np.asarray(force, dtype=np.float64)
    f = f[np.isfinite(f)]
    return float(np.percentile(np.abs(f), 99)) if f.size else 0.0


def implausible_units(
    disp_range: float,
    level: float,
    *,
    k_hat: float | None = None,
    k0_nominal: float | None = None,
    units: str = "linear",
) -> Check:
    """Whether a trial's numbers are in a unit no hand-held robot or limb produces.

    ``disp_range``: the peak-to-peak displacement (m or rad); ``level``: the force level
    (:func:`force_level`; N or N·m); ``k_hat`` and ``k0_nominal`` (N/m or N·m/rad), when
    given, compared within :data:`NOMINAL_RATIO`. The ranges are :data:`PLAUSIBLE`.
    """
    u = _units(units)
    ok = PLAUSIBLE[units]
    problems = []
    if not ok.disp_min <= disp_range <= ok.disp_max:
        problems.append(
            f"displacement range {u.disp(disp_range)} is outside "
            f"{u.disp(ok.disp_min, 4)} to {u.disp(ok.disp_max, 4)}"
        )
    if not ok.force_min <= level <= ok.force_max:
        problems.append(
            f"force level {level:.3g} {u.force_unit} is outside "
            f"{ok.force_min:.4g} to {ok.force_max:.4g} {u.force_unit}"
        )
    if k_hat is not None and k0_nominal is not None and k0_nominal > 0 and math.isfinite(k_hat):
        ratio = abs(k_hat) / k0_nominal
        if not 1 / NOMINAL_RATIO <= ratio <= NOMINAL_RATIO:
            problems.append(
                f"k_hat = {k_hat:.4g} {u.stiffness_unit} is {ratio:.3g} times k0_nominal "
                f"= {k0_nominal:.4g} {u.stiffness_unit}"
            )
    if problems:
        return Check(
            "implausible_units",
            True,
            "; ".join(problems) + " (is a scale missing, e.g. mm to m?)",
        )
    return Check(
        "implausible_units",
        False,
        f"displacement range {u.disp(disp_range)}, force level {level:.3g} {u.force_unit}",
    )


def negative(k: float | None, *, name: str = "k_ref", units: str = "linear") -> Check:
    """Whether a stiffness ``k`` (N/m or N·m/rad; None: not estimated) is at or below 0;
    ``name`` names it in the reason (``k_ref``: the novice's own sensors)."""
    u = _units(units)
    if k is None or not math.isfinite(k):
        return Check("negative", False, f"no {name}")
    text = f"{name} = {k:.4g} {u.stiffness_unit}"
    if k <= 0:
        sensor = "the novice's force sensor f2" if name == "k_ref" else "a force sensor"
        return Check(
            "negative",
            True,
            f"{text} is not positive: is the sign of {sensor} the opposite of the model's?",
        )
    return Check("negative", False, text)
