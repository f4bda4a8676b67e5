"""Coverage of the short-trial intervals (``dsest.estimators.short_intervals``) on one push.

Each segment is one push into a spring–damper (a virtual wall, K = 100 N/m,
B = −2 N·s/m: active damping, as the issue's wall), sampled at 1 kHz:

* duration T uniform in 0.3–0.5 s, depth A uniform in 10–30 mm, the smooth profile
  ``x(t) = A sin²(π t / T)`` (zero velocity at both ends), ``v = x'`` exact;
* force ``f = K x + B v + e``, ``e`` a stationary AR(1) at 1 kHz with marginal standard
  deviation 0.05 N (the simulator's force noise) and time constant τ
  (``φ = exp(−1 ms / τ)``): a sensor's low-pass filter and drift make its noise
  correlated in time; τ = 0 is white noise;
* ``mixed``: white noise of 0.03 N plus an AR(1) of 0.04 N with τ = 20 ms (electronics
  noise on top of a filtered, slower one: what a lag-1 correlation does not reveal);
* ``limb``: the simulator's non-spastic limb (``dsest.ingest.synth.preset.NON_SPASTIC``:
  k = 200 N/m, b = 10 N·s/m, m = 1.5 kg, tremor 0.05 N at 8 Hz with a random phase)
  pushed through the same profile (not the simulator's dyad: its limb, alone), its force
  on the handle ``−f = m a + b v + k x − tremor + e`` (τ = 5 ms), fitted on ``[x, v, a]``.

Fits: ``k`` (the slope of f on x; unbiased here since Σ x v = 0 over a whole push, the
damping force goes into the residuals), ``kb`` (f on [x, v]), ``kbm`` (the limb).
Methods: ``iid`` (the textbook OLS se with t_{n−p}: the baseline that ignores the
correlation), ``hac`` and ``bootstrap`` (the module's Newey–West and moving-block
bootstrap without prewhitening) and both prewhitened (the module's defaults). For each
case, fit and method: the coverage of the true parameter by the 95 % interval over the segments,
with its binomial standard error, and the mean se over the sd of the estimates across
segments (``se/sd``: 1 = the right width).

    python bench/short_coverage.py [--segments 200] [--seed 0]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dsest.estimators.inference import t_quantile
from dsest.estimators.short_intervals import (
    ShortFit,
    block_bootstrap_fit,
    hac_fit,
)
from dsest.ingest.synth.preset import NON_SPASTIC

RATE_HZ = 1000.0
K, B = 100.0, -2.0
NOISE_N = 0.05
TAUS_MS = (0.0, 2.0, 5.0, 10.0, 20.0)
#: ``mixed``: white noise (sd, N) plus an AR(1) (sd, N; time constant, s).
MIXED = (0.03, 0.04, 0.02)


def ar1(rng: np.random.Generator, n: int, sd: float, tau_s: float) -> np.ndarray:
    """A stationary AR(1) of ``n`` samples at RATE_HZ, marginal sd ``sd``."""
    z = rng.standard_normal(n) * sd
    if tau_s <= 0:
        return z
    phi = math.exp(-1.0 / (RATE_HZ * tau_s))
    e = np.empty(n)
    e[0] = z[0]
    z[1:] *= math.sqrt(1 - phi * phi)
    for i in range(1, n):
        e[i] = phi * e[i - 1] + z[i]
    return e


def push(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(t, x, v, a)`` of one push."""
    duration = rng.uniform(0.3, 0.5)
    depth = rng.uniform(0.010, 0.030)
    t = np.arange(int(round(duration * RATE_HZ)) + 1) / RATE_HZ
    w = math.pi / duration
    x = depth * np.sin(w * t) ** 2
    v = depth * w * np.sin(2 * w * t)
    a = 2 * depth * w * w * np.cos(2 * w * t)
    return t, x, v, a


