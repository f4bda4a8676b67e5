"""False-positive rates of the model checks (``dsest.estimators.model_checks``), and their power.

Simulates the paper protocol (``dsest ingest synth``, defaults) and the network protocol
(``--protocol network``; every ``--network-every``-th trial) into a temporary folder (or
reads ``--paper`` / ``--network`` files), reads the trials with pyarrow, estimates each
(:func:`dsest.estimators.driver.estimate_trial`, 95 % intervals; the reference's interval
from the same batch means) and runs every check on it:

* ``one_sided`` and ``misfit`` on the expert side (``f1`` against ``x̂2 − x̂2(0)``, the
  half-swings of ``x̂2``) and on the novice's own sensors (``−f2`` against
  ``x2 − x2(0)``, the half-swings of ``x2``);
* ``ref_gap`` for each method's ``k_hat`` against ``k_ref``;
* ``implausible_units`` on each side (its displacement range and force level, and
  ``k_hat`` of OLS, or ``k_ref``, against ``k0_nominal``); ``negative`` on ``k_ref``.

It prints the fraction of trials each check flags (the false-positive rate: the
simulator's trials are what the model expects; the target is at most 5 %), then the same
checks on the paper trials made wrong on purpose (the power): a one-sided wall (the
novice force only for ``x2`` above its start), a quadratic spring (the novice force
``k0 e (1 + a e / max|e|)``), a reference 40 % off (``f2`` times 1.4 and 0.6), a missing
millimetre scale (every position times 1000) and a flipped force sign (``f2``, ``f1``),
and a single device's recording of a one-sided wall (K = 100 N/m, B = −2 N·s/m, three
pushes with free motion between).

    .venv/bin/python bench/flag_rates.py [--network-every 4] [--paper FILE] [--network FILE]
    .venv/bin/python bench/flag_rates.py --results results.parquet ...   # the driver's flags
"""

from __future__ import annotations

import argparse
import dataclasses
import subprocess
import sys
import tempfile
import time
import zlib
from collections import defaultdict
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from dsest.estimators import model_checks as mc
from dsest.estimators.diagnostics import movement_cycles
from dsest.estimators.driver import Trial, estimate_trial
from dsest.estimators.stiffness import fit_one
from dsest.estimators.sums import trial_grams
from dsest.jobs.estimate import trial_from_table

LEVEL = 0.95
Counts = dict[str, list[bool]]


def read_trials(path: Path, every: int = 1) -> Iterator[Trial]:
    """The trials of a trials file, one row group each (every ``every``-th)."""
    file = pq.ParquetFile(path)
    for i in range(0, file.metadata.num_row_groups, every):
        yield trial_from_table(file.read_row_group(i), str(path))


def reference_ci(trial: Trial) -> tuple[float, float] | None:
    """The reference fit's batch-means interval over the half-swings of ``x2`` (the driver
    fits the reference without one)."""
    assert trial.x2 is not None and trial.f2 is not None
    batches = movement_cycles(trial.x2).batches
    lengths = np.diff(np.append(batches, len(trial.t)))
    sums = trial_grams(("reference",), f2=trial.f2, x2=trial.x2, reference_clusters=batches)
    return fit_one("reference", sums["reference"], "start", LEVEL, lengths).ci


def trial_checks(trial: Trial) -> tuple[dict[str, mc.Check], list[dict[str, Any]]]:
    """Every check on one trial, keyed ``check:where``, and the trial's results rows."""
    assert trial.x2 is not None and trial.f2 is not None
    rows = estimate_trial(trial, ci_level=LEVEL)
    by_method = {r["method"]: r for r in rows}
    k_ref = rows[0]["k_ref"]
    out: dict[str, mc.Check] = {}
    sides = {
        "expert": (trial.x2_hat - trial.x2_hat[0], trial.f1, trial.x2_hat),
        "reference": (trial.x2 - trial.x2[0], -trial.f2, trial.x2),
    }
    for where, (disp, force, position) in sides.items():
        batches = movement_cycles(position).batches
        out[f"one_sided:{where}"] = mc.one_sided(disp, force, batches)
        out[f"misfit:{where}"] = mc.misfit(disp, force, batches)
    ci_ref = reference_ci(trial)
    for method, row in by_method.items():
        if row["k_hat"] is not None and k_ref is not None:
            ci = None if row["ci_low"] is None else (row["ci_low"], row["ci_high"])
            out[f"ref_gap:{method}"] = mc.ref_gap(row["k_hat"], ci, k_ref, ci_ref)
    ols = by_method["ols"]["k_hat"]
    out["implausible_units:expert"] = mc.implausible_units(
        float(np.ptp(trial.x2_hat)),
        mc.force_level(trial.f1),
        k_hat=ols,
        k0_nominal=trial.k0_nominal,
    )
    out["implausible_units:reference"] = mc.implausible_units(
        float(np.ptp(trial.x2)), mc.force_level(trial.f2), k_hat=k_ref, k0_nominal=trial.k0_nominal
    )
    out["negative:k_ref"] = mc.negative(k_ref)
    out["negative:k_hat(ols)"] = mc.negative(ols, name="k_hat")
    return out, rows


