"""``--model kb`` with a logged velocity (mapping key v2, trials column v2; #24 What 3).

A device that computed its force from its own filtered, lagged velocity: with the logged
velocity the reference recovers its b (and k) exactly; differentiating the positions
misses them.
"""

from __future__ import annotations

import numpy as np

from dsest.estimators.damping import velocity_notes
from dsest.estimators.derivative import own_velocity, velocity
from dsest.estimators.driver import Trial, estimate_trial

K, B = 100.0, -2.0  # N/m, N·s/m (active damping)
RATE = 1000.0
LAG_S = 0.004


def _device_trial(logged: bool) -> Trial:
    t = np.arange(int(20 * RATE)) / RATE
    x2 = 0.02 * np.sin(2 * np.pi * 0.7 * t) + 0.01 * np.sin(2 * np.pi * 1.9 * t)
    true_v = np.gradient(x2, 1.0 / RATE)
    lagged = np.interp(t - LAG_S, t, true_v)
    alpha = 1.0 / (1.0 + RATE * 0.003)  # a first-order low pass, 3 ms
    v2 = np.empty_like(lagged)
    v2[0] = lagged[0]
    for i in range(1, len(t)):
        v2[i] = v2[i - 1] + alpha * (lagged[i] - v2[i - 1])
    f2 = -(K * x2 + B * v2)  # the device's force, from its own velocity
    x1 = x2 + 0.005 * np.sin(2 * np.pi * 0.3 * t)
    return Trial(
        trial_id="device",
        axis="x",
        delay_s=0.0,
        k0_nominal=K,
        repeat=0,
        t=t,
        x1=x1,
        f1=200.0 * (x1 - x2),
        x2_hat=x2,
        x1_tilde=x1,
        x2=x2,
        f2=f2,
        v2=v2 if logged else None,
    )


def _reference(logged: bool) -> dict[str, object]:
    rows = estimate_trial(_device_trial(logged), ("ols",), model="kb")
    return rows[0]


def test_the_logged_velocity_recovers_the_devices_damping_and_stiffness():
    row = _reference(logged=True)
    assert abs(row["b_ref"] - B) / abs(B) < 1e-9
    assert abs(row["k_ref"] - K) / K < 1e-9
    assert "reference: logged v2" in (row["note"] or "")


def test_the_differentiated_velocity_misses_them():
    row = _reference(logged=False)
    # measured: k 0.61 % low, b 0.33 % off (the lag of 7 ms in all seen as stiffness)
    assert abs(row["k_ref"] - K) / K > 0.005
    assert abs(row["b_ref"] - B) / abs(B) > 0.002
    assert row["note"] is None or "logged" not in row["note"]


def test_the_model_k_is_unchanged_by_a_logged_velocity():
    with_v = estimate_trial(_device_trial(True), ("ols", "nwls"), model="k")
    without = estimate_trial(_device_trial(False), ("ols", "nwls"), model="k")
    assert [r["k_hat"] for r in with_v] == [r["k_hat"] for r in without]
    assert [r["note"] for r in with_v] == [r["note"] for r in without]


def test_own_velocity_takes_the_logged_one_else_differentiates():
    x = np.sin(np.arange(200) / 50.0)
    logged = np.cos(np.arange(200) / 50.0)
    np.testing.assert_array_equal(own_velocity(x, logged, 0.001), logged)
    np.testing.assert_array_equal(own_velocity(x, None, 0.001), velocity(x, 0.001))
    assert own_velocity(None, logged, 0.001) is None


def test_velocity_notes_name_what_is_logged():
    trial = _device_trial(True)
    assert velocity_notes(trial) == ["reference: logged v2 (not differentiated)"]
    assert velocity_notes(_device_trial(False)) == []
    with_v1 = Trial(**{**trial.__dict__, "v1": trial.x1 * 0.0})
    assert velocity_notes(with_v1, robot=True)[-1].startswith("expert robot's own force")
    assert len(velocity_notes(with_v1, robot=False)) == 1
