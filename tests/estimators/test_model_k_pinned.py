"""The stiffness-only model (the default) pinned: the numbers the code gave before kb existed.

Recorded from the estimators as they were before the stiffness-and-damping model was
added (commit 76e37c7), on the exact quasi-static dyad with sensor noise: ``k_hat`` and
``k_ref`` must stay bit for bit (the default's arithmetic is not to change), the interval's
``se`` and ``r2`` to rounding.
"""

import pytest

from dsest.estimators.driver import Trial, estimate_trial
from tests.estimators.dyad import dyad

# delay_s, offsets, method, k_hat, se, k_ref, r2
PINNED = [
    (
        0.0,
        "start",
        "naive",
        60.00907158161405,
        0.006351223429236408,
        60.010223607784404,
        0.9982073675371806,
    ),
    (
        0.0,
        "start",
        "ols",
        60.01034688988555,
        0.0018400328483080223,
        60.010223607784404,
        0.9963889801736713,
    ),
    (
        0.0,
        "start",
        "nwls",
        60.009478639251476,
        0.0034656649022182418,
        60.010223607784404,
        0.9981623311985881,
    ),
    (
        0.0,
        "fit",
        "naive",
        60.007000183112154,
        0.0069682130443503585,
        60.01211399104647,
        0.9982075227176551,
    ),
    (
        0.0,
        "fit",
        "ols",
        60.00858084936737,
        0.002141410554871248,
        60.01211399104647,
        0.996389269193751,
    ),
    (
        0.0,
        "fit",
        "nwls",
        60.00769089777783,
        0.0039063712964918,
        60.01211399104647,
        0.9981624644963886,
    ),
    (
        0.16,
        "start",
        "naive",
        58.57840193980468,
        0.011476294249489845,
        60.011601350615145,
        0.6475366525591402,
    ),
    (
        0.16,
        "start",
        "ols",
        60.0103809760686,
        0.002092818894792747,
        60.011601350615145,
        0.9973252591009069,
    ),
    (
        0.16,
        "start",
        "nwls",
        60.01055278996176,
        0.003212753089291174,
        60.011601350615145,
        0.9978355231874678,
    ),
    (
        0.16,
        "fit",
        "naive",
        58.36478241418096,
        0.011903850035013156,
        60.0132599967774,
        0.6493595422780154,
    ),
    (
        0.16,
        "fit",
        "ols",
        60.00844379449286,
        0.002334439627159584,
        60.0132599967774,
        0.9973255760225165,
    ),
    (
        0.16,
        "fit",
        "nwls",
        60.00860810058418,
        0.0036138186157186774,
        60.0132599967774,
        0.9978357765735256,
    ),
]


@pytest.mark.parametrize("delay", [0.0, 0.16])
@pytest.mark.parametrize("offsets", ["start", "fit"])
def test_default_model_results_are_pinned(delay, offsets):
    s = dyad(60.0, delay_s=delay, duration_s=40.0, noise_m=1e-5, noise_n=0.05, seed=4)
    s.pop("k0_true")
    tr = Trial(trial_id="p", axis="x", delay_s=delay, k0_nominal=60.0, repeat=0, **s)
    rows = {r["method"]: r for r in estimate_trial(tr, offsets=offsets)}
    for d, off, method, k_hat, se, k_ref, r2 in PINNED:
        if (d, off) != (delay, offsets):
            continue
        row = rows[method]
        assert row["k_hat"] == k_hat, method
        assert row["k_ref"] == k_ref, method
        assert row["se"] == pytest.approx(se, rel=1e-12), method
        assert row["r2"] == pytest.approx(r2, rel=1e-12), method