def tally(
    trials: Iterator[Trial], change: Callable[[Trial], Trial] | None = None
) -> tuple[Counts, dict[str, float]]:
    """``{check: [applies per trial]}`` over the trials (each changed by ``change`` first),
    and the largest factor between ``k_hat`` and ``k_ref`` per method."""
    counts: Counts = defaultdict(list)
    factors: dict[str, float] = defaultdict(float)
    for trial in trials:
        checks, rows = trial_checks(change(trial) if change else trial)
        for row in rows:
            k, ref = row["k_hat"], row["k_ref"]
            if k is not None and ref is not None and k > 0 and ref > 0:
                factors[row["method"]] = max(factors[row["method"]], k / ref, ref / k)
        for key, check in checks.items():
            counts[key].append(check.applies)
            if key.startswith("ref_gap:"):
                counts[f"{key} @ {1e3 * trial.delay_s:.0f} ms"].append(check.applies)
        any_new = [
            checks[k].applies
            for k in checks
            if not k.startswith("ref_gap:naive") and k != "negative:k_hat(ols)"
        ]
        counts["any (ref_gap: ols, nwls)"].append(any(any_new))
    return counts, dict(factors)


def print_rates(
    title: str, tallied: tuple[Counts, dict[str, float]], keys: list[str] | None = None
) -> None:
    counts, factors = tallied
    print(f"\n{title}")
    shown = [k for k in counts if " @ " not in k or k.startswith("ref_gap:naive")]
    if keys:
        shown = [k for k in counts if k in keys or k.split(" @ ")[0] in keys]
    for key in sorted(shown, key=_order):
        flags = counts.get(key, [])
        n = len(flags)
        rate = 100 * sum(flags) / n if n else float("nan")
        print(f"  {key:<34} {sum(flags):>4} / {n:<4} {rate:6.1f} %")
    if not keys:
        largest = ", ".join(f"{m} {f:.3f}" for m, f in sorted(factors.items()))
        print(f"  largest factor between k_hat and k_ref: {largest} (ref_gap: {mc.REF_GAP_RATIO})")


def _order(key: str) -> tuple[str, float]:
    """Sort keys by name, then the per-delay keys by their delay."""
    name, _, delay = key.partition(" @ ")
    return name, float(delay.split()[0]) if delay else -1.0


def _noise(trial: Trial, sd: float = 0.05) -> np.ndarray:
    rng = np.random.default_rng(zlib.crc32(trial.trial_id.encode()))  # the same every run
    return rng.normal(0.0, sd, len(trial.t))


def wall(trial: Trial) -> Trial:
    """The novice touches a wall of stiffness k0 only above its start: ``−f2 = k0 max(e, 0)``."""
    assert trial.x2 is not None and trial.k0_nominal is not None
    e = trial.x2 - trial.x2[0]
    return dataclasses.replace(trial, f2=-trial.k0_nominal * np.maximum(e, 0) + _noise(trial))


def quadratic(a: float) -> Callable[[Trial], Trial]:
    """A spring ``−f2 = k0 e (1 + a e / max|e|)``: ``a`` of k0 more at the largest stretch."""

    def change(trial: Trial) -> Trial:
        assert trial.x2 is not None and trial.k0_nominal is not None
        e = trial.x2 - trial.x2[0]
        push = trial.k0_nominal * e * (1 + a * e / np.max(np.abs(e)))
        return dataclasses.replace(trial, f2=-push + _noise(trial))

    return change


def scaled_f2(factor: float) -> Callable[[Trial], Trial]:
    """The novice force sensor reads ``factor`` times the force (a reference off)."""

    def change(trial: Trial) -> Trial:
        assert trial.f2 is not None
        return dataclasses.replace(trial, f2=factor * trial.f2)

    return change


def millimetres(trial: Trial) -> Trial:
    """Every position in mm where the file says m (a mapping without ``scale = 0.001``)."""
    assert trial.x2 is not None
    return dataclasses.replace(
        trial,
        x1=1e3 * trial.x1,
        x2_hat=1e3 * trial.x2_hat,
        x1_tilde=1e3 * trial.x1_tilde,
        x2=1e3 * trial.x2,
    )


def flipped_f2(trial: Trial) -> Trial:
    assert trial.f2 is not None
    return dataclasses.replace(trial, f2=-trial.f2)


def flipped_f1(trial: Trial) -> Trial:
    return dataclasses.replace(trial, f1=-trial.f1)


