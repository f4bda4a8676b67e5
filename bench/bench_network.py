"""The estimators over a packet network: APE across jitter × loss, echo vs fixed-shift observer.

Simulates the H-MAN preset through the packet network (the ``[network]`` keys,
docs/simulator.md), estimates every trial in-process (naive, OLS, NWLS; APE
against the reference fit) and prints, per axis × k0 at the chosen delays:

1. the grid: median APE of each method with the echo and with the fixed-shift
   observer, per jitter × loss, and the median signed error of NWLS;
2. the headline: NWLS (echo) at 160 ms with 30 ms jitter against its
   constant-delay median (the issue's bound: within 1.5x), and how far the
   jitter moved each observer's estimate;
3. variants at 160 ms / 30 ms: shifted-gamma jitter, bursty (Gilbert–Elliott)
   loss, 200 Hz packets, the "last arrival" out-of-order policy;
4. timing: the network model against the constant-delay channel on the same trials.

    .venv/bin/python bench/bench_network.py [--repeats 3] [--delays 0.16] [--seed 0]
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict

import numpy as np

from dsest.estimators.driver import estimate_trial
from dsest.estimators.methods import METHODS
from dsest.ingest.synth.options import config_from_options
from dsest.jobs.estimate import trial_from_table
from dsest.jobs.synth import iter_synth_trials


def run(options: dict, sets: list[str]) -> tuple[dict, float]:
    """APE and signed error per (axis, k0, delay, jitter, loss, observer, method); seconds."""
    config = config_from_options(**options, set_values=sets)
    ape: dict[tuple, list[float]] = defaultdict(list)
    signed: dict[tuple, list[float]] = defaultdict(list)
    t0 = time.perf_counter()
    for table in iter_synth_trials(config):
        trial = trial_from_table(table, "bench")
        cell = (
            trial.axis,
            trial.k0_nominal,
            trial.delay_s,
            table["jitter_sd_s"][0].as_py(),
            table["loss_rate"][0].as_py(),
            table["observer"][0].as_py(),
        )
        for row in estimate_trial(trial):
            ape[cell + (row["method"],)].append(row["ape_pct"])
            signed[cell + (row["method"],)].append(
                100 * (row["k_hat"] - row["k_ref"]) / row["k_ref"]
            )
    return (
        {k: (float(np.median(v)), float(np.median(signed[k]))) for k, v in ape.items()},
        time.perf_counter() - t0,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--delays", default="0,0.16,0.32")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    options = dict(
        axes="x,y", k0="60,120", delays=args.delays, repeats=args.repeats, seed=args.seed
    )
    grid = [
        "network.enabled=true",
        "network.jitter_sd_s=[0, 0.01, 0.03]",
        "network.loss_rate=[0, 0.05, 0.2]",
        "network.observers=['echo','shift']",
    ]
    res, seconds = run(options, grid)
    n_trials = len({k[:6] for k in res}) * args.repeats
    print(f"grid: {n_trials} trials simulated and estimated in {seconds:.1f} s\n")
    groups = sorted({k[:3] for k in res})
    cells = sorted({k[3:5] for k in res})
    print("median APE % (echo / shift); last column: NWLS median signed error % (echo / shift)")
    for axis, k0, delay in groups:
        print(f"\naxis {axis}, k0 {k0:g} N/m, delay {delay * 1e3:g} ms")
        print(
            f"{'jitter ms':>9} {'loss %':>6} "
            + " ".join(f"{m:>13}" for m in METHODS)
            + f" {'nwls signed':>15}"
        )
        for j, loss in cells:
            vals = []
            for m in METHODS:
                e = res[(axis, k0, delay, j, loss, "echo", m)][0]
                s = res[(axis, k0, delay, j, loss, "shift", m)][0]
                vals.append(f"{e:6.2f}/{s:6.2f}")
            se = res[(axis, k0, delay, j, loss, "echo", "nwls")][1]
            ss = res[(axis, k0, delay, j, loss, "shift", "nwls")][1]
            print(
                f"{j * 1e3:9g} {loss * 100:6g} "
                + " ".join(f"{v:>13}" for v in vals)
                + f" {se:+7.2f}/{ss:+7.2f}"
            )
    print(
        "\nheadline: NWLS at 160 ms, jitter 30 ms, no loss (ratio to constant delay; "
        "moved = |change of median signed error|, points)"
    )
    for axis, k0, delay in groups:
        if abs(delay - 0.16) > 1e-9:
            continue
        line = f"  {axis}/{k0:g}:"
        for obs in ("echo", "shift"):
            c_ape, c_sgn = res[(axis, k0, delay, 0.0, 0.0, obs, "nwls")]
            j_ape, j_sgn = res[(axis, k0, delay, 0.03, 0.0, obs, "nwls")]
            line += (
                f"  {obs} {c_ape:.2f} -> {j_ape:.2f} (x{j_ape / c_ape:.2f}, moved "
                f"{abs(j_sgn - c_sgn):.1f})"
            )
        print(line)

    print("\nvariants at 160 ms, jitter 30 ms, loss 20 % (NWLS median APE %, echo / shift; naive)")
    base = [
        "network.jitter_sd_s=[0.03]",
        "network.loss_rate=[0.2]",
        "network.observers=['echo','shift']",
    ]
    variants = {
        "gaussian jitter, independent loss": [],
        "shifted-gamma jitter (shape 2)": ["network.jitter='gamma'"],
        "bursty loss (Gilbert-Elliott, bursts of 4)": ["network.loss_model='gilbert-elliott'"],
        "bursty loss, bursts of 50 packets": [
            "network.loss_model='gilbert-elliott'",
            "network.burst_length=50",
        ],
        "200 Hz packets": ["network.packet_period_s=0.005"],
        "out of order: last arrival": ["network.out_of_order='arrival'"],
    }
    vopts = dict(options, delays="0.16")
    for name, extra in variants.items():
        r, sec = run(vopts, base + extra)
        parts = []
        for axis, k0 in sorted({k[:2] for k in r}):
            e = r[(axis, k0, 0.16, 0.03, 0.2, "echo", "nwls")][0]
            s = r[(axis, k0, 0.16, 0.03, 0.2, "shift", "nwls")][0]
            nv = r[(axis, k0, 0.16, 0.03, 0.2, "echo", "naive")][0]
            parts.append(f"{axis}/{k0:g} {e:.2f}/{s:.2f}; {nv:.2f}")
        print(f"  {name:44s} " + " | ".join(parts) + f"  ({sec:.1f} s)")

    print("\ntiming (same 16 trials x 60 s at 1 kHz, generation only, median of 3):")
    topts = dict(axes="x,y", k0="60,120", delays="0.16,0.32", repeats=2, seed=args.seed)
    for name, sets in (
        ("constant-delay channel", []),
        (
            "packet network, jitter 30 ms, loss 20 %",
            ["network.jitter_sd_s=0.03", "network.loss_rate=0.2"],
        ),
    ):
        cfg = config_from_options(**topts, set_values=sets)
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            for _table in iter_synth_trials(cfg):
                pass
            times.append(time.perf_counter() - t0)
        print(
            f"  {name:42s} {np.median(times):.2f} s  (runs: "
            + ", ".join(f"{t:.2f}" for t in times)
            + ")"
        )


if __name__ == "__main__":
    main()
