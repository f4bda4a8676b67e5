"""Time ``dsest run`` (the paper protocol) and the regression figure against a scatter baseline.

    python bench/bench_run.py [--runs 3]

1. ``dsest run -o DIR`` end to end in a subprocess (what a user types), ``--runs``
   times: median and spread of the wall time (target: <= 15 s on 2 cores).
2. The same three steps in one process, timed separately: synth, estimate,
   report (reading the samples, the two figures, tables and HTML).
3. The paper-scale regression figure (16 panels of 10 repeats x 60 000
   samples): the 2-D histogram the report draws against the obvious
   alternative, a rasterised ``scatter`` of every sample, in the same run:
   time to bin + render PNG and PDF, PDF size, and their ratios.

The machine is shared: read medians and ratios, not single numbers.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import matplotlib
import numpy as np
from timing import DSEST, timed

from dsest.ingest.synth.options import config_from_options
from dsest.jobs.context import JobContext
from dsest.jobs.estimate import EstimateConfig, estimate_file
from dsest.jobs.report import ReportConfig, report_dir
from dsest.jobs.synth import synth_file
from dsest.reports import style
from dsest.reports.figures_regression import DensityGrid, Panel, regression_figure


def end_to_end(runs: int) -> list[float]:
    times = []
    for _ in range(runs):
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            subprocess.run([DSEST, "run", "-o", f"{tmp}/out", "-q"], check=True)
            times.append(time.perf_counter() - start)
    return times


def stages() -> dict[str, float]:
    context = JobContext("bench")
    with tempfile.TemporaryDirectory() as tmp:
        trials, results = Path(tmp) / "trials.parquet", Path(tmp) / "results.parquet"
        synth, _ = timed(synth_file, config_from_options(), trials, context)
        estimate, _ = timed(estimate_file, trials, results, EstimateConfig(), context)
        # the report in a folder of its own: a report folder that holds its inputs is refused
        report, _ = timed(
            report_dir, results, Path(tmp) / "report", ReportConfig(), context, samples=trials
        )
    return {"synth": synth, "estimate": estimate, "report": report}


def panel_data(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(60_000) / 1000.0
    xs, ys = [], []
    for _ in range(10):
        e = 0.018 * np.sin(0.518 * t + rng.uniform(0, 1))
        xs.append(e)
        ys.append(60.0 * e + 0.1 * np.sign(np.cos(0.518 * t)) + rng.normal(0, 0.05, t.size))
    return np.concatenate(xs), np.concatenate(ys)


def density_vs_scatter(n_panels: int = 16) -> dict[str, tuple[float, int]]:
    """The full regression figure (4 x 4 panels of 600 000 samples) both ways."""
    rng = np.random.default_rng(0)
    data = [panel_data(rng) for _ in range(n_panels)]
    keys = [
        (axis, k0, delay)
        for axis in "xy"
        for k0 in (60.0, 120.0)
        for delay in (0.0, 0.08, 0.16, 0.32)
    ][:n_panels]
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        start = time.perf_counter()
        panels = []
        for (axis, k0, delay), (x, y) in zip(keys, data, strict=True):
            grid = DensityGrid((-0.02, 0.02), (-1.6, 1.6))
            grid.add(x, y)
            panels.append(Panel(axis, k0, delay, grid, {"naive": np.array([58.0, 61.0])}))
        regression_figure(panels, d / "h.png", d / "h.pdf")
        results["2-D histogram (report)"] = (
            time.perf_counter() - start,
            (d / "h.pdf").stat().st_size,
        )
        start = time.perf_counter()
        with matplotlib.rc_context(style.RC):
            fig = style.new_figure(7.0, 5.7)
            axes = fig.subplots(4, 4, sharex=True, sharey="row").ravel()
            for ax, (x, y) in zip(axes, data, strict=False):
                ax.scatter(x, y, s=0.2, c="0.6", linewidths=0, rasterized=True)
                ax.plot([-0.02, 0.02], [-1.16, 1.16], color="#0072BD")
                ax.set_xlim(-0.02, 0.02)
            style.save(fig, d / "s.png", d / "s.pdf", 300)
        results["rasterised scatter"] = (time.perf_counter() - start, (d / "s.pdf").stat().st_size)
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()

    times = end_to_end(args.runs)
    print(
        f"dsest run (paper protocol, 160 trials), {args.runs} runs: median "
        f"{statistics.median(times):.2f} s, min {min(times):.2f} s, max {max(times):.2f} s "
        f"(target <= 15 s)"
    )
    st = [stages() for _ in range(args.runs)]
    print("stages in one process (median of runs):")
    for name in ("synth", "estimate", "report"):
        print(f"  {name:<9} {statistics.median(s[name] for s in st):6.2f} s")
    res = [density_vs_scatter() for _ in range(args.runs)]
    print("regression figure, 16 panels x 600 000 samples, PNG 300 dpi + PDF (median of runs):")
    for name in res[0]:
        t = statistics.median(r[name][0] for r in res)
        size = statistics.median(r[name][1] for r in res)
        print(f"  {name:<24} {t:6.2f} s  PDF {size / 1e3:8.1f} kB")
    names = list(res[0])
    ratio_t = statistics.median(r[names[1]][0] / r[names[0]][0] for r in res)
    ratio_s = statistics.median(r[names[1]][1] / r[names[0]][1] for r in res)
    print(f"  scatter / histogram: {ratio_t:.1f}x the time, {ratio_s:.1f}x the PDF size")


if __name__ == "__main__":
    main()
