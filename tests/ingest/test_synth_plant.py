"""The DDE stepper against independent solutions: closed form at δ = 0, method of steps otherwise.

The references here share no code with the simulator: a matrix-exponential
closed form for the undelayed linear system, and scipy's DOP853 (8th order,
adaptive) integrated interval by interval over [jτ, (j+1)τ] (the method of
steps), with the delayed states read from the previous intervals' dense output.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dsest.ingest.synth.plant import DelayPlan, Divergence, DyadParams, simulate

M1, B1, M2, B2, K, KC, A, W = 1.5, 20.0, 2.0, 24.0, 200.0, 120.0, 0.05, 0.518


def params(n: int = 1, k0=60.0, coulomb: float = 0.0, **over) -> DyadParams:
    values = dict(
        m1=M1, b1=B1, m2=M2, b2=B2, coulomb1=coulomb, coulomb2=coulomb, k=K, kc=KC, amplitude=A
    )
    values.update(over)
    arrays = {
        key: np.broadcast_to(np.asarray(v, dtype=float), (n,)).copy() for key, v in values.items()
    }
    k0 = np.full(n, float(k0)) if np.ndim(k0) == 0 else np.asarray(k0, dtype=float)
    return DyadParams(omega=W, k0=k0, **arrays)


def closed_form(t: np.ndarray, k0: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact x1, x2 at times t for δ = 0: particular (phasor) + homogeneous (eigen) solution."""
    a = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-(K + KC) / M1, -B1 / M1, K / M1, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [K / M2, 0.0, -(K + k0) / M2, -B2 / M2],
        ]
    )
    b = np.array([0.0, KC * A / M1, 0.0, 0.0])  # input sin(W t)
    # particular: z_p = Im(Z exp(iWt)), (iW - a) Z = b
    z = np.linalg.solve(1j * W * np.eye(4) - a, b)
    zp = np.imag(z[:, None] * np.exp(1j * W * t)[None, :])
    zp0 = np.imag(z)
    lam, vec = np.linalg.eig(a)
    c = np.linalg.solve(vec, -zp0)  # homogeneous part cancels z_p(0): rest at t = 0
    zh = np.real(vec @ (c[:, None] * np.exp(lam[:, None] * t[None, :])))
    sol = zp + zh
    return sol[0], sol[2]


def method_of_steps(t: np.ndarray, k0, d12: float, d21: float, duration: float):
    """Reference x1, x2 at times t: DOP853 over intervals of the shortest delay.

    ``k0`` is a number or a function of time (piecewise constant schedules must
    switch on an interval edge: the edges include the switching times below).
    """
    k0f = k0 if callable(k0) else (lambda s: k0)
    tau = min(d12, d21)
    edges = list(np.arange(0.0, duration, tau)) + [duration]
    breaks = getattr(k0, "breaks", [])
    edges = sorted(set(edges) | {b for b in breaks if 0 < b < duration})
    pieces: list = []

    def past(s: float, index: int) -> float:
        if s <= 0:
            return 0.0
        for lo, hi, sol in reversed(pieces):
            if lo - 1e-12 <= s <= hi + 1e-12:
                return float(sol.sol(s)[index])
        raise AssertionError(f"no history at {s}")

    z = np.zeros(4)
    out1 = np.full(t.shape, np.nan)
    out2 = np.full(t.shape, np.nan)
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):

        def rhs(s, y):
            x1, v1, x2, v2 = y
            a1 = (K * (past(s - d21, 2) - x1) + KC * (A * np.sin(W * s) - x1) - B1 * v1) / M1
            a2 = (K * (past(s - d12, 0) - x2) - k0f(s) * x2 - B2 * v2) / M2
            return [v1, a1, v2, a2]

        sol = solve_ivp(
            rhs, (lo, hi), z, method="DOP853", rtol=1e-12, atol=1e-15, dense_output=True
        )
        assert sol.success
        pieces.append((lo, hi, sol))
        inside = (t >= lo) & (t <= hi)
        values = sol.sol(t[inside])
        out1[inside], out2[inside] = values[0], values[2]
        z = sol.y[:, -1]
    assert np.isfinite(out1).all() and np.isfinite(out2).all()
    return out1, out2


def stepped(delay12: float, delay21: float, step: float, duration: float, record: float, k0=60.0):
    n = int(round(duration / step))
    r = int(round(record / step))
    tr = simulate(
        params(k0=k0), DelayPlan(np.array([delay12]), np.array([delay21])), step, n, record_every=r
    )
    return tr.x1(0), tr.x2(0)


DURATION = 6.0


