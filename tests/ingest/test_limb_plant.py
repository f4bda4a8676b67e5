"""The limb-held novice in the DDE stepper against an independent solution.

The reference shares no code with the simulator: scipy's DOP853 (8th order, adaptive)
integrates the dyad with the limb interval by interval (the method of steps, intervals no
longer than the shortest delay, the coupling's or the reflex's), reading the delayed
positions and the reflex's delayed velocity from the previous intervals' dense output, as
tests/ingest/test_synth_plant.py does for the robot novice. Its handle–limb force is the
limb's force minus the limb's inertia, from the solution's own acceleration.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dsest.ingest.synth.plant import DelayPlan, DyadParams, LimbParams, simulate

M1, B1, M2, B2, K, KC, A, W = 1.5, 20.0, 1.5, 20.0, 200.0, 120.0, 0.05, 3.0
#: limb: mass, damping, stiffness, stiffening, reflex gain, threshold, tremor amplitude, Hz
ML, BL, KL, SL, G, TH, TA, TF = 1.5, 10.0, 200.0, 500.0, 30.0, 0.01, 0.05, 8.0
DURATION, RECORD = 2.0, 0.004


def limb_force(s: float, x: float, v_delayed: float, reflex: bool) -> float:
    """The limb's force on the handle besides its viscosity and inertia, N."""
    soft = np.sign(v_delayed) * max(abs(v_delayed) - TH, 0.0) if reflex else 0.0
    return -KL * x * (1.0 + SL * x * x) - G * soft + TA * np.sin(2 * np.pi * TF * s)


def reference(delay: float, reflex_delay: float, reflex: bool):
    """x1, x2 and f2 at the record times by the method of steps with DOP853."""
    t = np.arange(0.0, DURATION + 1e-9, RECORD)
    tau = min(delay, reflex_delay)
    edges = list(np.arange(0.0, DURATION, tau)) + [DURATION]
    pieces: list = []

    def past(s: float, index: int) -> float:
        if s <= 0:
            return 0.0
        for lo, hi, sol in reversed(pieces):
            if lo - 1e-12 <= s <= hi + 1e-12:
                return float(sol.sol(s)[index])
        raise AssertionError(f"no history at {s}")

    def rhs(s, y):
        x1, v1, x2, v2 = y
        a1 = (K * (past(s - delay, 2) - x1) + KC * (A * np.sin(W * s) - x1) - B1 * v1) / M1
        f = limb_force(s, x2, past(s - reflex_delay, 3), reflex)
        a2 = (K * (past(s - delay, 0) - x2) - B2 * v2 - BL * v2 + f) / (M2 + ML)
        return [v1, a1, v2, a2]

    z = np.zeros(4)
    out = np.full((3, t.size), np.nan)
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sol = solve_ivp(
            rhs, (lo, hi), z, method="DOP853", rtol=1e-11, atol=1e-14, dense_output=True
        )
        assert sol.success
        pieces.append((lo, hi, sol))
        inside = np.flatnonzero((t >= lo) & (t <= hi))
        for i in inside:
            y = sol.sol(t[i])
            a2 = rhs(t[i], y)[3]
            out[:, i] = (
                y[0],
                y[2],
                limb_force(t[i], y[2], past(t[i] - reflex_delay, 3), reflex) - BL * y[3] - ML * a2,
            )
        z = sol.y[:, -1]
    assert np.isfinite(out).all()
    return out


def stepped(h: float, delay: float, reflex_delay: float, reflex: bool):
    n = int(round(DURATION / h))
    one = {
        key: np.array([v])
        for key, v in dict(
            m1=M1, b1=B1, m2=M2, b2=B2, coulomb1=0.0, coulomb2=0.0, k=K, kc=KC, amplitude=A
        ).items()
    }
    params = DyadParams(omega=W, k0=np.array([KL]), **one)
    limb = LimbParams(
        mass=np.array([ML]),
        damping=np.array([BL]),
        stiffening=np.array([SL]),
        reflex_gain=np.array([G if reflex else 0.0]),
        reflex_threshold=np.array([TH]),
        reflex_delay_s=np.array([reflex_delay]),
        tremor_amplitude=np.array([TA]),
        tremor_omega=np.array([2 * np.pi * TF]),
    )
    tr = simulate(
        params,
        DelayPlan.symmetric(np.array([delay])),
        h,
        n,
        record_every=int(round(RECORD / h)),
        limb=limb,
    )
    assert tr.f2 is not None
    return tr.x1(0), tr.x2(0), tr.f2[0]


