"""Benchmark ``dsest sweep``: the cost model behind its chunk size, the engines' per-task
overhead, and a sweep of ``--configs`` configurations (short trials) killed mid-way and
resumed, all in one run.

1. Cost of one configuration (:func:`dsest.jobs.sweep.evaluate`) at several trial lengths
   and repeat counts, against the cost model of :func:`dsest.jobs.sweep.estimated_seconds`
   (a fixed part, seconds per internal step and per fitted trial).
2. Per-task overhead of the engines (``--noop`` tasks that do nothing): ``local`` inline,
   ``local`` with 2 worker processes, a 2-worker ``dask.distributed`` LocalCluster.
3. ``dsest sweep`` of a grid of ``--configs`` configurations (1 s at 100 Hz, one trial
   each) with ``--jobs 2``: SIGKILLed once ``--kill-at`` of its parts are published, then
   rerun; the rerun's counts (computed + already done = all), its time, and the results
   against an uninterrupted in-process sweep of the same grid.
4. Plan: trials per second of ``dsest plan`` batches (the simulator steps a task's trials
   together) at 40, 100, 400 and 800 trials per task.

    python bench/bench_sweep.py [--configs 1200] [--kill-at 300] [--noop 1000]
"""

from __future__ import annotations

import argparse
import logging
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from timing import DSEST, timed

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the checkout: tests.builders


def noop(x: int) -> int:
    """The task of the overhead measurement: nothing to do."""
    return x


def cost_model() -> None:
    # Not at the top: the engines' workers (forkserver, dask) re-import this script.
    from dsest.ingest.synth import config as synth_config
    from dsest.jobs.estimate import EstimateConfig
    from dsest.jobs.sweep import estimated_seconds, evaluate, resolved_base

    estimate = EstimateConfig(ci_level=None)
    print("1. one configuration (x axis, one k0 and delay), 3 methods:")
    print(f"   {'length':>7} {'trials':>6} {'steps':>7} {'measured':>9} {'model':>7}")
    evaluate(
        synth_config.validate(
            synth_config.merge(
                resolved_base({}),
                {
                    "duration_s": 1.0,
                    "protocol": {"axes": ["x"], "k0": [60.0], "delays_s": [0.16], "repeats": 1},
                },
            )
        ),
        estimate,
    )  # warm up
    for duration, repeats, rate in (
        (1.0, 1, 100.0),
        (4.0, 1, 100.0),
        (4.0, 8, 100.0),
        (16.0, 2, 100.0),
        (16.0, 16, 100.0),
        (60.0, 10, 1000.0),
    ):
        config = synth_config.validate(
            synth_config.merge(
                resolved_base({}),
                {
                    "duration_s": duration,
                    "sample_rate_hz": rate,
                    "protocol": {
                        "axes": ["x"],
                        "k0": [60.0],
                        "delays_s": [0.16],
                        "repeats": repeats,
                    },
                },
            )
        )
        times = [timed(evaluate, config, estimate)[0] for _ in range(3)]
        steps = config.n_samples * config.substeps
        model = estimated_seconds(config, estimate)
        print(
            f"   {duration:6.0f}s {repeats:6d} {steps:7d} {statistics.median(times):8.3f}s "
            f"{model:6.3f}s"
        )


def overhead(n: int) -> None:
    # Not at the top: the engines' workers (forkserver, dask) re-import this script.
    # distributed: the optional cluster extra
    from distributed import LocalCluster

    from dsest.engine import EngineSpec, open_engine

    logging.getLogger("distributed").setLevel(logging.CRITICAL)  # the cluster's shutdown noise
    items = list(range(n))
    print(f"2. per-task overhead ({n} tasks that do nothing):")
    for name, spec in (("local inline", EngineSpec()), ("local, 2 processes", EngineSpec(jobs=2))):
        with open_engine(spec) as runner:
            list(runner.map(noop, items[:10]))
            t, _ = timed(lambda r=runner: list(r.map(noop, items)))
        print(f"   {name:<22}{t / n * 1e3:8.3f} ms per task")
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        address = cluster.scheduler_address.replace("tcp://", "dask://")
        with open_engine(EngineSpec(scheduler=address)) as runner:
            list(runner.map(noop, items[:10]))
            t, _ = timed(lambda r=runner: list(r.map(noop, items)))
        print(f"   {'dask, 2 workers':<22}{t / n * 1e3:8.3f} ms per task")