@pytest.fixture(scope="module")
def refs():
    cache: dict = {}

    def get(d12: float, d21: float):
        if (d12, d21) not in cache:
            t = np.arange(0.0, DURATION + 1e-9, 0.004)
            cache[(d12, d21)] = (t, *method_of_steps(t, 60.0, d12, d21, DURATION))
        return cache[(d12, d21)]

    return get


def test_closed_form_reference_satisfies_the_ode():
    # the independent δ = 0 reference itself: starts at rest and obeys the equations
    t = np.linspace(0, 3, 30001)
    x1, x2 = closed_form(t, 60.0)
    assert abs(x1[0]) < 1e-15 and abs(x2[0]) < 1e-15
    dt = t[1] - t[0]
    v1, a1 = np.gradient(x1, dt), np.gradient(np.gradient(x1, dt), dt)
    resid = M1 * a1 + B1 * v1 - K * (x2 - x1) - KC * (A * np.sin(W * t) - x1)
    assert np.abs(resid[5:-5]).max() < 1e-4


def test_zero_delay_matches_the_closed_form_within_1e_6_m():
    x1, x2 = stepped(0.0, 0.0, 1e-3, 20.0, 1e-3)
    t = np.arange(x1.shape[0]) * 1e-3
    r1, r2 = closed_form(t, 60.0)
    err = max(np.abs(x1 - r1).max(), np.abs(x2 - r2).max())
    assert err < 1e-6
    assert err > 0  # a real comparison, not the same numbers
    assert np.abs(r1).max() > 0.01  # and a real motion


@pytest.mark.parametrize("delay", [0.08, 0.32, 0.0803])
def test_delayed_matches_method_of_steps_within_1e_6_m(refs, delay):
    t, r1, r2 = refs(delay, delay)
    x1, x2 = stepped(delay, delay, 1e-3, DURATION, 0.004)
    err = max(np.abs(x1 - r1).max(), np.abs(x2 - r2).max())
    assert err < 1e-6, err


def test_asymmetric_delays_match_method_of_steps(refs):
    t, r1, r2 = refs(0.05, 0.15)
    x1, x2 = stepped(0.05, 0.15, 1e-3, DURATION, 0.004)
    assert max(np.abs(x1 - r1).max(), np.abs(x2 - r2).max()) < 1e-6
    # The expert only feels the round trip (X1 = G1 F / (1 - k² G1 G2 e^{-s(d12+d21)})),
    # so swapping the directions leaves x1 alone and shifts x2.
    y1, y2 = stepped(0.15, 0.05, 1e-3, DURATION, 0.004)
    assert np.abs(y1 - x1).max() < 1e-9
    assert np.abs(y2 - x2).max() > 1e-4


@pytest.mark.parametrize("delay", [0.08, 0.0803])
def test_second_order_convergence(refs, delay):
    # 0.0803 s is a fractional number of steps at every h below (interpolated history)
    t, r1, r2 = refs(delay, delay)
    errors = []
    for h in (4e-3, 2e-3, 1e-3):
        x1, x2 = stepped(delay, delay, h, DURATION, 0.004)
        errors.append(max(np.abs(x1 - r1).max(), np.abs(x2 - r2).max()))
    ratios = [errors[i] / errors[i + 1] for i in range(len(errors) - 1)]
    assert all(3.6 < q < 4.4 for q in ratios), (errors, ratios)


def _schedule_case(k0f, breaks=()):
    h, duration = 1e-3, 6.0
    n = int(round(duration / h))
    schedule = np.array([k0f(j * h) for j in range(n)])[:, None]
    tr = simulate(params(k0=schedule), DelayPlan.symmetric(np.array([0.1])), h, n, record_every=4)
    k0f.breaks = list(breaks)
    t = np.arange(0.0, duration + 1e-9, 0.004)
    r1, r2 = method_of_steps(t, k0f, 0.1, 0.1, duration)
    return max(np.abs(tr.x1(0) - r1).max(), np.abs(tr.x2(0) - r2).max())


def test_smooth_k0_schedule_matches_the_reference_within_1e_6_m():
    def ramp(s):  # 60 -> 120 N/m over about a second around t = 3 s
        return 90.0 + 30.0 * np.tanh((s - 3.0) / 0.3)

    assert _schedule_case(ramp) < 1e-6


def test_step_in_k0_is_first_order_at_the_jump_and_bounded():
    # k0 jumps 60 -> 120 N/m at t = 3 s, on a grid point: the step uses the new
    # value over the whole interval, a local O(h) error that the damping absorbs.
    def step(s):
        return 60.0 if s < 3.0 else 120.0

    assert _schedule_case(step, breaks=[3.0]) < 5e-5


