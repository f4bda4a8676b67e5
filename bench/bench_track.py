"""Benchmark and acceptance run of ``dsest track``, with plain-loop baselines in the same run.

1. Speed. Builds the paper's protocol with ``dsest ingest synth`` (160 trials x 60 s
   at 1 kHz, the H-MAN preset), then times, each in a fresh process, alternating,
   ``--repeats`` times:

   (a) ``dsest track trials.parquet -o tracks.parquet`` end to end (tau = 5 s, 50 Hz);
   (b) the I/O floor: a bare process that only reads the columns track reads,
       trial by trial, with pyarrow;
   (c) the plain loop a user would write: the RLS recursion sample by sample in
       Python (scalar state), on ``--loop-trials`` trials, extrapolated to all;
   (d) a numpy loop over samples with (n_trials,) state, all trials at once.

   It checks that (c) and (d) give the numbers dsest gives (with its dead zone
   off) and prints medians, ratios and dsest's peak RSS.

2. The done-when scenario. Simulates, on the same plant (preset, noise,
   friction, trial-to-trial spread), trials whose k0 steps from 60 to 120 N/m at
   t = 30 s (``--k0 60>120@30``), axes x and y, delays 0-320 ms, 10 repeats each;
   tracks them (tau = 5 s); prints the tracking metrics per condition and
   method; checks that NWLS at 160 ms settles within 20 s of the step and stays
   within 10 % while naive stays biased; writes the tracking figure.

The step trials are ``dsest ingest synth --k0 60>120@30`` (the simulator's k0 schedules).

    python bench/bench_track.py [--repeats 3] [--loop-trials 8] [--out DIR]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from timing import DSEST, run_child

from dsest.jobs.track import REQUIRED

#: The columns ``dsest track`` reads of a synth trials file (k0_true is there).
READ = [*REQUIRED, "k0_true"]

FLOOR = """
import sys, pyarrow.parquet as pq
pf = pq.ParquetFile(sys.argv[1])
n = 0
for i in range(pf.num_row_groups):
    n += pf.read_row_group(i, columns={columns!r}).num_rows
print(n)
"""

# The RLS recursion as one would write it first: per trial, per method, per sample.
PLAIN_LOOP = """
import math, sys, time
import pyarrow.parquet as pq
import numpy as np
path, n_trials, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
tau, rate, eps = 5.0, 50.0, 1e-4
pf = pq.ParquetFile(path)
rows = []
start = time.perf_counter()
for g in range(n_trials):
    tab = pf.read_row_group(g, columns=["t", "x1", "f1", "x2_hat", "x1_tilde"])
    t, x1, f1, xh, xt = (tab.column(c).to_pylist() for c in ("t", "x1", "f1", "x2_hat",
                                                              "x1_tilde"))
    lam = math.exp(-(t[1] - t[0]) / tau)
    d0 = xh[0]
    num = [0.0, 0.0, 0.0]
    den = [0.0, 0.0, 0.0]
    next_t = t[0]
    for i in range(len(t)):
        d = xh[i] - d0
        geom, local = xt[i] - xh[i], x1[i] - xh[i]
        y, phi = f1[i] * geom, local * d
        w = 1.0 / (math.sqrt(geom * geom + local * local) + eps)
        # A sample without regressor (d = 0, e.g. before the delayed position arrives)
        # neither updates nor ages the sums: the rule of dsest with --min-excitation 0.
        if d != 0.0:
            num[0] = lam * num[0] + f1[i] * d
            den[0] = lam * den[0] + d * d
        if phi != 0.0:
            num[1] = lam * num[1] + phi * y
            den[1] = lam * den[1] + phi * phi
            num[2] = lam * num[2] + w * phi * y
            den[2] = lam * den[2] + w * phi * phi
        if t[i] + 1e-9 >= next_t and (i + 1 == len(t) or t[i + 1] > next_t + 1e-9):
            rows.append([g, next_t] + [num[m] / den[m] if den[m] > 0 else float("nan")
                                       for m in range(3)])
            next_t += 1.0 / rate
elapsed = time.perf_counter() - start
np.save(out, np.array(rows))
print(elapsed)
"""

# The recursion vectorised across trials: one Python step per sample, (n_trials,) state.
NUMPY_LOOP = """
import math, sys, time
import numpy as np
import pyarrow.parquet as pq
path, out = sys.argv[1], sys.argv[2]
tau, rate, eps = 5.0, 50.0, 1e-4
pf = pq.ParquetFile(path)
cols = {c: [] for c in ("t", "x1", "f1", "x2_hat", "x1_tilde")}
for g in range(pf.num_row_groups):
    tab = pf.read_row_group(g, columns=list(cols))
    for c in cols:
        cols[c].append(tab.column(c).to_numpy())
