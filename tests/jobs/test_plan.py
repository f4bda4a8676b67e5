"""``dsest.jobs.plan``: the power curve by simulation reproduces a case worked out exactly
(separated groups: the exact rank-sum test's smallest p-value 2 / C(2n, n)) and a case
brute-forced with scipy on normal draws of the simulated estimates' own spread; the
estimates do not depend on how the trials are split into tasks."""

import math

import numpy as np
import polars as pl
import pytest
from scipy.stats import mannwhitneyu

from dsest.engine import EngineSpec
from dsest.errors import ConfigError, InputError
from dsest.ingest.synth import config as synth_config
from dsest.jobs.context import JobContext
from dsest.jobs.plan import ESTIMATES, POWER_CSV, PlanSpec, fit_trials, plan, tasks_of

#: Short trials (4 s at 100 Hz): about 2 ms per trial in batches.
BASE = synth_config.validate(
    synth_config.merge(synth_config.load(), {"duration_s": 4.0, "sample_rate_hz": 100.0})
)


def test_a_large_change_is_detected_exactly_from_4_repeats(tmp_path):
    """60 -> 72 N/m at 160 ms: NWLS's k_hat spread (about 2 N/m) is far below the change, so
    every experiment's groups are separated: U = 0 and p = 2 / C(2n, n) = 1/3, 0.1, 0.029
    for n = 2, 3, 4: power 0, 0, then 1 at alpha 0.05."""
    spec = PlanSpec(
        k_from=60.0, k_to=72.0, delay_s=0.16, repeats=(2, 3, 4, 5), experiments=30, base=BASE
    )
    outcome = plan(spec, tmp_path / "plan", JobContext("test"))
    powers = [p.power for p in outcome.points[4.0]]
    assert powers == [1.0 if 2 / math.comb(2 * n, n) < 0.05 else 0.0 for n in (2, 3, 4, 5)]
    assert outcome.smallest[4.0] == 4
    table = pl.read_csv(tmp_path / "plan" / POWER_CSV)
    assert table["repeats"].to_list() == [2, 3, 4, 5]
    assert table["detected"].to_list() == [0, 0, 30, 30]
    # the Clopper-Pearson interval of 30/30: [0.025^(1/30), 1]
    assert table["power_low"][2] == pytest.approx(0.025 ** (1 / 30), rel=1e-9)
    estimates = pl.read_parquet(tmp_path / "plan" / ESTIMATES)
    assert estimates.height == 2 * 30 * 5
    assert {"power.md", "power.png"} <= {p.name for p in (tmp_path / "plan").iterdir()}


def test_a_small_change_matches_scipy_on_normal_draws_within_monte_carlo_error(tmp_path):
    """60 -> 62 N/m: the groups overlap. The power the plan finds at n = 5 and 8 agrees with
    the power of scipy's exact Mann-Whitney test on normal draws with the simulated
    estimates' own means and spreads (k_hat is close to normal: a 3 % log-normal spread of
    the realised stiffness and sensor noise), within four standard errors."""
    experiments = 120
    spec = PlanSpec(
        k_from=60.0, k_to=62.0, delay_s=0.16, repeats=(5, 8), experiments=experiments, base=BASE
    )
    outcome = plan(spec, tmp_path / "plan", JobContext("test"), EngineSpec(jobs=2))
    k = pl.read_parquet(tmp_path / "plan" / ESTIMATES)
    a = k.filter(pl.col("k0_nominal") == 60.0)["k_hat"].to_numpy()
    b = k.filter(pl.col("k0_nominal") == 62.0)["k_hat"].to_numpy()
    assert 0.3 < (b.mean() - a.mean()) / np.sqrt((a.var() + b.var()) / 2) < 3  # overlapping
    rng = np.random.default_rng(11)
    draws = 800
    for point in outcome.points[4.0]:
        n = point.n
        hits = sum(
            mannwhitneyu(
                rng.normal(a.mean(), a.std(ddof=1), n),
                rng.normal(b.mean(), b.std(ddof=1), n),
                alternative="two-sided",
                method="exact",
            ).pvalue
            < 0.05
            for _ in range(draws)
        )
        reference = hits / draws
        sd = math.sqrt(reference * (1 - reference) * (1 / experiments + 1 / draws))
        assert abs(point.power - reference) <= 4 * max(sd, 0.01), (n, point, reference)
        assert 0.02 < point.power < 0.98  # a case that tests something


