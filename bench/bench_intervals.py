"""What intervals and diagnostics cost ``dsest estimate``, side by side in one run.

Makes the paper protocol's trials file (``dsest ingest synth``, 160 trials x 60 000
samples) unless ``--trials`` gives one, then times, each in a fresh process,
alternating, ``--repeats`` times:

  (a) ``dsest estimate trials.parquet -o r.parquet`` (intervals and diagnostics: the default);
  (b) the same with ``--ci none`` (no intervals);
  (c) the same with ``--offsets fit``.

Prints the medians and the ratios (a)/(b) and (c)/(b). Targets: (a) <= 2.5 s and
(a)/(b) <= 2.

    python bench/bench_intervals.py [--repeats 7] [--trials FILE]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

from timing import DSEST

VARIANTS = {
    "intervals + diagnostics": [],
    "--ci none": ["--ci", "none"],
    "--offsets fit": ["--offsets", "fit"],
}


def timed(args: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(args, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--trials", type=Path, default=None)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        trials = args.trials
        if trials is None:
            trials = Path(tmp) / "trials.parquet"
            subprocess.run([DSEST, "-q", "ingest", "synth", "-o", str(trials)], check=True)
        out = Path(tmp) / "r.parquet"
        base = [DSEST, "-q", "estimate", str(trials), "-o", str(out)]
        timed(base)  # warm the page cache
        times: dict[str, list[float]] = {name: [] for name in VARIANTS}
        for _ in range(args.repeats):
            for name, extra in VARIANTS.items():
                times[name].append(timed(base + extra))
    med = {name: statistics.median(v) for name, v in times.items()}
    print(
        f"dsest estimate on {trials.name if args.trials else 'the paper protocol'}, "
        f"medians of {args.repeats} alternating runs:"
    )
    for name, m in med.items():
        print(f"  {name:26s} {m:6.2f} s   (min {min(times[name]):.2f}, max {max(times[name]):.2f})")
    none = med["--ci none"]
    print(
        f"  intervals + diagnostics / --ci none: {med['intervals + diagnostics'] / none:.2f}x "
        "(target <= 2x; <= 2.5 s)"
    )
    print(f"  --offsets fit / --ci none:           {med['--offsets fit'] / none:.2f}x")


if __name__ == "__main__":
    main()