def grid_text(configs: int) -> str:
    friction = max(2, configs // 40)
    noise = -(-configs // friction)
    # Not at the top: the engines' workers (forkserver, dask) re-import this script.
    from tests.builders import sweep_grid

    return sweep_grid(
        f'"axis.x.coulomb1" = {[round(0.3 * i / (friction - 1), 6) for i in range(friction)]}\n'
        f'"noise.force_sd" = {[round(0.01 * i, 4) for i in range(noise)]}',
        duration_s=1.0,
    )


def kill_and_resume(configs: int, kill_at: int) -> None:
    # Not at the top: the engines' workers (forkserver, dask) re-import this script.
    import polars as pl

    from dsest.jobs.context import JobContext
    from dsest.jobs.sweep import PARTS, RESULTS, load_grid, sweep

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        grid = root / "grid.toml"
        grid.write_text(grid_text(configs))
        total = load_grid(grid).size
        out = root / "sweep"
        print(
            f"3. dsest sweep of {total} configurations (1 s at 100 Hz, one trial, 3 methods), "
            "--jobs 2:"
        )
        start = time.perf_counter()
        proc = subprocess.Popen(
            [DSEST, "sweep", str(grid), "-o", str(out), "--jobs", "2", "--chunk", "4"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        parts = out / PARTS
        while proc.poll() is None:
            n = len(list(parts.glob("part-*.parquet"))) if parts.exists() else 0
            if n >= kill_at // 4:
                break
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        killed = time.perf_counter() - start
        done = len(list(parts.glob("part-*.parquet")))
        progress = [line for line in proc.stderr.read().splitlines() if "configurations" in line]
        print(
            f"   killed after {killed:.1f} s with {done} parts ({done * 4} configurations); "
            f"its last progress line: {progress[-1] if progress else '(none)'}"
        )
        t, rerun = timed(
            subprocess.run,
            [DSEST, "sweep", str(grid), "-o", str(out), "--jobs", "2"],
            capture_output=True,
            text=True,
        )
        print(f"   rerun: exit {rerun.returncode} in {t:.1f} s: {rerun.stderr.splitlines()[-1]}")
        t_ref, _ = timed(sweep, load_grid(grid), root / "reference", JobContext("bench"), chunk=16)
        same = pl.read_parquet(out / RESULTS).equals(pl.read_parquet(root / "reference" / RESULTS))
        print(f"   uninterrupted in-process sweep (inline): {t_ref:.1f} s; results equal: {same}")


def plan_batches() -> None:
    # Not at the top: the engines' workers (forkserver, dask) re-import this script.
    from dsest.ingest.synth import config as synth_config
    from dsest.jobs.estimate import EstimateConfig
    from dsest.jobs.plan import PlanSpec, PlanTask, fit_trials
    from dsest.jobs.synth import specs_of

    base = synth_config.validate(
        synth_config.merge(synth_config.load(), {"duration_s": 6.0, "sample_rate_hz": 100.0})
    )
    print("4. plan tasks, 6 s trials at 100 Hz, nwls:")
    for experiments in (2, 5, 20, 40):
        spec = PlanSpec(
            k_from=60.0, k_to=72.0, delay_s=0.16, repeats=(10,), experiments=experiments, base=base
        )
        config = spec.protocol_config(6.0)
        task = PlanTask(
            config, tuple(specs_of(config)), EstimateConfig(methods=("nwls",), ci_level=None)
        )
        t, rows = timed(fit_trials, task)
        print(f"   {len(rows):4d} trials per task: {t / len(rows) * 1e3:6.2f} ms per trial")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--configs", type=int, default=1200)
    parser.add_argument("--kill-at", type=int, default=300)
    parser.add_argument("--noop", type=int, default=1000)
    args = parser.parse_args()
    cost_model()
    overhead(args.noop)
    kill_and_resume(args.configs, args.kill_at)
    plan_batches()


if __name__ == "__main__":
    main()
