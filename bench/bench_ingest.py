"""Benchmark ``dsest ingest csv|mcap`` against the baselines a user would write, in one run.

Generates hardware-style logs once (the simulator's trials through ``emit_logs``
for CSV and ROS 2 MCAP; JSON MCAP written here with the ``mcap`` writer), then
times, each in a fresh process, alternating, ``--repeats`` times:

  CSV (samples = rows of all log files):
    (s) steady state: a second in-process run of the ingest job (no interpreter start
        or imports), its CPU time, one polars thread;
    (a) ``dsest ingest csv --manifest ... --jobs 1`` with POLARS_MAX_THREADS=1 (one core);
    (b) the same with ``--jobs 2`` and polars' default threads (the whole machine);
    (c) baseline: the stdlib ``csv`` module + numpy interpolation, one core.
  JSON MCAP (messages = MCAP message records read):
    (d) ``dsest ingest mcap --manifest ... --jobs 1``;
    (e) baseline: ``mcap``'s ``iter_decoded_messages`` in log-time order with a JSON
        decoder factory and per-message field access, then the same interpolation.
  ROS 2 MCAP (CDR, decoded by mcap-ros2-support; no target, for the record):
    (f) ``dsest ingest mcap --manifest ... --jobs 1``.

Each dsest run writes a full trials file (Parquet, provenance with SHA-256 of
every input), so the times are end to end, interpreter start included. Prints
medians of wall time and of CPU time (user + sys of the process and its
workers, from getrusage): samples per CPU second is the per-core throughput,
and unlike wall time it does not depend on what else the machine is running.

    python bench/bench_ingest.py [--trials 160] [--mcap-trials 32] [--duration 60] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import polars as pl
from mcap.reader import make_reader
from mcap.writer import Writer
from timing import DSEST

CSV_BASELINE = """
import csv, sys, numpy as np, pyarrow as pa, pyarrow.parquet as pq
from pathlib import Path
man = Path(sys.argv[1]); folder = man.parent
rows = list(csv.DictReader(open(man)))
tables = []
def load(path, cols):
    with open(path, newline="") as fh:
        r = csv.reader(fh); head = next(r); idx = [head.index(c) for c in cols]
        data = np.array([[float(row[i]) for i in idx] for row in r])
    return data
for row in rows:
    ax = row["axis"]
    e = load(folder / row["expert"], ["time_ms", f"pos_{ax}_mm", f"force_{ax}_N",
                                      f"remote_pos_{ax}_mm"])
    n = load(folder / row["novice"], ["time_ms", f"pos_{ax}_mm", f"sensor_force_{ax}_N"])
    te, tn = e[:, 0] / 1e3, n[:, 0] / 1e3 + float(row["novice_offset_s"])
    grid = np.arange(te[0], min(te[-1], tn[-1]), np.median(np.diff(te)))
    d = float(row["delay_s"])
    cols = {"t": grid - grid[0], "x1": np.interp(grid, te, e[:, 1] / 1e3),
            "f1": np.interp(grid, te, e[:, 2]), "x2_hat": np.interp(grid, te, e[:, 3] / 1e3),
            "x1_tilde": np.interp(grid - 2 * d, te, e[:, 1] / 1e3, left=0.0),
            "x2": np.interp(grid, tn, n[:, 1] / 1e3), "f2": -np.interp(grid, tn, n[:, 2])}
    tables.append(pa.table({"trial_id": [row["trial_id"]] * grid.size, **cols}))
pq.write_table(pa.concat_tables(tables), sys.argv[2])
"""

MCAP_BASELINE = """
import json, sys, numpy as np, pyarrow as pa, pyarrow.parquet as pq
from pathlib import Path
from mcap.decoder import DecoderFactory
from mcap.reader import make_reader
class Json(DecoderFactory):
    def decoder_for(self, encoding, schema):
        return json.loads if encoding == "json" else None
man = Path(sys.argv[1]); folder = man.parent
import csv
tables = []
def load(path, fields):
    out = {}
    with open(path, "rb") as fh:
        r = make_reader(fh, decoder_factories=[Json()])
        for schema, channel, message, msg in r.iter_decoded_messages():
            if channel.topic not in fields: continue
            st = msg["header"]["stamp"]
            v = msg
            for part in fields[channel.topic].split("."): v = v[part]
            out.setdefault(channel.topic, []).append((st["sec"] + st["nanosec"] * 1e-9, v))
    return {k: np.array(v) for k, v in out.items()}
