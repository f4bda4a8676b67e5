"""``dsest sweep``: the command line, exit codes, progress, and a sweep killed with SIGKILL then
resumed (equal to an uninterrupted one)."""

import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import polars as pl
from click.testing import CliRunner
from distributed import LocalCluster

from dsest import manifest
from dsest.cli.main import cli
from dsest.jobs.context import JobContext
from dsest.jobs.sweep import PARTS, RESULTS, load_grid, sweep

DSEST = shutil.which("dsest") or str(Path(sys.executable).parent / "dsest")

#: A one-trial protocol of DURATION seconds at 100 Hz, the base of the test grids.
BASE = """
[base]
duration_s = DURATION
sample_rate_hz = 100.0
[base.protocol]
axes = ["x"]
k0 = [60.0]
delays_s = [0.16]
repeats = 1
"""

SMALL = (
    BASE.replace("DURATION", "2.0")
    + """
[grid]
axis.x.coulomb1 = [0.0, 0.1]
"noise.force_sd" = [0.05, 0.3]

[estimate]
methods = ["naive", "nwls"]
"""
)


def _invoke(*args):
    return CliRunner().invoke(cli, ["sweep", *map(str, args)])


def test_sweep_writes_the_folder_and_a_rerun_computes_nothing(tmp_path):
    grid = tmp_path / "g.toml"
    grid.write_text(SMALL)
    out = tmp_path / "sweep"
    first = _invoke(grid, "-o", out)
    assert first.exit_code == 0, first.output
    assert "sweep: 4/4 configurations" in first.output  # progress on stderr
    assert "4 configurations (4 computed" in first.output
    results = pl.read_parquet(out / RESULTS)
    assert results.height == 4 * 2 and set(results["method"]) == {"naive", "nwls"}
    assert {
        "summary.csv",
        "summary.md",
        "ape_axis.x.coulomb1.png",
        "ape_noise.force_sd.png",
        PARTS,
    } <= {p.name for p in out.iterdir()}
    again = _invoke(grid, "-o", out, "-q")
    assert again.exit_code == 0 and again.output == ""
    assert pl.read_parquet(out / RESULTS).equals(results)
    forced = _invoke(grid, "-o", out, "--force")
    assert forced.exit_code == 0 and "(4 computed" in forced.output


def test_a_dask_scheduler_gives_the_same_results(tmp_path):
    grid = tmp_path / "g.toml"
    grid.write_text(SMALL)
    assert _invoke(grid, "-o", tmp_path / "local", "-q").exit_code == 0
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, protocol="tcp", dashboard_address=None
    ) as cluster:
        address = cluster.scheduler_address.replace("tcp://", "dask://")
        result = _invoke(grid, "-o", tmp_path / "dask", "--scheduler", address, "--chunk", 1)
    assert result.exit_code == 0, result.output
    assert "4 computed in 4 tasks" in result.output
    assert pl.read_parquet(tmp_path / "dask" / RESULTS).equals(
        pl.read_parquet(tmp_path / "local" / RESULTS)
    )


