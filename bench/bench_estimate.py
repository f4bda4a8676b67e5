"""Benchmark ``dsest estimate`` against the I/O floor and a statsmodels baseline, in one run.

Builds a 160-trial x 60,000-sample trials file (the paper's protocol at 1 kHz), then
times, each in a fresh process, alternating, ``--repeats`` times:

  (a) ``dsest estimate trials.parquet -o results.parquet`` end to end;
  (b) the I/O floor: a bare Python process that only reads the needed columns with polars;
  (c) the baseline a user would write: polars read + statsmodels WLS per trial and method.

Prints the medians, the ratios and the peak RSS of (a). Needs statsmodels
(``pip install statsmodels``; only this bench uses it).

    python bench/bench_estimate.py [--trials 160] [--samples 60000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from dsest import provenance, tableio
from dsest.ingest import schema

COLUMNS = ["trial_id", "axis", "delay_s", "k0_nominal", "repeat", "t", "x1", "f1", "x2_hat",
           "x1_tilde", "x2", "f2"]

FLOOR = """
import sys, polars as pl
df = pl.read_parquet(sys.argv[1], columns={columns!r})
print(df.height)
"""

BASELINE = """
import sys, numpy as np, polars as pl, statsmodels.api as sm
df = pl.read_parquet(sys.argv[1], columns={columns!r})
out = []
for (tid,), g in df.group_by(["trial_id"], maintain_order=True):
    f1, x1, xh, xt = (g[c].to_numpy() for c in ("f1", "x1", "x2_hat", "x1_tilde"))
    x2, f2 = g["x2"].to_numpy(), g["f2"].to_numpy()
    d = xh - xh[0]
    y, phi = f1 * (xt - xh), (x1 - xh) * d
    w = 1.0 / (np.hypot(xt - xh, x1 - xh) + 1e-4)
    k_ref = -sm.OLS(f2, x2 - x2[0]).fit().params[0]
    out.append((tid, sm.OLS(f1, d).fit().params[0], sm.OLS(y, phi).fit().params[0],
                sm.WLS(y, phi, weights=w).fit().params[0], k_ref))
pl.DataFrame(out, schema=["trial_id", "naive", "ols", "nwls", "k_ref"], orient="row"
             ).write_parquet(sys.argv[2])
"""


def make_file(path: Path, trials: int, samples: int, seed: int = 0) -> None:
    """A trials file with noisy sinusoidal signals of the paper's scale, encoded as dsest
    writes trials files (``schema.TRIALS_PARQUET``)."""
    rng = np.random.default_rng(seed)
    t = np.arange(samples) / 1000.0
    prov = provenance.build("trials", [provenance.step("bench", "bench_estimate.py", {})])
    with tableio.TableSink(path, schema.TRIALS_SCHEMA, provenance.encode(prov),
                           options=schema.TRIALS_PARQUET) as sink:
        for i in range(trials):
            delay = [0.0, 0.08, 0.16, 0.32][i % 4]
            k0 = 60.0 if i % 8 < 4 else 120.0
            x2 = 0.02 * np.sin(0.518 * t)
            x1 = 0.035 * np.sin(0.518 * (t + 0.3))
            lag = int(delay * 1000)
            x2_hat = np.r_[np.zeros(lag), x2[: samples - lag]]
            x1_tilde = np.r_[np.zeros(2 * lag), x1[: samples - 2 * lag]]
            sig = {"t": t, "x1": x1, "x2_hat": x2_hat, "x1_tilde": x1_tilde, "x2": x2,
                   "f1": k0 * x2_hat, "f2": -k0 * x2}
            sig = {k: v if k == "t" else v + rng.normal(scale=1e-4, size=samples)
                   for k, v in sig.items()}
            sink.write(schema.trial_table(trial_id=f"trial-{i:03d}", axis="xy"[i % 2],
                                          delay_s=delay, k0_nominal=k0, repeat=i // 16,
                                          signals=sig))


def run(cmd: list[str]) -> tuple[float, float]:
    """Wall time (s) and peak RSS (MB) of one child process."""
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    elapsed = time.perf_counter() - start
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"failed: {' '.join(cmd)}")
    return elapsed, usage.ru_maxrss / 1024.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=160)
    parser.add_argument("--samples", type=int, default=60_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--no-baseline", action="store_true", help="skip statsmodels")
    args = parser.parse_args()
    dsest = shutil.which("dsest") or str(Path(sys.executable).parent / "dsest")
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "trials.parquet"
        t0 = time.perf_counter()
        make_file(data, args.trials, args.samples)
        size_mb = data.stat().st_size / 1e6
        print(f"file: {args.trials} trials x {args.samples} samples, {size_mb:.0f} MB "
              f"(built in {time.perf_counter() - t0:.1f} s)")
        cases = {
            "dsest estimate": [dsest, "estimate", str(data), "-o", str(Path(tmp) / "r.parquet"),
                               "-q"],
            "I/O floor (polars read)": [sys.executable, "-c",
                                        FLOOR.format(columns=COLUMNS), str(data)],
        }
        if not args.no_baseline:
            cases["statsmodels baseline"] = [sys.executable, "-c",
                                             BASELINE.format(columns=COLUMNS), str(data),
                                             str(Path(tmp) / "b.parquet")]
        times: dict[str, list[float]] = {k: [] for k in cases}
        rss: dict[str, list[float]] = {k: [] for k in cases}
        for _ in range(args.repeats):
            for name, cmd in cases.items():
                seconds, mb = run(cmd)
                times[name].append(seconds)
                rss[name].append(mb)
        med = {k: statistics.median(v) for k, v in times.items()}
        print(f"{'case':28s} {'median s':>9s} {'min s':>7s} {'peak RSS MB':>12s}")
        for name in cases:
            print(f"{name:28s} {med[name]:9.3f} {min(times[name]):7.3f} "
                  f"{max(rss[name]):12.0f}")
        floor = med["I/O floor (polars read)"]
        print(f"dsest / I/O floor     = {med['dsest estimate'] / floor:.2f}x  (target <= 1.5)")
        if "statsmodels baseline" in med:
            ratio = med["statsmodels baseline"] / med["dsest estimate"]
            print(f"statsmodels / dsest   = {ratio:.2f}x  (target >= 3)")
        print(f"dsest end to end      = {med['dsest estimate']:.3f} s  (target <= 1.5 s), "
              f"peak RSS {max(rss['dsest estimate']):.0f} MB (target <= 600)")


if __name__ == "__main__":
    main()