start = time.perf_counter()
t = cols["t"][0]
x1, f1, xh, xt = (np.stack(cols[c], axis=1) for c in ("x1", "f1", "x2_hat", "x1_tilde"))
d = xh - xh[0]
geom, local = xt - xh, x1 - xh
y, phi = f1 * geom, local * d
w = 1.0 / (np.sqrt(geom * geom + local * local) + eps)
# u[i, method, (numerator, denominator), trial]
u = np.stack([np.stack([f1 * d, d * d], axis=1), np.stack([phi * y, phi * phi], axis=1),
              np.stack([w * phi * y, w * phi * phi], axis=1)], axis=1)
del x1, f1, xh, xt, d, geom, local, y, phi, w
lam = math.exp(-(t[1] - t[0]) / tau)
state = np.zeros(u.shape[1:])
every = int(round(1.0 / (rate * (t[1] - t[0]))))
grid = []
# A sample without regressor neither updates nor ages the sums (dsest's rule with
# --min-excitation 0): its factor is 1 and its terms are 0.
decay = np.where(u[:, :, 1:2, :] > 0, lam, 1.0)
for i in range(t.size):
    np.multiply(state, decay[i], out=state)
    np.add(state, u[i], out=state)
    if i % every == 0:
        with np.errstate(invalid="ignore", divide="ignore"):
            grid.append(state[:, 0] / state[:, 1])
