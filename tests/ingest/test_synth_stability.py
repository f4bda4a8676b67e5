"""The linear stability test of the delayed dyad, checked against simulation and root finding."""

from __future__ import annotations

import numpy as np
import pytest

from dsest.ingest.synth.plant import DelayPlan, Divergence, DyadParams, simulate
from dsest.ingest.synth.stability import (
    LinearDyad,
    coupling_allowed,
    damping_needed,
    is_stable,
    unstable_roots,
)


def dyad(m=1.5, b=20.0, k0=60.0, delay=0.08, k=200.0) -> LinearDyad:
    return LinearDyad(m, b, m, b, k, 120.0, k0, 2 * delay)


def grows(m: float, b: float, delay: float, k0: float = 60.0, seconds: float = 40.0) -> bool:
    """Simulated answer: does the free (unforced) response from a kick grow?"""
    n = 1
    p = DyadParams(
        m1=np.full(n, m),
        b1=np.full(n, b),
        m2=np.full(n, m),
        b2=np.full(n, b),
        coulomb1=np.zeros(n),
        coulomb2=np.zeros(n),
        k=np.full(n, 200.0),
        kc=np.full(n, 120.0),
        amplitude=np.full(n, 1e-3),
        omega=20.0,
        k0=np.full(n, k0),
    )
    try:
        tr = simulate(
            p,
            DelayPlan.symmetric(np.array([delay])),
            1e-3,
            int(seconds / 1e-3),
            divergence_limit_m=10.0,
        )
    except Divergence:
        return True
    x = tr.x1(0)
    early = np.abs(x[2000:6000]).max()
    late = np.abs(x[-4000:]).max()
    assert not (1.5 < late / early < 3.0), "ambiguous: neither steady nor growing"
    return late > 3.0 * early


@pytest.mark.parametrize(
    "m,b,delay",
    [
        (3.0, 16.0, 0.08),
        (3.0, 16.0, 0.16),
        (3.0, 16.0, 0.32),
        (1.5, 10.0, 0.32),
        (1.5, 16.0, 0.16),
        (1.5, 14.0, 0.16),
        (2.5, 25.0, 0.32),
        (1.5, 20.0, 0.0),
    ],
)
def test_agrees_with_simulation(m, b, delay):
    assert is_stable(dyad(m, b, delay=delay)) == (not grows(m, b, delay))


def test_zero_delay_counts_roots_of_the_quartic():
    # without delay Δ(s) is a quartic: count its right-half-plane roots directly
    for m, b, k in ((1.5, 20.0, 200.0), (1.0, 0.5, 200.0), (2.0, 3.0, 900.0)):
        d = LinearDyad(m, b, m, b, k, 120.0, 60.0, 0.0)
        p1 = np.array([m, b, k + 120.0])
        p2 = np.array([m, b, k + 60.0])
        quartic = np.polysub(np.polymul(p1, p2), [k * k])
        rhp = int((np.roots(quartic).real > 0).sum())
        assert unstable_roots(d) == rhp


def test_unstable_cases_count_pairs_of_roots():
    assert unstable_roots(dyad(m=3.0, b=16.0, delay=0.16)) == 2
    assert unstable_roots(dyad(m=1.5, b=2.0, delay=0.32)) >= 2
    assert unstable_roots(dyad(m=1.5, b=20.0, delay=0.32)) == 0


def test_design_note_16_ns_per_m_bound_at_1_5_kg():
    # The design note: with m ≈ 1.5 kg the dyad is unstable for δ >= 80 ms when b < 16 N·s/m
    bounds = [
        damping_needed(LinearDyad(1.5, 1.0, 1.5, 1.0, 200.0, 120.0, k0, 2 * d), max_scale=100)
        for k0 in (60.0, 120.0)
        for d in (0.08, 0.16, 0.32)
    ]
    assert 14.0 < max(bounds) < 16.5


def test_damping_and_coupling_hints_are_stable_just_beyond():
    d = dyad(m=3.0, b=10.0, delay=0.32)
    assert not is_stable(d)
    factor = damping_needed(d)
    assert factor is not None and factor > 1
    assert is_stable(LinearDyad(3.0, 10 * factor, 3.0, 10 * factor, 200.0, 120.0, 60.0, 0.64))
    assert not is_stable(
        LinearDyad(3.0, 10 * factor / 1.05, 3.0, 10 * factor / 1.05, 200.0, 120.0, 60.0, 0.64)
    )
    k_ok = coupling_allowed(d)
    assert k_ok is not None and k_ok < 200.0
    assert is_stable(dyad(m=3.0, b=10.0, delay=0.32, k=k_ok))
    assert not is_stable(dyad(m=3.0, b=10.0, delay=0.32, k=k_ok * 1.05))


def test_preset_is_stable_at_every_condition_with_margin():
    from dsest.ingest.synth.preset import hman

    c = hman()
    for name in c.protocol.axes:
        a = c.axis[name]
        for k0 in c.protocol.k0:
            for delay in c.protocol.delays_s:
                d = LinearDyad(a.m1, a.b1, a.m2, a.b2, c.coupling.k, c.expert.kc, k0, 2 * delay)
                assert is_stable(d)
                # 20 % less damping must still be stable: the preset is not on the edge
                weaker = LinearDyad(
                    a.m1, 0.8 * a.b1, a.m2, 0.8 * a.b2, c.coupling.k, c.expert.kc, k0, 2 * delay
                )
                assert is_stable(weaker)
