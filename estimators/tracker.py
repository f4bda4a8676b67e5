"""Track one trial with several estimators at once, chunk by chunk, on a decimated grid.

:class:`TrialTracker` holds, for one trial, the state of every method's
recursive (or sliding-window) estimator, the trial's reference positions and
the output grid. Feeding it the whole trial in one :meth:`TrialTracker.update`
or in any number of chunks gives the same rows (to rounding): that is what lets
``dsest track --follow`` sit behind a live logger. Pure numpy: arrays in,
arrays out.

With ``model = "kb"`` every method tracks stiffness and damping together, with the
regressors of :func:`dsest.estimators.damping.fit_terms` (the damping regressor is the
delay-compensated velocity of ``x2_hat``; the reference's, the velocity of ``x2``). The
velocities are the centred Savitzky–Golay derivative of
:mod:`dsest.estimators.derivative` (no lag), computed chunk by chunk by
:class:`dsest.estimators.velocity_stream.StreamVelocity`: a sample is tracked once the
half window after it has arrived, and the last half window at :meth:`TrialTracker.finish`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from dsest.estimators.damping import KB_GRAM_COLUMNS, fit_terms
from dsest.estimators.derivative import DEFAULT_VELOCITY_WINDOW_S
from dsest.estimators.methods import MODELS, OFFSETS
from dsest.estimators.recursive import (
    DEFAULT_MIN_EXCITATION_M,
    DEGREE,
    TrackState,
    ew_track,
    ew_track_offsets,
)
from dsest.estimators.regressions import DEFAULT_EPS_M, regression_set, regression_terms
from dsest.estimators.robot import RobotDynamics, expert_own_force, novice_own_force
from dsest.estimators.velocity_stream import ACCELERATION, StreamVelocity
from dsest.estimators.window import window_track, window_track_offsets

#: A grid time is covered by a sample at most this much later (s): timestamps
#: such as 0.02 s computed two ways may differ in the last bit.
GRID_TOLERANCE_S = 1e-9


@dataclass(frozen=True)
class GridRows:
    """Estimates on the output grid for one chunk: ``K`` times, ``M`` methods.

    ``t`` (K,) output times in s; ``k_hat``, ``memory_s``, ``stale_s`` (M, K) per
    method (NaN where undefined); ``k0_true`` and ``k_ref`` (K,) in N/m, NaN when
    the trial has no ``k0_true`` or no novice sensors. With ``model = "kb"`` also
    ``b_hat`` (M, K), ``b_ref`` and ``b_true`` (K,) in N·s/m (NaN where undefined or not
    known); None for a stiffness-only track.
    """

    t: np.ndarray
    k_hat: np.ndarray
    memory_s: np.ndarray
    stale_s: np.ndarray
    k0_true: np.ndarray
    k_ref: np.ndarray
    b_hat: np.ndarray | None = None
    b_ref: np.ndarray | None = None
    b_true: np.ndarray | None = None

    @property
    def size(self) -> int:
        return int(self.t.size)


class TrialTracker:
    """The trackers of one trial (all methods, plus the novice-side reference).

    ``estimator`` is ``"ew"`` (exponential forgetting with time constant
    ``horizon_s``) or ``"window"`` (sliding window of ``horizon_s`` seconds);
    ``rate_hz`` is the output grid's rate. Signals passed to :meth:`update` are
    1-D float arrays (SI units) keyed by trials-file column: ``t, x1, f1,
    x2_hat, x1_tilde`` always, ``x2, f2`` for the reference and ``k0_true`` when
    known (each may be absent). ``offsets`` is ``start`` (the paper's form) or
    ``fit`` (the rest position and force bias fitted with k, as in ``dsest estimate``;
    ``delay_s``, the trial's one-way delay, says whether the two can be told apart).
    ``model`` is ``k`` (stiffness) or ``kb`` (stiffness and damping; the signals may
    then hold ``b_true``): kb rows lag the samples by half the velocity window
    ``velocity_window_s`` (s), and :meth:`finish` returns the trial's last rows.
    ``robot`` (kb only): the robots' own dynamics on the trial's axis, taken off the
    expert-side balance as ``dsest estimate --model kb --robot`` does
    (:mod:`dsest.estimators.robot`; it needs the velocity and acceleration of ``x1`` and
    ``x2_hat``, from the same streamed differentiator).
    """

    def __init__(
        self,
        methods: Sequence[str],
        *,
        estimator: str = "ew",
        horizon_s: float,
        rate_hz: float = 50.0,
        eps_m: float = DEFAULT_EPS_M,
        min_excitation_m: float = DEFAULT_MIN_EXCITATION_M,
        offsets: str = "start",
        delay_s: float | None = None,
        model: str = "k",
        velocity_window_s: float = DEFAULT_VELOCITY_WINDOW_S,
        robot: RobotDynamics | None = None,
    ) -> None:
        if model not in MODELS:
            raise ValueError(f"model must be one of {', '.join(MODELS)}, got {model!r}")
        if robot is not None and model != "kb":
            raise ValueError(
                "robot needs model 'kb' (the robots' dynamics are removed from its fits only)"
            )
        self.model = model
        self.robot = robot
        # kb: the differentiator (its signals set at the first chunk; built here to check
        # the window) and the samples waiting for their velocity (the last half window).
        self._velocity = StreamVelocity(("x2_hat",), velocity_window_s) if model == "kb" else None
        self._pending: dict[str, Any] = {}
        if offsets not in OFFSETS:
            raise ValueError(f"offsets must be one of {', '.join(OFFSETS)}, got {offsets!r}")
        self.offsets = offsets
        # Without delay x1_tilde = x1: the rest position and the force bias of OLS/NWLS
        # enter through one regressor, and only their combination is fitted.
        self._separate = delay_s is None or delay_s > 0
        if estimator not in ("ew", "window"):
            raise ValueError(f"estimator must be 'ew' or 'window', got {estimator!r}")
        if not horizon_s > 0:
            raise ValueError(f"horizon_s must be > 0 s, got {horizon_s!r}")
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ValueError(f"rate_hz must be a positive number, got {rate_hz!r}")
        self.methods = tuple(methods)
        self.estimator = estimator
        self.horizon_s = float(horizon_s)
        self.rate_hz = float(rate_hz)
        self.eps_m = eps_m
        self.min_excitation_m = min_excitation_m
        self._states: dict[str, TrackState | None] = {m: None for m in (*self.methods, "reference")}
        self._t0: float | None = None
        self._x2_hat_0 = math.nan
        self._x2_0 = math.nan
        self._next_k = 0
        # Outputs at the last sample so far, for grid times between two chunks.
        self._last: dict[str, tuple[float, ...]] = {}
        self._ref = False
        # The true values (k0_true, b_true) at the last sample so far.
        self._last_truth: dict[str, float] = {}
        self.samples = 0

    def _track(self, name: str, t, y, phi, w, at, extra=None, coefficients: int = 1):
        kwargs = dict(
            degree=DEGREE[name],
            min_excitation_m=self.min_excitation_m,
            at=at,
            state=self._states[name],
        )
        if extra is not None:  # offsets fitted (or kb): y = k phi + c . extra
            x = [phi, *extra]
            if self.estimator == "ew":
                track, state = ew_track_offsets(
                    t, x, y, w, tau_s=self.horizon_s, coefficients=coefficients, **kwargs
                )
            else:
                track, state = window_track_offsets(
                    t, x, y, w, window_s=self.horizon_s, coefficients=coefficients, **kwargs
                )
        elif self.estimator == "ew":
            track, state = ew_track(t, y, phi, w, tau_s=self.horizon_s, **kwargs)
        else:
            track, state = window_track(t, y, phi, w, window_s=self.horizon_s, **kwargs)
        self._states[name] = state
        return track

    def _extra(self, method: str, signals: Mapping[str, np.ndarray], n: int):
        """The offset regressors of ``method`` (None under ``start``), shape (n,) each."""
        if self.offsets == "start":
            return None
        if method in ("naive", "reference"):
            return [np.ones(n)]
        x2_hat = np.asarray(signals["x2_hat"], dtype=np.float64)
        local = np.asarray(signals["x1"], dtype=np.float64) - x2_hat
        geom = np.asarray(signals["x1_tilde"], dtype=np.float64) - x2_hat
        return [local, geom] if self._separate else [local]

    def _kb_terms(
        self,
        method: str,
        signals: Mapping[str, Any],
        velocity: np.ndarray,
        f1: np.ndarray | None = None,
        robot2: np.ndarray | None = None,
    ):
        """``(y, phi, w, extra)`` of a kb fit: ``extra`` the damping regressor first, then
        the offset regressors (under ``fit``), as :func:`dsest.estimators.damping.fit_kb`.
        ``f1`` and ``robot2``: the force with the expert robot's dynamics taken off and the
        novice robot's force (N, None without ``robot``)."""
        if method == "reference":
            z, w = fit_terms(
                "reference", f2=signals["f2"], x2=signals["x2"], v2=velocity, origin=self._x2_0
            )
        else:
            z, w = fit_terms(
                method,
                f1=signals["f1"] if f1 is None else f1,
                x1=signals["x1"],
                x2_hat=signals["x2_hat"],
                x1_tilde=signals["x1_tilde"],
                v2_hat=velocity,
                origin=self._x2_hat_0,
                eps_m=self.eps_m,
                robot2=robot2,
            )
        cols = KB_GRAM_COLUMNS[method]
        extra = [z[1]]
        if self.offsets == "fit":
            if method in ("naive", "reference"):
                extra.append(z[cols.index("one")])
            else:
                extra.append(z[cols.index("local")])
                if self._separate:
                    extra.append(z[cols.index("geom")])
        return z[cols.index("y")], z[0], w, extra

    def update(self, signals: Mapping[str, Any]) -> GridRows:
        """Add a chunk of samples (later than every sample so far); rows for the grid it covers.

        Returns the grid times ``t0 + k / rate_hz`` that fall at or before the
        chunk's last sample and were not returned before; with ``model = "kb"``, at or
        before the last sample whose velocity is known (half a window earlier). Raises
        :class:`~dsest.estimators.derivative.NonUniformSampling` (kb) when the samples
        leave a uniform time grid.
        """
        if self._velocity is None:
            return self._process(signals)
        t = np.asarray(signals["t"], dtype=np.float64)
        if t.size == 0:
            return self._empty()
        if not self._pending:
            self._ref = signals.get("x2") is not None and signals.get("f2") is not None
            own = ("x2_hat", "x1") if self.robot is not None else ()
            self._velocity = StreamVelocity(
                ("x2_hat", *own[1:], *(("x2",) if self._ref else ())),
                self._velocity.window_s,
                accelerations=own,
            )
            self._pending = {k: None if v is None else np.empty(0) for k, v in signals.items()}
        for key in self._pending:
            new = signals.get(key)
            if self._pending[key] is not None and new is not None:
                self._pending[key] = np.concatenate(
                    [self._pending[key], np.asarray(new, dtype=np.float64)]
                )
        v = self._velocity.update(t, {n: signals[n] for n in self._velocity.names})
        return self._release(v)

    def finish(self) -> GridRows:
        """The trial's last rows: with ``model = "kb"``, those of the samples held back for
        their velocity (the trial's last half window); none with ``model = "k"``."""
        if self._velocity is None or not self._pending:
            return self._empty()
        return self._release(self._velocity.finish())

    def _release(self, v: dict[str, np.ndarray]) -> GridRows:
        """Track the first pending samples, whose velocities ``v`` are now known."""
        n = v["x2_hat"].size
        if n == 0:
            return self._empty()
        chunk: dict[str, Any] = {}
        for key, arr in self._pending.items():
            if arr is None:
                chunk[key] = None
            else:
                chunk[key], self._pending[key] = arr[:n], arr[n:]
        return self._process(chunk, v)

    def _process(
        self, signals: Mapping[str, Any], velocities: Mapping[str, np.ndarray] | None = None
    ) -> GridRows:
        """Track samples (their velocities given with kb); rows for the grid they cover."""
        t = np.asarray(signals["t"], dtype=np.float64)
        n = t.size
        if n == 0:
            return self._empty()
        if self._t0 is None:
            self._t0 = float(t[0])
            self._x2_hat_0 = float(signals["x2_hat"][0])
            if signals.get("x2") is not None:
                self._x2_0 = float(signals["x2"][0])
        # Grid times covered by this chunk, and the sample that holds each.
        k_end = math.floor((t[-1] - self._t0 + GRID_TOLERANCE_S) * self.rate_hz)
        ks = np.arange(self._next_k, k_end + 1)
        grid = self._t0 + ks / self.rate_hz
        idx = np.searchsorted(t, grid + GRID_TOLERANCE_S, side="right") - 1
        self._next_k = max(self._next_k, k_end + 1)
        before = idx < 0  # between the previous chunk's last sample and this chunk's first
        at = np.unique(np.concatenate([np.maximum(idx, 0), [n - 1]]))
        pos = np.searchsorted(at, np.maximum(idx, 0))
        m = len(self.methods)
        k_hat = np.empty((m, ks.size))
        memory = np.empty((m, ks.size))
        stale = np.empty((m, ks.size))
        kb = velocities is not None
        b_hat = np.empty((m, ks.size)) if kb else None
        f1, robot2 = self._robot_forces(signals, velocities)
        if not kb:
            terms = regression_set(
                self.methods,
                f1=signals["f1"],
                x1=signals["x1"],
                x2_hat=signals["x2_hat"],
                x1_tilde=signals["x1_tilde"],
                x2_hat_0=self._x2_hat_0,
                eps_m=self.eps_m,
            )

        def held(
            name: str, terms_of: tuple[Any, Any, Any] | None, velocity: np.ndarray | None
        ) -> list[np.ndarray]:
            """One fit's values at the grid: kb (``velocity`` given) or stiffness only
            (``terms_of``: its ``(y, phi, w)``)."""
            if velocity is not None:
                y, phi, w, extra = self._kb_terms(name, signals, velocity, f1, robot2)
                track = self._track(name, t, y, phi, w, at, extra=extra, coefficients=2)
            else:
                assert terms_of is not None
                y, phi, w = terms_of
                track = self._track(name, t, y, phi, w, at, extra=self._extra(name, signals, n))
            return self._hold(name, track, pos, before)

        for i, method in enumerate(self.methods):
            values = held(
                method,
                None if kb else terms[method],
                velocities["x2_hat"] if velocities is not None else None,
            )
            k_hat[i], memory[i], stale[i] = values[:3]
            if b_hat is not None:
                b_hat[i] = values[3]
        k_ref = np.full(ks.size, np.nan)
        b_ref = np.full(ks.size, np.nan) if kb else None
        if signals.get("x2") is not None and signals.get("f2") is not None:
            reference = (
                None
                if kb
                else regression_terms(
                    "reference", f2=signals["f2"], x2=signals["x2"], x2_0=self._x2_0
                )
            )
            values = held(
                "reference", reference, velocities["x2"] if velocities is not None else None
            )
            k_ref = values[0]
            if kb:
                b_ref = values[3]
        k0_true = self._held_truth(signals, "k0_true", idx, before)
        b_true = self._held_truth(signals, "b_true", idx, before) if kb else None
        self.samples += n
        return GridRows(
            t=grid,
            k_hat=k_hat,
            memory_s=memory,
            stale_s=stale,
            k0_true=k0_true,
            k_ref=k_ref,
            b_hat=b_hat,
            b_ref=b_ref,
            b_true=b_true,
        )

    def _robot_forces(
        self, signals: Mapping[str, Any], velocities: Mapping[str, np.ndarray] | None
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """``(f1 compensated, robot2)`` in N (shape (n,)) with ``robot``: (E') and (N') of
        :mod:`dsest.estimators.robot` from the streamed derivatives; ``(None, None)``
        without."""
        if self.robot is None or velocities is None:
            return None, None
        r = self.robot
        v1, a1 = velocities["x1"], velocities["x1" + ACCELERATION]
        v2, a2 = velocities["x2_hat"], velocities["x2_hat" + ACCELERATION]
        f1 = np.asarray(signals["f1"], dtype=np.float64) - expert_own_force(v1, a1, r)
        return f1, novice_own_force(v2, a2, r)

    def _held_truth(
        self, signals: Mapping[str, Any], name: str, idx: np.ndarray, before: np.ndarray
    ) -> np.ndarray:
        """The per-sample truth ``name`` (e.g. ``k0_true``) at the grid's samples, the
        previous chunk's last value where ``before``; NaN when the trial has none."""
        values = signals.get(name)
        if values is None:
            return np.full(idx.size, np.nan)
        values = np.asarray(values, dtype=np.float64)
        out = np.where(before, self._last_truth.get(name, math.nan), values[np.maximum(idx, 0)])
        self._last_truth[name] = float(values[-1])
        return out

    def _hold(self, name, track, pos, before):
        """Values at the grid's samples; the previous chunk's last values where ``before``.

        ``[k_hat, memory_s, stale_s]``, then ``b_hat`` for a kb track."""
        arrays = [track.k_hat, track.memory_s, track.stale_s]
        if track.b_hat is not None:
            arrays.append(track.b_hat)
        last = self._last.get(name, (math.nan,) * len(arrays))
        values = []
        for j, arr in enumerate(arrays):
            v = arr[pos]
            if before.any():
                v = np.where(before, last[j], v)
            values.append(v)
        self._last[name] = tuple(float(arr[-1]) for arr in arrays)
        return values

    def _empty(self) -> GridRows:
        m = len(self.methods)
        z = np.empty(0)
        kb = self.model == "kb"
        return GridRows(
            t=z,
            k_hat=np.empty((m, 0)),
            memory_s=np.empty((m, 0)),
            stale_s=np.empty((m, 0)),
            k0_true=z,
            k_ref=z,
            b_hat=np.empty((m, 0)) if kb else None,
            b_ref=z if kb else None,
            b_true=z if kb else None,
        )