elapsed = time.perf_counter() - start
np.save(out, np.array(grid))
print(elapsed)
"""


def speed(args, dsest: str, tmp: Path) -> None:
    import polars as pl  # not at the top: the parent's peak RSS is each child's floor (wait4)

    trials = tmp / "trials.parquet"
    t0 = time.perf_counter()
    subprocess.run([dsest, "ingest", "synth", "-o", str(trials), "-q"], check=True)
    print(
        f"paper protocol from dsest ingest synth: {trials.stat().st_size / 1e6:.0f} MB "
        f"({time.perf_counter() - t0:.1f} s)"
    )
    tracks = tmp / "tracks.parquet"
    cases = {
        "dsest track": [dsest, "track", str(trials), "-o", str(tracks), "-q"],
        "I/O floor (pyarrow read)": [sys.executable, "-c", FLOOR.format(columns=READ), str(trials)],
        f"plain Python loop ({args.loop_trials} trials)": [
            sys.executable,
            "-c",
            PLAIN_LOOP,
            str(trials),
            str(args.loop_trials),
            str(tmp / "plain.npy"),
        ],
        "numpy loop over samples": [
            sys.executable,
            "-c",
            NUMPY_LOOP,
            str(trials),
            str(tmp / "numpy.npy"),
        ],
    }
    times: dict[str, list[float]] = {k: [] for k in cases}
    compute: dict[str, list[float]] = {k: [] for k in cases}
    rss: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(args.repeats):
        for name, cmd in cases.items():
            child = run_child(cmd)
            times[name].append(child.seconds)
            rss[name].append(child.peak_rss_mb)
            if "loop" in name:
                compute[name].append(float(child.stdout.strip().splitlines()[-1]))
    med = {k: statistics.median(v) for k, v in times.items()}
    plain = f"plain Python loop ({args.loop_trials} trials)"
    total = 160
    plain_all = statistics.median(compute[plain]) * total / args.loop_trials
    print(f"{'case':36s} {'median s':>9s} {'min s':>7s} {'peak RSS MB':>12s}")
    for name in cases:
        print(f"{name:36s} {med[name]:9.3f} {min(times[name]):7.3f} {max(rss[name]):12.0f}")
    numpy_compute = statistics.median(compute["numpy loop over samples"])
    floor = med["I/O floor (pyarrow read)"]
    print(f"plain loop, recursion only, extrapolated to {total} trials: {plain_all:.1f} s")
    print(f"numpy loop, recursion only (all trials):            {numpy_compute:.2f} s")
    print(
        f"plain loop (extrapolated, + I/O floor) / dsest   = "
        f"{(plain_all + floor) / med['dsest track']:.0f}x"
    )
    print(
        f"numpy loop (end to end) / dsest                   = "
        f"{med['numpy loop over samples'] / med['dsest track']:.2f}x"
    )
    print(f"dsest / I/O floor                                 = {med['dsest track'] / floor:.2f}x")
    print(
        f"dsest track end to end = {med['dsest track']:.2f} s (target <= 3 s), "
        f"peak RSS {max(rss['dsest track']):.0f} MB"
    )
    # The baselines compute what dsest computes (without its dead zone).
    ref = tmp / "ref.parquet"
    subprocess.run(
        [dsest, "track", str(trials), "-o", str(ref), "-q", "--min-excitation", "0"], check=True
    )
    got = pl.read_parquet(ref)
    ids = got["trial_id"].unique(maintain_order=True).to_list()
    loop = np.load(tmp / "plain.npy")
    worst = 0.0
    for g in range(args.loop_trials):
        mine = got.filter(pl.col("trial_id") == ids[g])
        for m, method in enumerate(("naive", "ols", "nwls")):
            a = mine.filter(pl.col("method") == method)["k_hat"].fill_null(np.nan).to_numpy()
            b = loop[loop[:, 0] == g][:, 2 + m]
            late = slice(50, None)  # the first second: sums near zero, ill-conditioned
            worst = max(worst, float(np.nanmax(np.abs(a[late] / b[late] - 1))))
    grid = np.load(tmp / "numpy.npy")  # (K, 3, n_trials)
    worst_np = 0.0
    for g, tid in enumerate(ids):
        mine = got.filter(pl.col("trial_id") == tid)
        for m, method in enumerate(("naive", "ols", "nwls")):
            a = mine.filter(pl.col("method") == method)["k_hat"].fill_null(np.nan).to_numpy()
            b = grid[:, m, g]
            worst_np = max(worst_np, float(np.nanmax(np.abs(a[50:] / b[50:] - 1))))
    print(
        f"agreement with dsest (--min-excitation 0), after 1 s: plain loop "
        f"{worst:.1e}, numpy loop {worst_np:.1e} (relative)"
    )


def step_scenario(args, dsest: str, tmp: Path, out_dir: Path) -> bool:
    # Not at the top: the parent's peak RSS is each timed child's floor (wait4).
    import polars as pl
    import pyarrow.parquet as pq

    from dsest.reports.figures_tracking import (
        tracking_figure,
        tracking_metrics_table,
        tracking_summary,
    )

    t0 = time.perf_counter()
    trials = tmp / "step.parquet"
    subprocess.run(
        [dsest, "-q", "ingest", "synth", "--k0", "60>120@30", "--repeats", str(args.step_repeats)]
        + ["-o", str(trials)],
        check=True,
    )
    print(
        f"\nstep trials (H-MAN preset, k0 60>120@30): "
        f"{pq.ParquetFile(trials).metadata.num_row_groups} trials "
        f"({time.perf_counter() - t0:.1f} s)"
    )
    tracks = out_dir / "step_tracks.parquet"
    child = run_child([dsest, "track", str(trials), "-o", str(tracks), "-q"])
    print(f"dsest track: {child.seconds:.2f} s")
    frame = pl.read_parquet(tracks)
    metrics = tracking_metrics_table(frame)
    metrics.write_csv(out_dir / "step_metrics.csv")
    summary = tracking_summary(metrics)
    summary.write_csv(out_dir / "step_summary.csv")
    with pl.Config(tbl_rows=100, tbl_cols=20, tbl_width_chars=200, float_precision=2):
        print(summary.drop("k0_label"))
    files = tracking_figure(frame, out_dir / "step_tracking")
    print("figure:", ", ".join(str(f) for f in files))
    ok = True
    for axis in ("x", "y"):
        sel = metrics.filter((pl.col("axis") == axis) & (pl.col("delay_s") == 0.16))
        nwls = sel.filter(pl.col("method") == "nwls")
        naive = sel.filter(pl.col("method") == "naive")
        settled = bool(nwls["settled"].all()) and nwls["settling_s"].max() <= 20.0
        # Naive keeps its delay error: it never holds the band, and its bias is the larger.
        biased = naive["settled"].sum() == 0 and abs(naive["ss_bias_pct"].median()) > abs(
            nwls["ss_bias_pct"].median()
        )
        print(
            f"done-when, axis {axis}, 160 ms: NWLS settles within 20 s and stays within 10 % "
            f"in {nwls.filter(pl.col('settling_s') <= 20.0).height}/{nwls.height} repeats "
            f"(median {nwls['settling_s'].median():.1f} s, worst "
            f"{nwls['settling_s'].max():.1f} s): {'PASS' if settled else 'FAIL'}; naive "
            f"holds the band in {naive['settled'].sum()}/{naive.height}, bias "
            f"{naive['ss_bias_pct'].median():.1f} % vs NWLS "
            f"{nwls['ss_bias_pct'].median():.1f} %: {'PASS' if biased else 'FAIL'}"
        )
        ok &= bool(settled and biased)
    return ok


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--loop-trials", type=int, default=8)
    parser.add_argument("--step-repeats", type=int, default=10)
    parser.add_argument("--out", type=Path, default=Path(tempfile.gettempdir()) / "bench_track")
    parser.add_argument("--skip-speed", action="store_true")
    parser.add_argument("--skip-step", action="store_true")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        if not args.skip_speed:
            speed(args, DSEST, Path(tmp))
        if not args.skip_step:
            ok = step_scenario(args, DSEST, Path(tmp), args.out)
    if not ok:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