@pytest.fixture(scope="module")
def refs():
    cache: dict = {}

    def get(delay: float, reflex_delay: float, reflex: bool = True):
        key = (delay, reflex_delay, reflex)
        if key not in cache:
            cache[key] = reference(*key)
        return cache[key]

    return get


@pytest.mark.parametrize("delay,reflex_delay", [(0.08, 0.05), (0.0803, 0.0503)])
def test_limb_matches_method_of_steps_within_1e_6_m(refs, delay, reflex_delay):
    r1, r2, rf = refs(delay, reflex_delay)
    x1, x2, f2 = stepped(1e-3, delay, reflex_delay, True)
    err = max(np.abs(x1 - r1).max(), np.abs(x2 - r2).max())
    assert 0 < err < 1e-6, err
    # a real limb: it moved, and the reflex, the stiffening and the tremor all act
    assert np.abs(r2).max() > 0.005 and np.abs(rf).max() > 1.0
    # the handle force: within 2e-5 N of about 2 N
    assert np.abs(f2 - rf[:-1]).max() < 2e-5


def test_reflex_changes_the_motion(refs):
    # the comparison above would pass with a missing reflex only if the reflex did nothing
    on, off = refs(0.08, 0.05, True), refs(0.08, 0.05, False)
    assert np.abs(on[1] - off[1]).max() > 1e-4
    x1, x2, _ = stepped(1e-3, 0.08, 0.05, False)
    assert np.abs(x2 - off[1]).max() < 1e-6


@pytest.mark.parametrize("reflex_delay", [0.05, 0.0503])
def test_second_order_convergence(refs, reflex_delay):
    # 0.0503 s is a fractional number of steps at every h below (interpolated reflex read)
    r1, r2, rf = refs(0.08, reflex_delay)
    errors, force_errors = [], []
    for h in (4e-3, 2e-3, 1e-3):
        x1, x2, f2 = stepped(h, 0.08, reflex_delay, True)
        errors.append(max(np.abs(x1 - r1).max(), np.abs(x2 - r2).max()))
        force_errors.append(np.abs(f2 - rf[:-1]).max())
    for e in (errors, force_errors):
        ratios = [e[i] / e[i + 1] for i in range(len(e) - 1)]
        assert all(3.3 < q < 4.7 for q in ratios), (e, ratios)


def test_f2_is_the_force_the_robot_feels():
    # m2 a + b2 v = k (x1(t - δ) - x2) + f2 at every step, with the scheme's own a and v
    h, delay = 1e-3, 0.08
    n = int(round(DURATION / h))
    one = {
        key: np.array([v])
        for key, v in dict(
            m1=M1, b1=B1, m2=M2, b2=B2, coulomb1=0.0, coulomb2=0.0, k=K, kc=KC, amplitude=A
        ).items()
    }
    limb = LimbParams(
        mass=np.array([ML]),
        damping=np.array([BL]),
        stiffening=np.array([SL]),
        reflex_gain=np.array([G]),
        reflex_threshold=np.array([TH]),
        reflex_delay_s=np.array([0.05]),
        tremor_amplitude=np.array([TA]),
        tremor_omega=np.array([2 * np.pi * TF]),
    )
    tr = simulate(
        DyadParams(omega=W, k0=np.array([KL]), **one),
        DelayPlan.symmetric(np.array([delay])),
        h,
        n,
        limb=limb,
    )
    x1, x2, f2 = tr.x1(0), tr.x2(0), tr.f2[0]
    j = np.arange(1, n - 1)
    a = (x2[j + 1] - 2 * x2[j] + x2[j - 1]) / h**2
    v = (x2[j + 1] - x2[j - 1]) / (2 * h)
    lag = int(round(delay / h))
    x1_delayed = np.where(j - lag >= 0, x1[np.maximum(j - lag, 0)], 0.0)
    residual = M2 * a + B2 * v - K * (x1_delayed - x2[j]) - f2[j]
    assert np.abs(residual).max() < 1e-9 * np.abs(f2).max()
