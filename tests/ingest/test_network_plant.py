"""The plant coupled through held packets (SourcePlan) against a plain-Python stepper."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dsest.ingest.synth.channel import packet_link
from dsest.ingest.synth.plant import DelayPlan, DyadParams, SourcePlan, simulate

M1, B1, M2, B2, K, KC, A, W = 1.5, 20.0, 2.0, 24.0, 200.0, 120.0, 0.05, 0.518


def _params(n: int, k0: float, fc: float) -> DyadParams:
    full = lambda v: np.full(n, float(v))  # noqa: E731
    return DyadParams(
        m1=full(M1),
        b1=full(B1),
        m2=full(M2),
        b2=full(B2),
        coulomb1=full(fc),
        coulomb2=full(fc),
        k=full(K),
        kc=full(KC),
        amplitude=full(A),
        omega=W,
        k0=full(k0),
    )


def _reference(src_expert, src_novice, k0, fc, h, n_steps):
    """The scheme of dsest.ingest.synth.plant in plain Python, reading the full history.

    ``src_expert[j]``: the step of x2 the expert holds at step j (-1: rest, 0 m);
    ``src_novice[j]``: the step of x1 the novice holds.
    """
    den1, den2 = 1 + h * B1 / (2 * M1), 1 + h * B2 / (2 * M2)
    keep1, keep2 = (1 - h * B1 / (2 * M1)) / den1, (1 - h * B2 / (2 * M2)) / den2
    s1, s2 = h * h / (M1 * den1), h * h / (M2 * den2)
    c1, c2 = s1 * fc, s2 * fc
    x1, x2 = [0.0] * (n_steps + 1), [0.0] * (n_steps + 1)
    u1 = u2 = 0.0
    for j in range(n_steps):
        d2 = x2[src_expert[j]] if src_expert[j] >= 0 else 0.0
        d1 = x1[src_novice[j]] if src_novice[j] >= 0 else 0.0
        u1 = keep1 * u1 + s1 * (K * (d2 - x1[j]) + KC * (A * math.sin(W * h * j) - x1[j]))
        u2 = keep2 * u2 + s2 * (K * (d1 - x2[j]) - k0 * x2[j])
        u1 -= min(max(u1, -c1), c1)
        u2 -= min(max(u2, -c2), c2)
        x1[j + 1] = x1[j] + u1
        x2[j + 1] = x2[j] + u2
    return np.array(x1), np.array(x2)


@pytest.mark.parametrize("fc", [0.0, 0.05])
def test_held_packet_coupling_matches_a_plain_python_stepper(fc):
    h, n_steps = 1e-3, 6000
    rng = np.random.default_rng(11)
    links = [
        (
            packet_link(rng, n_steps, h, p, 0.16, 0.03, 0.2, loss_model="gilbert-elliott"),
            packet_link(rng, n_steps, h, p, 0.1, 0.02, 0.05),
        )
        for p in (1, 5)
    ]
    n = len(links)
    source = np.empty((n_steps, 2 * n), dtype=np.int32)
    for i, (l12, l21) in enumerate(links):
        source[:, i] = l21.source
        source[:, n + i] = l12.source
    traj = simulate(_params(n, 60.0, fc), SourcePlan(source), h, n_steps, block=700)
    for i, (l12, l21) in enumerate(links):
        x1, x2 = _reference(l21.source, l12.source, 60.0, fc, h, n_steps)
        np.testing.assert_allclose(traj.x1(i), x1, rtol=0, atol=1e-12)
        np.testing.assert_allclose(traj.x2(i), x2, rtol=0, atol=1e-12)
        assert np.abs(x1).max() > 0.01  # the robots moved


def test_constant_source_plan_is_the_whole_step_delay_plan_bit_for_bit():
    h, n_steps, lag = 1e-3, 3000, 160
    j = np.arange(n_steps)
    src = np.where(j >= lag, j - lag, -1)
    source = np.stack([src, src], axis=1).astype(np.int32)
    a = simulate(_params(1, 120.0, 0.03), SourcePlan(source), h, n_steps)
    b = simulate(_params(1, 120.0, 0.03), DelayPlan.symmetric(np.array([lag * h])), h, n_steps)
    np.testing.assert_array_equal(a.x, b.x)


def test_source_plan_shape_is_checked():
    with pytest.raises(ValueError, match="source plan has shape"):
        simulate(_params(1, 60.0, 0.0), SourcePlan(np.zeros((10, 2), dtype=np.int32)), 1e-3, 11)
