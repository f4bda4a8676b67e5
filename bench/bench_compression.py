"""Trials-file encodings side by side: ``dsest ingest synth`` writing, ``dsest estimate`` reading.

    .venv/bin/python bench/bench_compression.py                       # paper protocol, 3 rounds
    .venv/bin/python bench/bench_compression.py --protocol network --rounds 1
    .venv/bin/python bench/bench_compression.py --variants none,zstd

Each variant replaces fields of ``dsest.ingest.schema.TRIALS_PARQUET`` (a
:class:`dsest.tableio.ParquetOptions`) in a fresh ``dsest`` process, so the whole
command is timed as a user runs it: interpreter start, simulation, encoding,
the atomic rename. The same file is then read by ``dsest estimate`` (a fresh
process too). Rounds interleave the variants, so load from other jobs on the
machine falls on all of them alike; the table shows medians, the ratio to the
first variant, the file size and the peak RSS (max over rounds).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
from pathlib import Path

from timing import DSEST, run_child

SIGNALS = ["t", "x1", "f1", "x2_hat", "x1_tilde", "x2", "f2"]

#: name -> the :class:`dsest.tableio.ParquetOptions` fields that differ from TRIALS_PARQUET
VARIANTS: dict[str, dict] = {
    # what dsest wrote before: plain, uncompressed, one page per trial column
    "none": {
        "compression": "none",
        "compression_level": None,
        "byte_stream_split": [],
        "data_page_size": 8 << 20,
        "max_rows_per_page": 1 << 20,
    },
    "none-default-pages": {
        "compression": "none",
        "compression_level": None,
        "byte_stream_split": [],
        "data_page_size": None,
        "max_rows_per_page": None,
    },
    "zstd": {
        "compression": "zstd",
        "compression_level": 1,
        "byte_stream_split": [],
        "data_page_size": None,
        "max_rows_per_page": None,
    },
    "zstd-big-pages": {
        "compression": "zstd",
        "compression_level": 1,
        "byte_stream_split": [],
        "data_page_size": 8 << 20,
        "max_rows_per_page": 1 << 20,
    },
    "zstd+bss": {
        "compression": "zstd",
        "compression_level": 1,
        "byte_stream_split": SIGNALS,
        "data_page_size": None,
        "max_rows_per_page": None,
    },
    "zstd3+bss": {
        "compression": "zstd",
        "compression_level": 3,
        "byte_stream_split": SIGNALS,
        "data_page_size": None,
        "max_rows_per_page": None,
    },
    "zstd+bss-forces-big-pages": {
        "compression": "zstd",
        "compression_level": 1,
        "byte_stream_split": ["t", "f1", "f2"],
        "data_page_size": 8 << 20,
        "max_rows_per_page": 1 << 20,
    },
    "lz4+bss": {
        "compression": "lz4",
        "compression_level": None,
        "byte_stream_split": SIGNALS,
        "data_page_size": None,
        "max_rows_per_page": None,
    },
    # whatever TRIALS_PARQUET is in the working tree
    "current": {},
}

#: Runs ``dsest`` with the variant of $DSEST_BENCH_VARIANT patched in.
RUNNER = r"""
import dataclasses, json, os, sys
fields = json.loads(os.environ["DSEST_BENCH_VARIANT"])
fields = {k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()}
from dsest.ingest import schema
if fields:
    schema.TRIALS_PARQUET = dataclasses.replace(schema.TRIALS_PARQUET, **fields)
from dsest.cli.main import main
sys.argv = ["dsest", *sys.argv[1:]]
main()
"""


def timed(args: list[str], variant: str | None = None) -> tuple[float, int, float]:
    """Wall seconds, peak RSS (bytes) and CPU seconds (user + system) of one fresh process.

    CPU time is what load from other jobs changes least: on a shared machine it
    is the steadier comparison, wall time the one a user sees."""
    env = dict(os.environ)
    if variant is not None:
        env["DSEST_BENCH_VARIANT"] = json.dumps(VARIANTS[variant])
        cmd = [sys.executable, "-c", RUNNER, *args]
    else:
        cmd = [DSEST, *args]
    child = run_child(cmd, env)
    return child.seconds, child.peak_rss_bytes, child.cpu_seconds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--protocol", default="paper", choices=["paper", "network"])
    ap.add_argument("--variants", default="none,current")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--no-estimate", action="store_true", help="only time the writing")
    args = ap.parse_args()
    variants = args.variants.split(",")
    write: dict[str, list[float]] = {v: [] for v in variants}
    write_cpu: dict[str, list[float]] = {v: [] for v in variants}
    read_cpu: dict[str, list[float]] = {v: [] for v in variants}
    read: dict[str, list[float]] = {v: [] for v in variants}
    rss_w: dict[str, int] = dict.fromkeys(variants, 0)
    rss_r: dict[str, int] = dict.fromkeys(variants, 0)
    size: dict[str, int] = {}
    with tempfile.TemporaryDirectory(dir=".") as tmp:
        for r in range(args.rounds):
            for v in variants:
                out = Path(tmp) / f"{v}.parquet"
                out.unlink(missing_ok=True)  # a new file each time (no rename over a big one)
                seconds, rss, cpu = timed(
                    ["-q", "ingest", "synth", "--protocol", args.protocol, "-o", str(out)], v
                )
                write[v].append(seconds)
                write_cpu[v].append(cpu)
                rss_w[v] = max(rss_w[v], rss)
                size[v] = out.stat().st_size
                if not args.no_estimate:
                    res = Path(tmp) / f"{v}.results.parquet"
                    res.unlink(missing_ok=True)
                    seconds, rss, cpu = timed(["-q", "estimate", str(out), "-o", str(res)])
                    read[v].append(seconds)
                    read_cpu[v].append(cpu)
                    rss_r[v] = max(rss_r[v], rss)
                print(
                    f"round {r + 1}: {v}: write {write[v][-1]:.2f} s"
                    + ("" if args.no_estimate else f", estimate {read[v][-1]:.2f} s"),
                    file=sys.stderr,
                )
            if r + 1 < args.rounds:
                for v in variants:
                    (Path(tmp) / f"{v}.parquet").unlink(missing_ok=True)
    first = variants[0]
    print(f"\n{args.protocol} protocol, {args.rounds} round(s), medians; ratios against {first}\n")
    print(
        "| variant | ingest synth s | ratio | CPU s | file MB | ratio | peak RSS MB | "
        "estimate s | ratio | CPU s | estimate peak RSS MB |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    med = statistics.median
    for v in variants:
        w, w0 = med(write[v]), med(write[first])
        line = (
            f"| {v} | {w:.2f} | {w / w0:.2f} | {med(write_cpu[v]):.2f} | "
            f"{size[v] / 1e6:.0f} | {size[v] / size[first]:.2f} | {rss_w[v] / 1e6:.0f} | "
        )
        if read[v]:
            e, e0 = med(read[v]), med(read[first])
            line += f"{e:.2f} | {e / e0:.2f} | {med(read_cpu[v]):.2f} | {rss_r[v] / 1e6:.0f} |"
        else:
            line += "– | – | – | – |"
        print(line)
    print(
        "\nruns (s): "
        + "; ".join(
            f"{v}: write {', '.join(f'{x:.2f}' for x in write[v])}"
            + (f" / estimate {', '.join(f'{x:.2f}' for x in read[v])}" if read[v] else "")
            for v in variants
        )
    )


if __name__ == "__main__":
    main()
