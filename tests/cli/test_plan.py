"""``dsest plan`` on the command line: the folder, trial lengths, exit codes in one line."""

import polars as pl
from click.testing import CliRunner
from distributed import LocalCluster

from dsest import manifest
from dsest.cli.main import cli

FAST = ("--rate", "100", "--experiments", "8")


def _invoke(*args):
    return CliRunner().invoke(cli, ["plan", *map(str, args)])


def test_plan_writes_the_power_table_per_trial_length(tmp_path):
    out = tmp_path / "plan"
    result = _invoke(
        "--from",
        60,
        "--to",
        72,
        "--delay",
        "160ms",
        "--repeats",
        "3..4",
        "--duration",
        "3,5",
        *FAST,
        "-o",
        out,
        "--jobs",
        2,
    )
    assert result.exit_code == 0, result.output
    assert (
        "plan: 60 -> 72 N/m at 160 ms, nwls, 3 s trials: 4 repeats per stiffness" in result.output
    )
    assert "plan: 128/128 trials" in result.output  # progress: 2 lengths x 2 k0 x 8 x 4
    table = pl.read_csv(out / "power.csv")
    assert table.select("duration_s", "repeats").rows() == [(3.0, 3), (3.0, 4), (5.0, 3), (5.0, 4)]
    assert table["power"].to_list() == [0.0, 1.0, 0.0, 1.0]
    assert sorted(p.name for p in out.iterdir()) == [
        manifest.NAME,
        "estimates.parquet",
        "power.csv",
        "power.md",
        "power.png",
    ]
    quiet = _invoke(
        "--from",
        60,
        "--to",
        72,
        "--delay",
        "0.16",
        "--repeats",
        "4",
        "--duration",
        "3",
        *FAST,
        "-o",
        out,
        "-q",
    )
    assert quiet.exit_code == 0 and quiet.output == ""
    assert pl.read_csv(out / "power.csv").height == 1  # the folder is replaced whole


def test_a_dask_scheduler_gives_the_same_estimates(tmp_path):
    args = (
        "--from",
        60,
        "--to",
        66,
        "--delay",
        "80ms",
        "--repeats",
        "2..4",
        "--duration",
        3,
        *FAST,
        "-q",
    )
    assert _invoke(*args, "-o", tmp_path / "local").exit_code == 0
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, protocol="tcp", dashboard_address=None
    ) as cluster:
        address = cluster.scheduler_address.replace("tcp://", "dask://")
        result = _invoke(*args, "-o", tmp_path / "dask", "--scheduler", address)
    assert result.exit_code == 0, result.output
    for name in ("estimates.parquet", "power.csv"):
        read = pl.read_parquet if name.endswith(".parquet") else pl.read_csv
        assert read(tmp_path / "dask" / name).equals(read(tmp_path / "local" / name))


def test_bad_parameters_exit_2_and_unstable_plants_exit_3_in_one_line(tmp_path):
    common = ("--delay", "160ms", "--duration", "3", *FAST)
    cases = [
        (("--from", 60, "--to", 60, *common), 2, "error: --to: "),
        (("--from", 60, "--to", 72, "--repeats", "two", *common), 2, "error: --repeats: "),
        (("--from", 60, "--to", 72, "--power", 1.5, *common), 2, "error: --power: "),
        (("--from", 60, "--to", 72, "--set", "axis.x.m9=1", *common), 2, "axis.x.m9"),
        (("--from", 60, "--to", 72, "--scheduler", "slurm", *common), 2, "error: --scheduler"),
        (("--from", 60, "--to", 72, "--force", *common), 2, "No such option"),
        (
            (
                "--from",
                60,
                "--to",
                72,
                "--set",
                "axis.x.b1=0",
                "--set",
                "axis.x.b2=0",
                "--delay",
                "320ms",
                "--duration",
                "3",
                *FAST,
            ),
            3,
            "unstable",
        ),
    ]
    for args, code, message in cases:
        result = _invoke(*args, "-o", tmp_path / "plan")
        assert result.exit_code == code, (args, result.output)
        assert message in result.output, (args, result.output)
        assert "Traceback" not in result.output
        if code == 3:
            assert len(result.output.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_absurd_sizes_are_refused_at_once_with_the_estimate(tmp_path):
    """Before: ``--repeats 2..1000000000`` made a billion counts and ended in a MemoryError
    (exit 1) after 25 s and 5.4 GB; here the child has 3 GiB and 30 s at most."""
    import shutil
    import sys
    from pathlib import Path

    from tests.bounded import bounded_run

    dsest = shutil.which("dsest") or str(Path(sys.executable).parent / "dsest")
    cases = [
        (
            ("--repeats", "2..1000000000"),
            "error: --repeats: the plan (1 trial length x 2 "
            "stiffnesses x 200 experiments x 1,000,000,000 repeats = 400,000,000,000 trials",
        ),
        (("--repeats", "2,4..8,1000000000"), "error: --repeats: "),
        (
            ("--experiments", "1000000000"),
            "error: --experiments: the plan (1 trial length x "
            "2 stiffnesses x 1,000,000,000 experiments x 20 repeats",
        ),
    ]
    for args, start in cases:
        done = bounded_run(
            [dsest, "plan", "--from", "60", "--to", "72", *args, "-o", str(tmp_path / "plan")]
        )
        assert done.returncode == 2, (args, done.returncode, done.stderr[-300:])
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(start), (args, lines)
        assert "would need" in lines[0] and "at most about" in lines[0]
        assert done.seconds < 10  # the guard itself: well under a second (tests/jobs)
    assert list(tmp_path.iterdir()) == []