for row in csv.DictReader(open(man)):
    ax = row["axis"]
    e = load(folder / row["expert"], {"/expert/pose": f"pose.position.{ax}",
                                      "/expert/wrench": f"wrench.force.{ax}",
                                      "/expert/remote": f"point.{ax}"})
    n = load(folder / row["novice"], {"/novice/state": "position"})
    te = e["/expert/pose"][:, 0]
    tn = n["/novice/state"][:, 0] + float(row["novice_offset_s"])
    grid = np.arange(te[0], min(te[-1], tn[-1]), np.median(np.diff(te)))
    d = float(row["delay_s"])
    cols = {"t": grid - grid[0], "x1": np.interp(grid, te, e["/expert/pose"][:, 1]),
            "f1": np.interp(grid, *e["/expert/wrench"].T),
            "x2_hat": np.interp(grid, *e["/expert/remote"].T),
            "x1_tilde": np.interp(grid - 2 * d, te, e["/expert/pose"][:, 1], left=0.0),
            "x2": np.interp(grid, tn, n["/novice/state"][:, 1])}
    tables.append(pa.table({"trial_id": [row["trial_id"]] * grid.size, **cols}))
pq.write_table(pa.concat_tables(tables), sys.argv[2])
"""

STEADY = """
import sys, time
from dsest.ingest.manifest import TrialDefaults
from dsest.jobs.context import JobContext
from dsest.jobs.ingest_logs import IngestConfig, ingest_files
fmt, manifest, out = sys.argv[1:4]
mapping = manifest.rsplit("/", 1)[0] + "/mapping.toml"
context = JobContext("bench")
ingest_files(mapping, out, IngestConfig(fmt), context, manifest=manifest)  # warm-up
cpu = time.process_time()
ingest_files(mapping, out, IngestConfig(fmt), context, manifest=manifest)
print(time.process_time() - cpu)
"""

#: The mapping of this bench's own JSON MCAP layout (not emit_logs' ROS 2 topics).
JSON_MAPPING = """
[[source]]
name = "expert"
role = "expert"
format = "mcap"
time = { field = "header.stamp" }
x1 = { topic = "/expert/pose", field = "pose.position.{axis}" }
f1 = { topic = "/expert/wrench", field = "wrench.force.{axis}" }
x2_hat = { topic = "/expert/remote", field = "point.{axis}" }