def iid_fit(x: np.ndarray, y: np.ndarray, level: float) -> ShortFit:
    """The textbook OLS fit: se from the residual variance, t_{n−p}."""
    n, p = x.shape
    coef, *_ = np.linalg.lstsq(x, y, rcond=None)
    resid = y - x @ coef
    s2 = float(resid @ resid) / (n - p)
    se = np.sqrt(np.diag(np.linalg.inv(x.T @ x)) * s2)
    h = t_quantile(0.5 + level / 2, min(n - p, 1000)) * se
    return ShortFit(coef, se, coef - h, coef + h, n - p, level, 1, 0, "iid")


METHODS = {
    "iid": lambda x, y: iid_fit(x, y, 0.95),
    "hac": lambda x, y: hac_fit(x, y, prewhiten=False),
    "hac, prewhitened": lambda x, y: hac_fit(x, y),
    "bootstrap": lambda x, y: block_bootstrap_fit(x, y, prewhiten=False),
    "bootstrap, prewh.": lambda x, y: block_bootstrap_fit(x, y),
}


def segments(case: str, count: int, seed: int):
    """``(X by fit, y by fit, truth by fit)`` of each segment of one case."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        t, x, v, a = push(rng)
        n = t.size
        if case == "limb":
            limb = NON_SPASTIC
            tremor = limb.tremor_amplitude_n * np.sin(
                2 * math.pi * limb.tremor_frequency_hz * t + rng.uniform(0, 2 * math.pi)
            )
            y = limb.m * a + limb.b * v + limb.k * x - tremor + ar1(rng, n, NOISE_N, 0.005)
            yield {"kbm": (np.column_stack([x, v, a]), y, (limb.k, limb.b))}
            continue
        if case == "mixed":
            noise = ar1(rng, n, MIXED[0], 0.0) + ar1(rng, n, MIXED[1], MIXED[2])
        else:
            noise = ar1(rng, n, NOISE_N, float(case[4:-2]) / 1000)
        y = K * x + B * v + noise
        yield {"k": (x[:, None], y, (K,)), "kb": (np.column_stack([x, v]), y, (K, B))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--segments", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    cases = [f"tau={tau:g}ms" for tau in TAUS_MS] + ["mixed", "limb"]
    print(f"{args.segments} one-push segments per case; 95 % intervals; coverage ± binomial se")
    print(
        f"{'case':<11} {'fit':<4} {'par':<3} {'method':<18} {'coverage':>15} "
        f"{'se/sd':>6} {'mean S':>7} {'mean q':>7} {'mean df':>8}"
    )
    start = time.perf_counter()
    for case in cases:
        # {(fit, parameter index, method): [hits, estimates, ses, bandwidths, dfs]}
        acc: dict[tuple[str, int, str], list[list[float]]] = {}
        for seg in segments(case, args.segments, args.seed):
            for fit, (x, y, truth) in seg.items():
                for name, method in METHODS.items():
                    res = method(x, y)
                    for j, true in enumerate(truth):
                        rows = acc.setdefault((fit, j, name), [[], [], [], [], [], []])
                        rows[0].append(float(res.low[j] <= true <= res.high[j]))
                        rows[1].append(float(res.coef[j]))
                        rows[2].append(float(res.se[j]))
                        rows[3].append(float(res.bandwidth))
                        rows[4].append(float(res.df))
                        rows[5].append(float(res.ar_order))
        for (fit, j, name), (hits, est, ses, bws, dfs, qs) in acc.items():
            cov = float(np.mean(hits))
            err = math.sqrt(cov * (1 - cov) / len(hits))
            ratio = float(np.mean(ses)) / float(np.std(est, ddof=1))
            par = ("k", "b", "m")[j]
            print(
                f"{case:<11} {fit:<4} {par:<3} {name:<18} {cov:>8.3f} ± {err:.3f} "
                f"{ratio:>6.2f} {np.mean(bws):>7.1f} {np.mean(qs):>7.2f} {np.mean(dfs):>8.1f}"
            )
    print(f"({time.perf_counter() - start:.1f} s)")


if __name__ == "__main__":
    main()