def wall_recording(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A single device against a rendered one-sided wall (K = 100 N/m, B = −2 N·s/m, only
    for x > 0): three pushes of 0.3–0.5 s to 8–12 mm, free motion between, 1 kHz with
    ±0.5 ms jitter, 0.02 N force noise. Returns the position (m) and the restoring force
    ``−f`` (N)."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.0005, 0.0015, 6000))
    x = -0.015 + 0.004 * np.sin(2 * np.pi * 0.7 * t)
    for start in (1.0, 2.6, 4.2):
        length = rng.uniform(0.3, 0.5) + 0.6
        depth = rng.uniform(0.023, 0.027)
        phase = np.clip((t - start) / length, 0, 1)
        x += depth * np.sin(np.pi * phase) ** 2
    v = np.gradient(x, t)
    contact = x > 0
    force = np.where(contact, 100.0 * x - 2.0 * v, 0.0) + rng.normal(0, 0.02, t.size)
    return x, force


def results_rates(path: Path) -> dict[str, dict[str, tuple[int, int]]]:
    """``{method: {flag: (rows flagged, rows)}}`` of a results file: the driver's own
    flags, as ``dsest estimate`` wrote them."""
    out: dict[str, dict[str, tuple[int, int]]] = {}
    rows = pq.read_table(path, columns=["method", "flags"]).to_pylist()
    for method in sorted({r["method"] for r in rows}):
        mine = [
            set(filter(None, (r["flags"] or "").split(","))) for r in rows if r["method"] == method
        ]
        names = sorted(set().union(*mine))
        out[method] = {f: (sum(f in m for m in mine), len(mine)) for f in names}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--results", type=Path, nargs="+", help="count the flags of results files and stop"
    )
    parser.add_argument("--paper", type=Path, help="a paper-protocol trials file")
    parser.add_argument("--network", type=Path, help="a network-protocol trials file")
    parser.add_argument("--network-every", type=int, default=4, help="every n-th network trial")
    parser.add_argument("--power-every", type=int, default=2, help="every n-th paper trial")
    args = parser.parse_args()
    if args.results:
        for path in args.results:
            for method, flags in results_rates(path).items():
                shown = ", ".join(f"{f} {k}/{n}" for f, (k, n) in flags.items()) or "none"
                print(f"{path.name} {method}: {shown}")
        return
    with tempfile.TemporaryDirectory(dir="/tmp") as tmp:
        paper = args.paper or Path(tmp) / "paper.parquet"
        network = args.network or Path(tmp) / "network.parquet"
        for path, extra in ((paper, []), (network, ["--protocol", "network"])):
            if not path.exists():
                synth = ["dsest", "ingest", "synth", "-q", *extra, "-o", str(path)]
                subprocess.run(synth, check=True)
        t0 = time.perf_counter()
        print_rates("paper protocol: trials flagged (false positives)", tally(read_trials(paper)))
        print_rates(
            f"network protocol (1 in {args.network_every} trials): trials flagged",
            tally(read_trials(network, args.network_every)),
        )
        every = args.power_every
        cases: list[tuple[str, Callable[[Trial], Trial], list[str]]] = [
            ("one-sided wall (-f2 = k0 max(e, 0))", wall, ["one_sided:reference"]),
            ("quadratic spring, a = 0.3", quadratic(0.3), ["misfit:reference"]),
            ("quadratic spring, a = 0.2", quadratic(0.2), ["misfit:reference"]),
            ("quadratic spring, a = 0.1", quadratic(0.1), ["misfit:reference"]),
            ("reference 40 % high (f2 x 1.4)", scaled_f2(1.4), ["ref_gap:ols", "ref_gap:nwls"]),
            ("reference 40 % low (f2 x 0.6)", scaled_f2(0.6), ["ref_gap:ols", "ref_gap:nwls"]),
            (
                "missing mm scale (positions x 1000)",
                millimetres,
                ["implausible_units:expert", "implausible_units:reference"],
            ),
            ("f2 sign flipped", flipped_f2, ["negative:k_ref"]),
            ("f1 sign flipped", flipped_f1, ["negative:k_hat(ols)"]),
        ]
        for title, change, keys in cases:
            counts = tally(read_trials(paper, every), change)
            print_rates(f"paper protocol, {title} (1 in {every} trials): fires", counts, keys)
        fired = [mc.one_sided(*wall_recording(seed)).applies for seed in range(20)]
        print("\nsingle-device one-sided wall recording (K = 100 N/m, B = -2 N·s/m), 20 seeds:")
        print(f"  one_sided fires on {sum(fired)} / {len(fired)}")
        print(f"  e.g. {mc.one_sided(*wall_recording(0)).reason}")
        print(f"\n{time.perf_counter() - t0:.0f} s", file=sys.stderr)


if __name__ == "__main__":
    main()
