"""Benchmark a study on the engines side by side, in one run: ``local`` against a 2-worker
``dask.distributed`` cluster, and what each costs per task.

Makes a study of ``--sessions`` session files, hive-partitioned by subject and session,
each one repeat of the paper protocol (2 axes x 2 k0 x 4 delays: 16 trials of 30 s at
500 Hz) from the simulator; ``--distinct`` of them are simulated with their own seeds
and copied (as real files) to the other partitions, so that the study is made in
seconds. Then, alternating, ``--repeats`` times, estimates the whole study (``force``:
every file) with:

  (a) ``local`` with ``--jobs 2``: two worker processes, started by the run (their start
      is part of its time);
  (b) ``dask://``: the two single-threaded worker processes of a ``LocalCluster`` that
      was started once beforehand, its workers past their first import of dsest (as a
      lab's running scheduler would be);

and once (c) ``local`` inline (one process), the per-worker baseline. Prints the
median wall times, files/s, the share of the workers' time spent inside the tasks,
the dask/local throughput ratio (target >= 0.8), the
per-task overhead of each engine (``--noop`` tasks that do nothing), and the time of a
rerun with nothing to do and of one with one new session.

Then a study of one big file: one paper-protocol session as ``dsest ingest synth -o
study/session=1/trials.parquet`` writes it (160 trials, 200 MB), estimated (``force``),
alternating, ``--repeats`` times each, whole (``trials_per_task=None``: one task) and
split (groups of 16 trials, 10 tasks; the default rule keeps a file this size whole),
with ``local --jobs 2`` and on
the 2-worker cluster, with the stiffness model and with ``--model kb`` (slower fits);
prints the medians, the split/whole speed-ups, and the per-group
overhead: inline (one process, no engine), the file as 160 groups of one trial against
it whole, per extra group.

    python bench/bench_study.py [--sessions 80] [--distinct 4] [--repeats 3] [--noop 2000]
                                [--skip-sessions] [--skip-big]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

from timing import DSEST, timed

from dsest.jobs.context import JobContext

#: The context of the bench's jobs: provenance says "bench", nothing reported.
BENCH = JobContext("bench")


def noop(x: int) -> int:
    """The task of the overhead measurement: nothing to do."""
    return x


def warm(x: int) -> int:
    """Import what a study task imports (a running scheduler's workers have done it once)."""
    import dsest.jobs.study  # noqa: F401 - in the worker: the import is what this task does

    return x


def make_study(root: Path, sessions: int, distinct: int) -> list[Path]:
    """``sessions`` session files under ``root`` (10 sessions per subject)."""
    # Not at the top: the engines' workers (forkserver, dask) re-import this script.
    from dsest.ingest.synth import config as synth_config
    from dsest.ingest.synth.preset import hman, with_protocol
    from dsest.jobs.synth import synth_file

    base = with_protocol(hman(), "paper")
    made: list[Path] = []
    for i in range(sessions):
        subject, session = divmod(i, 10)
        path = root / f"subject=S{subject + 1:02d}" / f"session={session + 1}" / "trials.parquet"
        path.parent.mkdir(parents=True)
        if i < distinct:
            cfg = synth_config.validate(
                synth_config.merge(
                    base,
                    {
                        "seed": i,
                        "duration_s": 30.0,
                        "sample_rate_hz": 500.0,
                        "protocol": {"repeats": 1},
                    },
                )
            )
            synth_file(cfg, path, JobContext(f"bench_study session {i}"))
        else:
            shutil.copyfile(made[i % distinct], path)
        made.append(path)
    return made


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sessions", type=int, default=80)
    parser.add_argument("--distinct", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--noop", type=int, default=2000)
    parser.add_argument(
        "--skip-sessions", action="store_true", help="only the study of one big file"
    )
    parser.add_argument(
        "--skip-big", action="store_true", help="only the study of many session files"
    )
    parser.add_argument(
        "--dask-no-trim",
        action="store_true",
        help="start the big file's cluster without dask's default "
        "MALLOC_TRIM_THRESHOLD_=65536 in the workers' environment",
    )
    args = parser.parse_args()
    # Not at the top: the engines' workers (forkserver, dask) re-import this script.
    from dsest.jobs.estimate import EstimateConfig

    config = EstimateConfig()
    with tempfile.TemporaryDirectory(prefix="bench-study-") as tmp_name:
        tmp = Path(tmp_name)
        if not args.skip_sessions:
            sessions(args, tmp, config)
        if not args.skip_big:
            big_file(args, tmp, config)


def sessions(args: argparse.Namespace, tmp: Path, config: Any) -> None:
    """The study of many session files on both engines (the first part of the bench)."""
    # Not at the top: the engines' workers (forkserver, dask) re-import this script.
    # distributed: the optional cluster extra
    from distributed import LocalCluster

    from dsest.engine import EngineSpec, open_engine
    from dsest.jobs.study import estimate_study

    seconds, files = timed(make_study, tmp / "study", args.sessions, args.distinct)
    size = sum(p.stat().st_size for p in files) / 1e6
    print(
        f"study: {len(files)} session files, {size:.0f} MB, 16 trials each "
        f"(made in {seconds:.1f} s)"
    )
    start, cluster = timed(
        LocalCluster, n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    )
    print(f"dask LocalCluster, 2 workers x 1 thread: started in {start:.1f} s (not counted below)")
    try:
        engines = {
            "local --jobs 2": EngineSpec(jobs=2),
            "dask 2 workers": EngineSpec(
                scheduler=cluster.scheduler_address.replace("tcp://", "dask://")
            ),
        }
        with open_engine(engines["dask 2 workers"]) as runner:
            t, _ = timed(lambda r=runner: list(r.map(warm, list(range(8)))))
        print(f"dask workers' first import of dsest: {t:.1f} s (not counted below)")
        times: dict[str, list[float]] = {name: [] for name in engines}
        busy: dict[str, list[float]] = {name: [] for name in engines}
        for _ in range(args.repeats):
            for name, spec in engines.items():
                out = tmp / name.split()[0]
                t, summary = timed(
                    estimate_study, tmp / "study", out, config, BENCH, spec, force=True
                )
                assert summary.estimated == len(files)
                times[name].append(t)
                # the share of the two workers' wall time spent inside the tasks
                busy[name].append(summary.estimate_seconds / (2 * t))
        t_inline, _ = timed(
            estimate_study, tmp / "study", tmp / "inline", config, BENCH, EngineSpec(), force=True
        )

        print(f"\n{'engine':<18}{'median s':>10}{'files/s':>10}{'in tasks':>10}  (runs: s)")
        rate = {}
        for name, ts in [*times.items(), ("local inline", [t_inline])]:
            med = statistics.median(ts)
            rate[name] = len(files) / med
            share = f"{statistics.median(busy[name]):>9.0%}" if name in busy else f"{'':>9}"
            print(
                f"{name:<18}{med:>10.2f}{rate[name]:>10.1f} {share}  "
                f"({', '.join(f'{t:.2f}' for t in ts)})"
            )
        ratio = rate["dask 2 workers"] / rate["local --jobs 2"]
        print(f"\ndask / local throughput: {ratio:.2f} (target >= 0.80)")
        print(
            f"per-worker throughput (inline, one process): {rate['local inline']:.1f} "
            f"files/s = {rate['local inline'] * 16:.0f} trials/s"
        )

        print(f"\nper-task overhead ({args.noop} tasks that do nothing, 2 workers):")
        items = list(range(args.noop))
        for name, spec in engines.items():
            with open_engine(spec) as runner:
                t, _ = timed(lambda r=runner: list(r.map(noop, items)))
            print(
                f"  {name:<18}{t / args.noop * 1e3:8.3f} ms per task "
                f"(including the pool's start for local)"
            )

        t_skip, summary = timed(
            estimate_study, tmp / "study", tmp / "local", config, BENCH, engines["local --jobs 2"]
        )
        assert summary.estimated == 0
        print(
            f"\nrerun, nothing to do: {t_skip:.2f} s for {len(files)} files "
            f"({t_skip / len(files) * 1e3:.1f} ms per file: footer + SHA-256)"
        )
        extra = tmp / "study" / "subject=S99" / "session=1" / "trials.parquet"
        extra.parent.mkdir(parents=True)
        shutil.copyfile(files[0], extra)
        t_one, summary = timed(
            estimate_study, tmp / "study", tmp / "local", config, BENCH, engines["local --jobs 2"]
        )
        assert summary.estimated == 1
        print(f"rerun with one new session: {t_one:.2f} s")
    finally:
        cluster.close()


def big_file(args: argparse.Namespace, tmp: Path, config: Any) -> None:
    """One 160-trial paper-protocol file, whole and split, local and dask."""
    # Not at the top: the engines' workers (forkserver, dask) re-import this script.
    # distributed: the optional cluster extra
    import pyarrow.parquet as pq
    from distributed import LocalCluster

    from dsest.engine import EngineSpec, open_engine
    from dsest.jobs.study import estimate_study, trial_groups

    per_group = 16  # trials per task: the default rule would keep this 9.6 M-sample file whole

    root = tmp / "big"
    trials = root / "study" / "session=1" / "trials.parquet"
    trials.parent.mkdir(parents=True)
    seconds, _ = timed(
        subprocess.run, [DSEST, "ingest", "synth", "-o", str(trials), "-q"], check=True
    )
    n = pq.read_metadata(trials).num_row_groups
    groups = trial_groups(trials, per_group) or []
    if args.dask_no_trim:  # the nanny's default environment but for the malloc setting
        import dask  # the optional cluster extra

        environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ"))
        environ.pop("MALLOC_TRIM_THRESHOLD_", None)
        dask.config.set({"distributed.nanny.pre-spawn-environ": environ})
        print("dask workers without MALLOC_TRIM_THRESHOLD_")
    print(
        f"\nbig file: {n} trials, {trials.stat().st_size / 1e6:.0f} MB (made in "
        f"{seconds:.1f} s); split into {len(groups)} groups of "
        f"{sorted({len(g) for g in groups})} trials"
    )
    start, cluster = timed(
        LocalCluster, n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    )
    print(
        f"dask LocalCluster, 2 workers x 1 thread: started in {start:.1f} s "
        f"(not counted below); load average (1 min) {os.getloadavg()[0]:.1f}"
    )
    try:
        address = cluster.scheduler_address.replace("tcp://", "dask://")
        with open_engine(EngineSpec(scheduler=address)) as runner:
            list(runner.map(warm, list(range(8))))
        runs = {
            "local --jobs 2, whole": (EngineSpec(jobs=2), None),
            "local --jobs 2, split": (EngineSpec(jobs=2), per_group),
            "dask 2 workers, whole": (EngineSpec(scheduler=address), None),
            "dask 2 workers, split": (EngineSpec(scheduler=address), per_group),
        }
        models = {"k": config, "kb": replace(config, model="kb")}  # kb: slower fits
        times: dict[str, list[float]] = {f"{m} {name}": [] for m in models for name in runs}
        for _ in range(args.repeats):
            for m, model_config in models.items():
                for name, (spec, per_task) in runs.items():
                    t, summary = timed(
                        estimate_study,
                        root / "study",
                        root / "out",
                        model_config,
                        BENCH,
                        spec,
                        force=True,
                        trials_per_task=per_task,
                    )
                    assert summary.trials == n
                    times[f"{m} {name}"].append(t)
        print(f"\n{'model, engine, file':<28}{'median s':>10}{'trials/s':>10}  (runs: s)")
        med = {name: statistics.median(ts) for name, ts in times.items()}
        for name, ts in times.items():
            print(
                f"{name:<28}{med[name]:>10.2f}{n / med[name]:>10.0f}  "
                f"({', '.join(f'{t:.2f}' for t in ts)})"
            )
        for m in models:
            for engine in ("local --jobs 2", "dask 2 workers"):
                print(
                    f"speed-up of splitting, --model {m}, {engine}: "
                    f"{med[f'{m} {engine}, whole'] / med[f'{m} {engine}, split']:.2f}x"
                )
        # The cost of a group: inline (no engine), 160 groups of one trial against one task.
        inline: dict[str, list[float]] = {"whole": [], "groups of 1": []}
        for _ in range(args.repeats):
            for name, per_task in (("whole", None), ("groups of 1", 1)):
                t, _ = timed(
                    estimate_study,
                    root / "study",
                    root / "inline",
                    config,
                    BENCH,
                    EngineSpec(),
                    force=True,
                    trials_per_task=per_task,
                )
                inline[name].append(t)
        whole, ones = (statistics.median(inline[k]) for k in ("whole", "groups of 1"))
        print(
            f"inline, one task {whole:.2f} s, {n} groups of one trial {ones:.2f} s: "
            f"{(ones - whole) / (n - 1) * 1e3:.1f} ms per extra group (opening the file "
            "and its footer, handing the fits back), plus the engine's per-task cost"
        )
        print(
            f"load average (1 min) at the end: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
        )
    finally:
        cluster.close()


if __name__ == "__main__":
    main()
