"""Coverage of the intervals of ``dsest estimate``: repeats that differ only in sensor noise.

For each case, delay, offsets mode and method, simulate R repeats of one trial that
differ only in their sensor noise, estimate each with its 95 % interval, and print

* the coverage: the fraction of repeats whose interval contains the mean k̂ of all
  R repeats (the target of an interval that measures what the noise does);
* ``se/sd``: the mean reported se over the empirical sd of k̂ across the repeats
  (1 = the intervals have the right width on average).

Cases:

* ``exact``: the quasi-static dyad (``tests/estimators/dyad.py``: the estimators'
  own model solved exactly, no inertia, damping or friction) with white noise on
  forces (0.05 N) and positions (10 µm). The delay-compensated fits (OLS, NWLS)
  are exact at every delay and naive at 0 ms; naive with delay is a misfit.
* ``hman``: the simulator's H-MAN preset (inertia, damping, friction, 0.05 N force
  noise, 10 µm encoder quantisation) with the trial-to-trial spread of k0 and
  friction turned off, so that repeats differ only in their sensor noise.

    python bench/coverage.py [--repeats 200] [--duration 60] [--markdown]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dsest.estimators.driver import estimate_trial
from dsest.estimators.methods import METHODS, OFFSETS
from dsest.ingest.synth.options import config_from_options
from dsest.jobs.estimate import trial_from_table
from dsest.jobs.synth import iter_synth_trials
from tests.estimators.dyad import dyad_trial

DELAYS = (0.0, 0.16)


def exact_trials(delay: float, repeats: int, duration: float):
    for r in range(repeats):
        table = dyad_trial(
            f"exact-{r}",
            delay_s=delay,
            k0=60.0,
            repeat=r,
            duration_s=duration,
            noise_m=1e-5,
            noise_n=0.05,
            seed=1000 + r,
        )
        yield trial_from_table(table, "<exact>")


def hman_trials(delay: float, repeats: int, duration: float):
    config = config_from_options(
        axes="x",
        k0="60",
        delays=str(delay),
        repeats=repeats,
        duration=duration,
        set_values=["noise.k0_spread=0", "noise.friction_spread=0"],
    )
    for table in iter_synth_trials(config):
        yield trial_from_table(table, "<synth>")


def coverage(trials, level: float) -> dict[tuple[str, str], tuple[float, float, float]]:
    """``{(offsets, method): (coverage, se/sd, mean k)}`` over the trials."""
    k: dict[tuple[str, str], list[float]] = defaultdict(list)
    lo: dict[tuple[str, str], list[float]] = defaultdict(list)
    hi: dict[tuple[str, str], list[float]] = defaultdict(list)
    se: dict[tuple[str, str], list[float]] = defaultdict(list)
    for trial in trials:
        for offsets in OFFSETS:
            for row in estimate_trial(trial, METHODS, offsets=offsets, ci_level=level):
                key = (offsets, row["method"])
                k[key].append(row["k_hat"])
                lo[key].append(row["ci_low"])
                hi[key].append(row["ci_high"])
                se[key].append(row["se"])
    out = {}
    for key, values in k.items():
        v = np.array(values)
        mean = float(v.mean())
        inside = (np.array(lo[key]) <= mean) & (mean <= np.array(hi[key]))
        out[key] = (float(inside.mean()), float(np.mean(se[key]) / v.std(ddof=1)), mean)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--level", type=float, default=0.95)
    args = parser.parse_args()
    t0 = time.perf_counter()
    print(
        f"{args.repeats} repeats of {args.duration:g} s per row; coverage of the "
        f"{100 * args.level:g} % interval against the mean k_hat; se/sd = mean se over "
        "the sd of k_hat across repeats\n"
    )
    print("| case | delay | offsets | method | coverage | se/sd | mean k_hat (N/m) |")
    print("|---|---|---|---|---|---|---|")
    for case, make in (("exact", exact_trials), ("hman", hman_trials)):
        for delay in DELAYS:
            result = coverage(make(delay, args.repeats, args.duration), args.level)
            for offsets in OFFSETS:
                for method in METHODS:
                    cov, ratio, mean = result[(offsets, method)]
                    print(
                        f"| {case} | {1000 * delay:g} ms | {offsets} | {method} | "
                        f"{cov:.3f} | {ratio:.2f} | {mean:.3f} |",
                        flush=True,
                    )
    print(f"\n({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