def test_constant_schedule_equals_the_scalar_stiffness():
    n = 6000
    constant = simulate(
        params(k0=np.full((n, 1), 60.0)), DelayPlan.symmetric(np.array([0.1])), 1e-3, n
    )
    scalar = simulate(params(k0=60.0), DelayPlan.symmetric(np.array([0.1])), 1e-3, n)
    np.testing.assert_allclose(constant.x, scalar.x, rtol=0, atol=1e-15)


def test_a_trial_does_not_depend_on_its_batch():
    delays = np.array([0.0, 0.08, 0.0805, 0.32])
    p = params(n=4, k0=[60.0, 120.0, 60.0, 120.0], coulomb=0.1)
    together = simulate(p, DelayPlan.symmetric(delays), 1e-3, 5000)
    for i in range(4):
        alone = simulate(
            params(k0=[p.k0[i]], coulomb=0.1), DelayPlan.symmetric(delays[i : i + 1]), 1e-3, 5000
        )
        assert np.array_equal(alone.x1(0), together.x1(i))
        assert np.array_equal(alone.x2(0), together.x2(i))


def test_records_are_the_fine_steps_decimated():
    d = DelayPlan.symmetric(np.array([0.0803]))
    fine = simulate(params(coulomb=0.05), d, 5e-4, 4000, record_every=1)
    coarse = simulate(params(coulomb=0.05), d, 5e-4, 4000, record_every=8, block=100)
    assert coarse.x.shape == (2, 501)
    np.testing.assert_array_equal(coarse.x, fine.x[:, ::8])


def test_block_size_does_not_change_the_result():
    d = DelayPlan.symmetric(np.array([0.32]))
    a = simulate(params(coulomb=0.05), d, 1e-3, 3000, block=1024)
    b = simulate(params(coulomb=0.05), d, 1e-3, 3000, block=37)
    np.testing.assert_array_equal(a.x, b.x)


def test_friction_larger_than_every_force_keeps_the_robots_still():
    # Coulomb friction with stiction: the expert's controller can push at most
    # kc A = 6 N; 10 N of friction never lets either robot slip.
    tr = simulate(params(coulomb=10.0), DelayPlan.symmetric(np.array([0.08])), 1e-3, 3000)
    assert np.abs(tr.x).max() == 0.0


def test_friction_makes_the_novice_dwell_at_turnarounds():
    # With friction, the novice sticks for a while at each reversal of the motion:
    # its velocity is exactly zero on a run of consecutive steps.
    tr = simulate(params(coulomb=0.3), DelayPlan.symmetric(np.array([0.0])), 1e-3, 20000)
    v = np.diff(tr.x2(0))
    still = v == 0.0
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, still.astype(int), 0])))[::2]
    assert still[2000:].any() and runs.max() > 50
    # and without friction it never stops exactly
    free = simulate(params(), DelayPlan.symmetric(np.array([0.0])), 1e-3, 20000)
    assert not (np.diff(free.x2(0))[2000:] == 0.0).any()


def test_friction_converges_to_first_order_or_better():
    d = DelayPlan.symmetric(np.array([0.08]))
    fine = simulate(params(coulomb=0.1), d, 1.25e-4, 48000, record_every=32).x
    errs = []
    for h, r in ((2e-3, 2), (1e-3, 4), (5e-4, 8)):
        x = simulate(params(coulomb=0.1), d, h, int(round(6.0 / h)), record_every=r).x
        errs.append(np.abs(x - fine).max())
    assert errs[0] > errs[1] > errs[2]
    assert errs[0] / errs[2] > 3.0  # at least first order over two halvings


def test_unstable_dyad_raises_divergence_not_inf():
    # m = 3 kg, b = 5 N·s/m at 160 ms: far below the ~20 N·s/m this needs
    p = params(m1=3.0, m2=3.0, b1=5.0, b2=5.0)
    with pytest.raises(Divergence) as info:
        simulate(p, DelayPlan.symmetric(np.array([0.16])), 1e-3, 200_000, divergence_limit_m=1.0)
    assert list(info.value.trials) == [0]
    assert info.value.time_s < 200.0


def test_divergence_names_only_the_unstable_trials():
    p = params(
        n=3, m1=[3.0, 3.0, 3.0], m2=[3.0, 3.0, 3.0], b1=[5.0, 30.0, 30.0], b2=[5.0, 30.0, 30.0]
    )
    with pytest.raises(Divergence) as info:
        simulate(p, DelayPlan.symmetric(np.array([0.16, 0.16, 0.0])), 1e-3, 200_000)
    assert list(info.value.trials) == [0]


def test_inputs_are_checked():
    with pytest.raises(ValueError):
        simulate(params(), DelayPlan.symmetric(np.array([0.0])), 1e-3, 10, record_every=0)
    with pytest.raises(ValueError):
        simulate(params(k0=np.full((5, 1), 60.0)), DelayPlan.symmetric(np.array([0.0])), 1e-3, 10)
