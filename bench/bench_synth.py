"""Benchmark the simulator: vectorised stepper vs a plain Python loop, and the whole command.

    .venv/bin/python bench/bench_synth.py              # 3 runs of each, medians
    .venv/bin/python bench/bench_synth.py --runs 5 --baseline-trials 32

1. Stepping the paper protocol (160 trials × 60 000 steps of 1 ms, H-MAN preset
   with friction): :func:`dsest.ingest.synth.plant.simulate`, all trials as
   arrays, against the same scheme (central differences, implicit Coulomb
   friction, linearly interpolated delay) written as a plain Python loop per
   trial over a ring buffer of past positions. The baseline runs on
   ``--baseline-trials`` trials (one per condition and more) and is scaled to 160
   (its cost is exactly linear in trials); its positions are checked against the
   vectorised ones, so both really run the same scheme.
2. ``dsest ingest synth -o FILE`` end to end in a fresh process (interpreter
   start, simulation, Parquet writing) to a new file: wall time and peak
   memory (max RSS); then once more over the existing file.

The machine is shared: quote medians and ratios, not single runs.
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from timing import DSEST

from dsest.ingest.synth.channel import ConstantDelay
from dsest.ingest.synth.plant import simulate
from dsest.ingest.synth.preset import hman
from dsest.ingest.synth.protocol import trial_specs
from dsest.ingest.synth.simulator import dyad_params, realise


# The baseline (a deliberate copy of the plant's scheme, timed against it and checked equal).
def python_loop(m1, b1, m2, b2, fc1, fc2, k, kc, amp, omega, k0, delay, h, n_steps):
    """One trial, the same scheme in plain Python: a ring buffer of past positions."""
    lag = delay / h
    whole = math.floor(lag + 1e-9)
    frac = lag - whole
    if abs(frac) < 1e-9:
        frac = 0.0
    size = whole + 2
    ring1 = [0.0] * size  # past x1 (ring), index j % size
    ring2 = [0.0] * size
    den1, den2 = 1 + h * b1 / (2 * m1), 1 + h * b2 / (2 * m2)
    keep1, keep2 = (1 - h * b1 / (2 * m1)) / den1, (1 - h * b2 / (2 * m2)) / den2
    s1, s2 = h * h / (m1 * den1), h * h / (m2 * den2)
    c1, c2 = s1 * fc1, s2 * fc2
    x1 = x2 = u1 = u2 = 0.0
    out1 = [0.0] * (n_steps + 1)
    out2 = [0.0] * (n_steps + 1)
    sin = math.sin
    for j in range(n_steps):
        ring1[j % size] = x1
        ring2[j % size] = x2
        ja, jb = j - whole, j - whole - 1
        d1 = ring1[ja % size] if ja >= 0 else 0.0  # x1(t - delay) for the novice
        d2 = ring2[ja % size] if ja >= 0 else 0.0  # x2(t - delay) for the expert
        if frac:
            d1 = (1 - frac) * d1 + frac * (ring1[jb % size] if jb >= 0 else 0.0)
            d2 = (1 - frac) * d2 + frac * (ring2[jb % size] if jb >= 0 else 0.0)
        u1 = keep1 * u1 + s1 * (k * (d2 - x1) + kc * (amp * sin(omega * h * j) - x1))
        u2 = keep2 * u2 + s2 * (k * (d1 - x2) - k0 * x2)
        u1 = u1 - min(max(u1, -c1), c1)  # implicit Coulomb friction (soft threshold)
        u2 = u2 - min(max(u2, -c2), c2)
        x1 += u1
        x2 += u2
        out1[j + 1] = x1
        out2[j + 1] = x2
    return np.array(out1), np.array(out2)


def median_time(fn, runs: int) -> tuple[float, list[float]]:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument(
        "--baseline-trials",
        type=int,
        default=16,
        help="Trials the plain loop runs (scaled to 160). Default 16.",
    )
    parser.add_argument("--skip-cli", action="store_true")
    args = parser.parse_args(argv)

    config = hman()
    specs = trial_specs(config)
    n_steps = config.n_samples
    h = config.step_s
    params = dyad_params(config, specs, [realise(config, s) for s in specs])
    delays = ConstantDelay(np.array([s.delay_s for s in specs])).plan()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")

    vec, vec_times = median_time(lambda: simulate(params, delays, h, n_steps), args.runs)
    print(
        f"vectorised stepper, 160 trials x {n_steps} steps: median {vec:.3f} s "
        f"(runs: {', '.join(f'{t:.3f}' for t in vec_times)})"
    )

    # The baseline: one trial per condition first, then more, in the same run.
    order = sorted(range(len(specs)), key=lambda i: (specs[i].repeat, specs[i].trial_id))
    chosen = order[: args.baseline_trials]
    traj = simulate(params, delays, h, n_steps)
    t0 = time.perf_counter()
    worst = 0.0
    for i in chosen:
        p = [
            float(np.asarray(getattr(params, f))[i])
            for f in ("m1", "b1", "m2", "b2", "coulomb1", "coulomb2", "k", "kc", "amplitude")
        ]
        x1, x2 = python_loop(*p, params.omega, float(params.k0[i]), specs[i].delay_s, h, n_steps)
        worst = max(worst, np.abs(x1 - traj.x1(i)).max(), np.abs(x2 - traj.x2(i)).max())
    loop = (time.perf_counter() - t0) / len(chosen) * len(specs)
    print(
        f"plain Python loop + ring buffer: {loop:.1f} s for 160 trials (measured on "
        f"{len(chosen)}, scaled); max |difference| from the vectorised run {worst:.1e} m"
    )
    print(f"speed-up of the vectorised stepper: {loop / vec:.0f}x (target >= 10x)")

    if not args.skip_cli:
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "trials.parquet"
            walls = []
            cmd = [DSEST, "-q", "ingest", "synth", "-o", str(out)]
            for _ in range(args.runs):
                out.unlink(missing_ok=True)  # a new file each time (see the overwrite run)
                t0 = time.perf_counter()
                subprocess.run(cmd, check=True)
                walls.append(time.perf_counter() - t0)
            size = out.stat().st_size
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True)  # replacing the existing 0.5 GB file
            overwrite = time.perf_counter() - t0
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        print(
            f"dsest ingest synth -o FILE (paper protocol, 9.6 M samples, {size / 1e6:.0f} MB): "
            f"median {statistics.median(walls):.2f} s (runs: "
            f"{', '.join(f'{w:.2f}' for w in walls)}; target <= 2.5 s); peak RSS "
            f"{peak:.0f} MB (target < 2048 MB)"
        )
        print(
            f"  the same over the existing file: {overwrite:.2f} s (the atomic rename over "
            f"a 0.5 GB file costs ext4 a flush)"
        )
        print(f"load average {os.getloadavg()[0]:.2f} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