def test_estimates_do_not_depend_on_the_tasks():
    spec = PlanSpec(k_from=60.0, k_to=66.0, delay_s=0.08, repeats=(2, 3), experiments=12, base=BASE)
    config = spec.protocol_config(4.0)
    one = tasks_of(spec, config, workers=1)
    many = tasks_of(spec, config, workers=3)
    assert len(one) == 1 and len(many) == 1  # 72 trials: below MIN_TASK_TRIALS in one task
    # split by hand into one task per experiment: the same estimates, trial by trial
    from dataclasses import replace

    whole = sorted(fit_trials(one[0]))
    split = sorted(
        r
        for e in range(12)
        for r in fit_trials(
            replace(one[0], specs=tuple(s for s in one[0].specs if s.repeat // 3 == e))
        )
    )
    assert whole == split and len(whole) == 72


@pytest.mark.parametrize(
    "kwargs, key",
    [
        ({"k_to": 60.0}, "k_to"),
        ({"target": 1.2}, "target"),
        ({"repeats": (2, 2)}, "repeats"),
        ({"method": "lsq"}, "methods"),
        ({"experiments": 1}, "experiments"),
    ],
)
def test_bad_plans_name_the_parameter(kwargs, key):
    with pytest.raises(ConfigError) as err:
        PlanSpec(**{"k_from": 60.0, "k_to": 72.0, "delay_s": 0.16, "base": BASE, **kwargs})
    assert err.value.key == key


def test_an_unstable_protocol_is_refused_before_any_work(tmp_path):
    unstable = synth_config.validate(
        synth_config.merge(BASE, {"axis": {"x": {"b1": 0.0, "b2": 0.0}}})
    )
    spec = PlanSpec(
        k_from=60.0, k_to=72.0, delay_s=0.32, repeats=(2,), experiments=2, base=unstable
    )
    with pytest.raises(InputError, match="unstable"):
        plan(spec, tmp_path / "plan", JobContext("test"))
    assert not (tmp_path / "plan").exists()


# -- size guards: the plan's trials counted before any is built -----------------------------


@pytest.fixture
def memory_16gib(monkeypatch):
    """The guards see 16 GiB available, whatever the machine has now."""
    from dsest.ingest import guards

    monkeypatch.setattr(guards, "available_memory", lambda: 16 << 30)


PRESET = synth_config.load()  # 60 s trials at 1 kHz


@pytest.mark.parametrize(
    "size, key, start, fit",
    [
        (
            {"counts": 999_999_999, "n_max": 10**9},
            "repeats",
            "the plan (1 trial length x 2 stiffnesses x 200 experiments x 1,000,000,000 repeats = "
            "400,000,000,000 trials of up to 60,000 samples, 999,999,999 repeat counts to test) "
            "would need ",
            "repeats fit at 200 experiments",
        ),
        (
            {"counts": 19, "n_max": 20, "experiments": 10**9},
            "experiments",
            "the plan (1 trial length x 2 stiffnesses x 1,000,000,000 experiments x 20 repeats = "
            "40,000,000,000 trials",
            "experiments fit at 20 repeats",
        ),
        (
            {"counts": 19, "n_max": 20, "durations_s": (10.0, 1e7)},
            "durations_s",
            "a trial of 10,000,000,000 samples would need ",
            "shorten the trials",
        ),
    ],
)
def test_a_plan_too_big_for_the_memory_is_refused_before_anything_exists(
    memory_16gib, size, key, start, fit
):
    import time

    from dsest.jobs.plan import check_size

    args = {"experiments": 200, "durations_s": (), "base": PRESET, **size}
    begin = time.monotonic()
    with pytest.raises(ConfigError) as err:
        check_size(**args)
    assert time.monotonic() - begin < 2.0
    assert err.value.key == key
    assert err.value.problem.startswith(start) and "16 GiB is available" in err.value.problem
    assert err.value.problem.endswith(fit) or fit in err.value.problem
    if key == "repeats":  # what it says fits, fits
        most = int(err.value.problem.split("at most about ")[1].split()[0].replace(",", ""))
        assert 5_000 < most < 50_000
        check_size(**{**args, "counts": 1, "n_max": most // 2})


def test_a_plan_that_would_take_too_long_is_refused_with_the_estimate(monkeypatch):
    from dsest.ingest import guards
    from dsest.jobs.plan import check_size

    monkeypatch.setattr(guards, "available_memory", lambda: 1 << 42)
    args = {"counts": 1, "n_max": 600_000, "experiments": 200, "durations_s": (), "base": PRESET}
    with pytest.raises(ConfigError) as err:
        check_size(**args)
    assert err.value.key == "repeats"
    assert " days on 1 worker, more than the 30 days a run may take; at most about " in (
        err.value.problem
    )
    assert err.value.problem.endswith(
        "repeats fit in that time at 200 experiments (or run on more workers: --jobs, --scheduler)"
    )
    check_size(**args, engine=EngineSpec(jobs=4))  # 4 workers: a week
    check_size(counts=19, n_max=20, experiments=200, durations_s=(), base=PRESET)  # default


def test_plan_checks_its_size_before_any_work(monkeypatch, tmp_path):
    from dsest import engine

    monkeypatch.setattr(engine, "MAX_RUN_S", 0.01, raising=False)
    spec = PlanSpec(k_from=60.0, k_to=72.0, delay_s=0.16, repeats=(2, 3), experiments=2, base=BASE)
    with pytest.raises(ConfigError, match="more than the 0.01 s a run may take") as err:
        plan(spec, tmp_path / "plan", JobContext("test"))
    assert err.value.key == "repeats"
    assert list(tmp_path.iterdir()) == []