[[source]]
name = "novice"
role = "novice"
format = "mcap"
time = { field = "header.stamp" }
x2 = { topic = "/novice/state", field = "position" }
f2 = { topic = "/novice/state", field = "effort" }
"""


def _synth(folder: Path, trials: int, duration: float, fmt: str) -> Path:
    """Simulated trials (axes x2 x k0 x2 x 4 delays x repeats) emitted as ``fmt`` logs."""
    repeats = max(1, trials // 16)
    subprocess.run(
        [
            DSEST,
            "-q",
            "ingest",
            "synth",
            "--repeats",
            str(repeats),
            "--duration",
            str(duration),
            "--emit-logs",
            str(folder / fmt),
            "--log-format",
            fmt,
            "-o",
            str(folder / f"direct_{fmt}.parquet"),
        ],
        check=True,
    )
    return folder / fmt / "manifest.csv"


def _json_logs(folder: Path, csv_manifest: Path) -> Path:
    """JSON MCAP versions of the emitted CSV logs (same instants and values)."""
    out = folder / "json"
    out.mkdir()
    rows = pl.read_csv(csv_manifest).to_dicts()
    for row in rows:
        ax = row["axis"]
        e = pl.read_csv(csv_manifest.parent / row["expert"])
        n = pl.read_csv(csv_manifest.parent / row["novice"])
        for name, frame, topics in (
            (
                "expert",
                e,
                {
                    "/expert/pose": ("pose", "position", f"pos_{ax}_mm", 1e-3),
                    "/expert/wrench": ("wrench", "force", f"force_{ax}_N", 1.0),
                    "/expert/remote": ("point", None, f"remote_pos_{ax}_mm", 1e-3),
                },
            ),
            ("novice", n, {"/novice/state": None}),
        ):
            path = out / f"{row['trial_id']}_{name}.mcap"
            with open(path, "wb") as fh:
                w = Writer(fh)
                w.start()
                ids = {t: w.register_channel(t, "json", 0) for t in topics}
                stamps = (frame["time_ms"].to_numpy() * 1e6).astype(np.int64) + 1_700 * 10**15
                columns = {c: frame[c].to_numpy() for c in frame.columns}
                for i, ns in enumerate(stamps.tolist()):
                    header = {
                        "stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9},
                        "frame_id": "base",
                    }
                    for topic, spec in topics.items():
                        if spec is None:
                            msg = {
                                "header": header,
                                "position": columns[f"pos_{ax}_mm"][i] * 1e-3,
                                "effort": -columns[f"sensor_force_{ax}_N"][i],
                            }
                        else:
                            outer, inner, col, scale = spec
                            vec = {"x": 0.0, "y": 0.0, "z": 0.0}
                            vec[ax] = columns[col][i] * scale
                            msg = {"header": header, outer: {inner: vec} if inner else vec}
                        w.add_message(
                            ids[topic], log_time=ns, publish_time=ns, data=json.dumps(msg).encode()
                        )
                w.finish()
            row[name] = path.name
    pl.DataFrame(rows).write_csv(out / "manifest.csv")
    (out / "mapping.toml").write_text(JSON_MAPPING)
    return out / "manifest.csv"


def _rows(manifest: Path) -> int:
    m = pl.read_csv(manifest)
    return sum(
        pl.read_csv(manifest.parent / f, columns=[0]).height
        for f in m["expert"].to_list() + m["novice"].to_list()
    )


def _messages(manifest: Path) -> int:
    m = pl.read_csv(manifest)
    total = 0
    for f in m["expert"].to_list() + m["novice"].to_list():
        with open(manifest.parent / f, "rb") as fh:
            total += make_reader(fh).get_summary().statistics.message_count
    return total


def _time(cmd: list[str], env: dict[str, str]) -> tuple[float, float]:
    """(wall s, CPU s = user + sys of the child and its workers) of one fresh run."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--trials",
        type=int,
        default=160,
        help="CSV trials (a multiple of 16; 160 = the paper's protocol)",
    )
    parser.add_argument(
        "--mcap-trials", type=int, default=32, help="MCAP trials (JSON and ROS 2; a multiple of 16)"
    )
    parser.add_argument("--duration", type=float, default=60.0, help="trial length, s")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--skip-ros2", action="store_true")
    parser.add_argument("--csv-only", action="store_true", help="only the CSV runs")
    args = parser.parse_args()
    one_core = {**os.environ, "POLARS_MAX_THREADS": "1", "OMP_NUM_THREADS": "1"}
    machine = dict(os.environ)
    with tempfile.TemporaryDirectory(prefix="bench_ingest_") as tmp:
        folder = Path(tmp)
        t0 = time.perf_counter()
        csv_manifest = _synth(folder, args.trials, args.duration, "csv")
        subset = folder / "subset"
        subset.mkdir()
        pl.read_csv(csv_manifest).head(args.mcap_trials).with_columns(
            (pl.lit(str(csv_manifest.parent) + "/") + pl.col(c)).alias(c)
            for c in ("expert", "novice")
        ).write_csv(subset / "manifest.csv")
        json_manifest = None if args.csv_only else _json_logs(folder, subset / "manifest.csv")
        ros_manifest = (
            None
            if args.skip_ros2 or args.csv_only
            else _synth(folder / "subset", args.mcap_trials, args.duration, "mcap")
        )
        print(f"generated logs in {time.perf_counter() - t0:.1f} s")
        n_rows = _rows(csv_manifest)
        n_json = 0 if json_manifest is None else _messages(json_manifest)
        n_ros = 0 if ros_manifest is None else _messages(ros_manifest)
        out = str(folder / "out.parquet")

        def baseline(code: str, manifest: Path) -> list[str]:
            script = folder / f"baseline_{manifest.parent.name}.py"
            script.write_text(code)
            return [sys.executable, str(script), str(manifest), out]

        def ingest(fmt, manifest, jobs):
            return [
                DSEST,
                "-q",
                "ingest",
                fmt,
                "--manifest",
                str(manifest),
                "--mapping",
                str(manifest.parent / "mapping.toml"),
                "--jobs",
                str(jobs),
                "-o",
                out,
            ]

        runs = {
            "(a) dsest ingest csv, 1 core": (ingest("csv", csv_manifest, 1), one_core, n_rows),
            "(b) dsest ingest csv --jobs 2": (ingest("csv", csv_manifest, 2), machine, n_rows),
            "(c) baseline csv module + numpy": (
                baseline(CSV_BASELINE, csv_manifest),
                one_core,
                n_rows,
            ),
        }
        if json_manifest is not None:
            runs["(d) dsest ingest mcap (JSON), 1 core"] = (
                ingest("mcap", json_manifest, 1),
                one_core,
                n_json,
            )
            runs["(e) baseline mcap iter_decoded_messages"] = (
                baseline(MCAP_BASELINE, json_manifest),
                one_core,
                n_json,
            )
        if ros_manifest is not None:
            runs["(f) dsest ingest mcap (ROS 2 CDR), 1 core"] = (
                ingest("mcap", ros_manifest, 1),
                one_core,
                n_ros,
            )
        times: dict[str, list[tuple[float, float]]] = {k: [] for k in runs}
        for _ in range(args.repeats):
            for name, (cmd, env, _) in runs.items():
                times[name].append(_time(cmd, env))
        print(
            f"{args.trials} CSV / {args.mcap_trials} MCAP trials x {args.duration:g} s: "
            f"{n_rows:,} CSV rows, {n_json:,} JSON messages, {n_ros:,} ROS 2 messages; "
            f"median of {args.repeats}, fresh process each (startup included)"
        )
        print(f"  {'':44s} {'wall':>7s}   {'CPU':>6s}   per wall s   per CPU s (= per core)")
        med: dict[str, tuple[float, float]] = {}
        for name, (_, _, count) in runs.items():
            wall = statistics.median(w for w, _ in times[name])
            cpu = statistics.median(c for _, c in times[name])
            med[name] = (wall, cpu)
            unit = "samples" if "csv" in name else "messages"
            print(
                f"  {name:44s} {wall:6.2f} s {cpu:6.2f} s   {count / wall / 1e6:6.3f} M   "
                f"{count / cpu / 1e6:6.3f} M {unit}/s"
            )
        a = med["(a) dsest ingest csv, 1 core"]
        c = med["(c) baseline csv module + numpy"]
        steady = sorted(
            float(
                subprocess.run(
                    [sys.executable, "-c", STEADY, "csv", str(csv_manifest), out],
                    env=one_core,
                    check=True,
                    capture_output=True,
                    text=True,
                ).stdout
            )
            for _ in range(args.repeats)
        )
        s_cpu = statistics.median(steady)
        print(
            f"  {'(s) ingest job in-process, warm, 1 core':44s} {'':8s} {s_cpu:6.2f} s   "
            f"{'':10s} {n_rows / s_cpu / 1e6:6.3f} M samples/s"
        )
        print(
            f"  CSV: dsest {c[0] / a[0]:.1f}x faster than the baseline; per core "
            f"{n_rows / a[1] / 1e6:.2f} M samples/s end to end, {n_rows / s_cpu / 1e6:.2f} M "
            f"steady state (target >= 2): end to end "
            f"{'met' if n_rows / a[1] >= 2e6 else 'NOT met'}, steady state "
            f"{'met' if n_rows / s_cpu >= 2e6 else 'NOT met'}"
        )
        if json_manifest is None:
            return
        d = med["(d) dsest ingest mcap (JSON), 1 core"]
        e = med["(e) baseline mcap iter_decoded_messages"]
        print(
            f"  JSON MCAP: dsest {e[0] / d[0]:.1f}x faster than the baseline; "
            f"{n_json / d[0] / 1e3:.0f} k messages/s wall, {n_json / d[1] / 1e3:.0f} k per "
            f"CPU s (target >= 100 k): {'met' if n_json / d[0] >= 1e5 else 'NOT met'}"
        )


if __name__ == "__main__":
    main()