def test_usage_errors_exit_2_in_one_line_and_write_nothing(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(SMALL.replace("axis.x.coulomb1", "axis.x.friction"))
    good = tmp_path / "good.toml"
    good.write_text(SMALL)
    cases = [
        ((bad, "-o", tmp_path / "a"), "error: grid: "),
        ((tmp_path / "missing.toml", "-o", tmp_path / "b"), "no such file"),
        ((good, "-o", tmp_path / "c.parquet"), "error: --output: a sweep is a folder"),
        ((good, "-o", tmp_path / "d", "--scheduler", "slurm"), "error: --scheduler: "),
        (
            (good, "-o", tmp_path / "e", "--workers", "3"),
            "error: --workers: applies to the slurm scheduler only",
        ),
    ]
    for args, message in cases:
        result = _invoke(*args)
        assert result.exit_code == 2, (args, result.output)
        assert message in result.output and len(result.output.strip().splitlines()) == 1
        assert "Traceback" not in result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml", "good.toml"]


KILL = (
    BASE.replace("DURATION", "1.0")
    + """
[grid]
"axis.x.coulomb1" = [0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.09, 0.1, 0.12]
"noise.force_sd" = [0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35]
"""
)


def test_sigkill_mid_sweep_then_rerun_equals_an_uninterrupted_sweep(tmp_path):
    grid = tmp_path / "kill.toml"
    grid.write_text(KILL)
    reference = tmp_path / "reference"
    sweep(load_grid(grid), reference, JobContext("test"), chunk=1)
    out = tmp_path / "sweep"
    mine = {"notes.txt": b"mine", f"{PARTS}/notes.txt": b"mine", "index.html": b"mine"}
    for name, data in mine.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_bytes(data)
    proc = subprocess.Popen(
        [DSEST, "sweep", str(grid), "-o", str(out), "--chunk", "1", "--jobs", "2"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    parts = out / PARTS
    deadline = time.monotonic() + 120
    done = 0
    while time.monotonic() < deadline and done < 20 and proc.poll() is None:
        time.sleep(0.01)
        done = len(list(parts.glob("part-*.parquet"))) if parts.exists() else 0
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    at_kill = len(list(parts.glob("part-*.parquet")))
    assert proc.returncode == -signal.SIGKILL and 20 <= at_kill < 96, at_kill
    assert not (out / RESULTS).exists()
    # The workers end with their parent; one that was publishing a part at that instant
    # may still land it (whole: parts are published atomically), then nothing more comes.
    time.sleep(0.5)
    landed = len(list(parts.glob("part-*.parquet")))
    assert at_kill <= landed <= at_kill + 2  # --jobs 2
    time.sleep(0.5)
    assert len(list(parts.glob("part-*.parquet"))) == landed
    at_kill = landed
    rerun = subprocess.run(
        [DSEST, "sweep", str(grid), "-o", str(out), "--jobs", "2"], capture_output=True, text=True
    )
    assert rerun.returncode == 0, rerun.stderr
    assert f"{96 - at_kill} computed" in rerun.stderr
    assert f"{at_kill} already done" in rerun.stderr
    assert pl.read_parquet(out / RESULTS).equals(pl.read_parquet(reference / RESULTS))
    assert {name: (out / name).read_bytes() for name in mine} == mine  # the user's files
    # no temporaries left (the manifest, the record of what dsest wrote, is no temporary)
    assert [p.name for p in out.rglob(".*") if p.is_file()] == [manifest.NAME]
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no lock


def test_absurd_grids_are_refused_at_once_with_the_estimate(tmp_path):
    """Before: a 10**10-configuration grid ran on, ``[sample] n = 10**12`` ended in a
    MemoryError (exit 1); here the child has 3 GiB and 30 s at most."""
    from tests.bounded import bounded_run

    keys = [
        "noise.force_sd",
        "noise.k0_spread",
        "noise.friction_spread",
        "axis.x.coulomb1",
        "axis.x.coulomb2",
        "axis.y.coulomb1",
        "axis.y.coulomb2",
        "noise.position_sd",
        "axis.x.m1",
        "axis.y.m1",
    ]

    def levels(key: str) -> str:
        return ", ".join(f"{(1.0 if '.m1' in key else 0.0) + 0.01 * i:g}" for i in range(1, 11))

    huge = (
        BASE.replace("DURATION", "2.0")
        + "[grid]\n"
        + "".join(f'"{k}" = [{levels(k)}]\n' for k in keys)
    )
    sample = BASE.replace("DURATION", "2.0") + (
        '[sample]\nn = 1000000000000\n[sample.ranges]\n"noise.force_sd" = [0.0, 0.5]\n'
    )
    for name, text, start in (
        ("huge.toml", huge, "[grid]: 10,000,000,000 configurations (10 x 10 x"),
        ("sample.toml", sample, "[sample] n: 1,000,000,000,000 configurations"),
    ):
        grid = tmp_path / name
        grid.write_text(text)
        done = bounded_run([DSEST, "sweep", str(grid), "-o", str(tmp_path / "sweep")])
        assert done.returncode == 2, (name, done.returncode, done.stderr[-300:])
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"error: grid: {grid}: {start}"), lines
        assert "would need" in lines[0] and "at most about" in lines[0]
        assert done.seconds < 10
    assert sorted(p.name for p in tmp_path.iterdir()) == ["huge.toml", "sample.toml"]


def test_failed_configurations_are_counted_and_pointed_to(tmp_path):
    grid = tmp_path / "g.toml"
    grid.write_text(
        BASE.replace("DURATION", "4.0").replace("delays_s = [0.16]\n", "")
        + """
[grid]
"protocol.delays_s" = [0.0, 0.16]
"coupling.k" = [100.0, 400.0]
"""
    )
    result = _invoke(grid, "-o", tmp_path / "sweep")
    assert result.exit_code == 0, result.output
    assert (
        "warning: 1 of 4 configurations failed (listed in summary.md, marked in the "
        "figures; status 'failed' in results.parquet"
    ) in result.output
    assert "1 failed" in result.output
    assert "| 400 | 2 | " in (tmp_path / "sweep" / "summary.md").read_text()
