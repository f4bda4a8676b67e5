"""Check the paper's qualitative results (C1–C6) on the simulator, claim by claim.

    .venv/bin/python bench/claims.py                     # H-MAN preset, seed 0
    .venv/bin/python bench/claims.py --seeds 0,1,2       # several seeds: how robust is each claim
    .venv/bin/python bench/claims.py --set axis.y.coulomb2=0.2 --markdown

Runs the paper protocol in memory (``iter_synth_trials``), estimates every trial
with ``dsest.estimators`` (naive, OLS, NWLS, reference fit on the novice's own
sensors), and checks the claims with :func:`dsest.reports.claims.evaluate`, the
code that writes them into every report's ``index.html`` (two-sided Wilcoxon
rank-sum tests as R's ``wilcox.test``: exact for n = 10 per group). APE is
against the reference fit, as in the paper; the medians against the realised
``k0_true`` are printed too. Options after the script's own are the
``dsest ingest synth`` options.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import defaultdict

import numpy as np
import polars as pl

from dsest.estimators.methods import METHODS
from dsest.estimators.naive import naive
from dsest.estimators.nwls import nwls
from dsest.estimators.ols import ols
from dsest.estimators.reference import reference
from dsest.ingest.schema import signal_array
from dsest.ingest.synth.options import config_from_options
from dsest.jobs.synth import iter_synth_trials
from dsest.reports.claims import Claim, evaluate
from dsest.stats.compare import delay_tests, method_tests
from dsest.stats.summary import with_ape


def estimate_protocol(config) -> tuple[dict[tuple, dict[str, list[float]]], pl.DataFrame]:
    """APE per (axis, k0, delay) and method ({'naive': [...], ..., 'naive_true': [...]}) and
    the results as a frame (one row per trial x method, as a results file)."""
    out: dict[tuple, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    rows: list[dict] = []
    for table in iter_synth_trials(config):
        f1, x1, x2h, x1t, f2, x2, k0t = (
            signal_array(table, c)
            for c in ("f1", "x1", "x2_hat", "x1_tilde", "f2", "x2", "k0_true")
        )
        k_ref = reference(f2, x2)
        k_true = float(k0t[0])
        key = (
            table.column("axis")[0].as_py(),
            table.column("k0_nominal")[0].as_py(),
            table.column("delay_s")[0].as_py(),
        )
        k = {"naive": naive(f1, x2h), "ols": ols(f1, x1, x2h, x1t), "nwls": nwls(f1, x1, x2h, x1t)}
        tid = table.column("trial_id")[0].as_py()
        for m in METHODS:
            rows.append(
                {
                    "trial_id": tid,
                    "axis": key[0],
                    "k0_nominal": float(key[1]),
                    "delay_s": float(key[2]),
                    "method": m,
                    "k_hat": float(k[m]),
                    "k_ref": float(k_ref),
                }
            )
            out[key][m].append(abs(k[m] - k_ref) / k_ref * 100)
            out[key][m + "_signed"].append((k[m] - k_ref) / k_ref * 100)
            out[key][m + "_true"].append(abs(k[m] - k_true) / k_true * 100)
        out[key]["ref_vs_true"].append((k_ref - k_true) / k_true * 100)
    return out, with_ape(pl.DataFrame(rows))


def med(x) -> float:
    return float(np.median(x))


def claims(results: pl.DataFrame, alpha: float = 0.05) -> list[Claim]:
    """C1..C6, by the report's own code (the same verdicts as every index.html)."""
    methods = method_tests(results, alpha=alpha)
    delays = delay_tests(results, alpha=alpha)
    return evaluate(results, methods.table, delays.table, alpha)


def summary(ape: dict) -> list[str]:
    """Median APE (vs reference) and median signed error per condition and method."""
    lines = [
        "| axis | k0 | delay ms | naive | OLS | NWLS | signed naive / OLS / NWLS % |"
        " NWLS vs k0_true | k_ref vs k0_true % |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for key in sorted(ape):
        g = ape[key]
        lines.append(
            f"| {key[0]} | {key[1]:g} | {key[2] * 1e3:g} | "
            + " | ".join(f"{med(g[m]):.1f}" for m in METHODS)
            + " | "
            + " / ".join(f"{med(g[m + '_signed']):+.1f}" for m in METHODS)
            + f" | {med(g['nwls_true']):.1f} | {med(g['ref_vs_true']):+.2f} |"
        )
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", default=None, help="Comma-separated seeds (default: config's).")
    parser.add_argument("--markdown", action="store_true", help="Print markdown tables.")
    parser.add_argument(
        "--set",
        dest="set_values",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="Any simulator key (repeatable).",
    )
    parser.add_argument("--config", default=None, help="Simulator TOML configuration.")
    args = parser.parse_args(argv)
    base = config_from_options(config=args.config, set_values=tuple(args.set_values))
    seeds = [int(s) for s in args.seeds.split(",")] if args.seeds else [base.seed]
    tally: dict[str, list[str]] = defaultdict(list)
    for seed in seeds:
        config = config_from_options(
            config=args.config, set_values=tuple(args.set_values), seed=seed
        )
        t0 = time.perf_counter()
        ape, results = estimate_protocol(config)
        elapsed = time.perf_counter() - t0
        print(f"\n## seed {seed} ({elapsed:.1f} s)\n")
        if args.markdown:
            print("| claim | statement | holds | rule | numbers (median APE %) |")
            print("|---|---|---|---|---|")
        for c in claims(results):
            tally[c.key].append(c.holds)
            if args.markdown:
                print(f"| {c.key} | {c.title} | {c.holds} | {c.rule} | {c.text} |")
            else:
                print(
                    f"{c.key} {c.holds:>5}  {c.title} ({c.verdict})\n      rule: {c.rule}"
                    f"\n      {c.text}"
                )
        print()
        print("\n".join(summary(ape)))
    if len(seeds) > 1:
        print(
            f"\nholds, seed by seed ({', '.join(map(str, seeds))}): "
            + "; ".join(f"{c} {' '.join(tally[c])}" for c in sorted(tally))
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
