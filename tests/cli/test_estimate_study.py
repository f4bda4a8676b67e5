"""``dsest estimate STUDY/ -o RESULTS/``: folders and globs on the command line, the engine
options, exit codes, and a batch killed with SIGKILL then resumed."""

import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner
from distributed import LocalCluster

from dsest.cli.main import cli
from dsest.engine import EngineSpec
from dsest.jobs.context import JobContext
from dsest.jobs.estimate import EstimateConfig
from dsest.jobs.study import SAMPLES_PER_TASK, estimate_study, trial_groups
from tests.jobs.studies import session_path, write_long_session, write_study
from tests.jobs.test_study import ipc_bytes, partitions

DSEST = shutil.which("dsest") or str(Path(sys.executable).parent / "dsest")


@pytest.fixture
def study(tmp_path):
    root = tmp_path / "study"
    write_study(root, subjects=2, sessions=2)
    return root


def _invoke(*args):
    return CliRunner().invoke(cli, ["estimate", *map(str, args)])


def test_folder_in_results_folder_out(study, tmp_path):
    out = tmp_path / "results"
    first = _invoke(study, "-o", out)
    assert first.exit_code == 0, first.output
    assert f"4 files (4 estimated, 0 up to date), 8 trials x 3 methods -> {out}" in first.output
    assert len(list(out.rglob("*.parquet"))) == 4
    again = _invoke(study, "-o", out, "--jobs", "2")
    assert again.exit_code == 0 and "(0 estimated, 4 up to date)" in again.output
    forced = _invoke(study, "-o", out, "--force", "-q")
    assert forced.exit_code == 0 and forced.output == ""
    glob = _invoke(f"{study}/subject=S01/**/*.parquet", "-o", tmp_path / "s01")
    assert glob.exit_code == 0 and "2 files (2 estimated" in glob.output
    assert sorted(
        p.relative_to(tmp_path / "s01").as_posix() for p in (tmp_path / "s01").rglob("*.parquet")
    ) == ["session=1/trials.parquet", "session=2/trials.parquet"]


def test_dask_scheduler_option_gives_the_same_results(study, tmp_path):
    assert _invoke(study, "-o", tmp_path / "local", "-q").exit_code == 0
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, protocol="tcp", dashboard_address=None
    ) as cluster:
        address = cluster.scheduler_address.replace("tcp://", "dask://")
        result = _invoke(study, "-o", tmp_path / "dask", "--scheduler", address, "-q")
    assert result.exit_code == 0, result.output
    assert partitions(tmp_path / "dask") == partitions(tmp_path / "local")


@pytest.mark.parametrize(
    "extra, flag, problem",
    [
        (["--scheduler", "dask"], "--scheduler", "must be local, dask://HOST:PORT or slurm"),
        (["--workers", "4"], "--workers", "applies to the slurm scheduler only"),
        (["--scheduler", "dask://h:1", "--jobs", "2"], "--jobs", "local scheduler only"),
        (["--scheduler", "slurm", "--walltime", "soon"], "--walltime", "HH:MM:SS"),
    ],
)
def test_bad_engine_options_exit_2_before_any_work(study, tmp_path, extra, flag, problem):
    result = _invoke(study, "-o", tmp_path / "results", *extra)
    assert result.exit_code == 2
    assert result.output.strip().splitlines() == [
        f"error: {flag}: " + result.output.split(f"error: {flag}: ", 1)[1].strip()
    ]
    assert problem in result.output and not (tmp_path / "results").exists()


def test_slurm_without_sbatch_and_without_the_extra(study, tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path / "no-bin"))
    result = _invoke(study, "-o", tmp_path / "results", "--scheduler", "slurm")
    assert (
        result.exit_code == 2 and "--scheduler: SLURM's sbatch is not on the PATH" in result.output
    )
    monkeypatch.setitem(sys.modules, "distributed", None)
    result = _invoke(study, "-o", tmp_path / "results", "--scheduler", "dask://127.0.0.1:8786")
    assert result.exit_code == 2
    assert "pip install 'dsest[cluster]'" in result.output
    assert not (tmp_path / "results").exists()
    # --scheduler local needs nothing of it
    assert _invoke(study, "-o", tmp_path / "results", "-q").exit_code == 0


@pytest.mark.parametrize(
    "extra, flag",
    [
        (["--force"], "--force"),
        (["--scheduler", "slurm"], "--scheduler"),
        (["--queue", "short"], "--queue"),
    ],
)
def test_study_options_with_one_file_exit_2(study, tmp_path, extra, flag):
    result = _invoke(session_path(study, 1, 1), "-o", tmp_path / "r.parquet", *extra)
    assert result.exit_code == 2
    assert f"error: {flag}: applies to a study" in result.output


@pytest.mark.parametrize(
    "dest, problem",
    [
        ("results.parquet", "not one .parquet file"),
        ("-", "not -"),
    ],
)
def test_a_study_needs_a_results_folder(study, tmp_path, dest, problem):
    result = _invoke(study, "-o", tmp_path / dest if dest != "-" else dest)
    assert result.exit_code == 2 and "error: --output: " in result.output
    assert problem in result.output


def test_bad_files_exit_3_naming_each(study, tmp_path):
    bad = [session_path(study, 1, 2), session_path(study, 2, 1)]
    for path in bad:
        path.write_bytes(b"not a table")
    result = _invoke(study, "-o", tmp_path / "results")
    assert result.exit_code == 3
    errors = [line for line in result.output.splitlines() if line.startswith("error: ")]
    assert errors[:2] == [
        f"error: {p}: not a Parquet or Arrow IPC file (unknown magic bytes)" for p in bad
    ]
    assert errors[2] == (
        f"error: {study}: 2 of 4 input files failed (named above); the other "
        "2 have results; run again once they are fixed: only those will be "
        "estimated"
    )
    assert "Traceback" not in result.output
    assert len(list((tmp_path / "results").rglob("*.parquet"))) == 2
    missing = _invoke(f"{tmp_path}/nowhere/", "-o", tmp_path / "results")
    assert missing.exit_code == 3 and "nowhere/: no such folder" in missing.output


def test_help_teaches_studies():
    text = _invoke("--help").output
    for words in (
        "Studies:",
        "--scheduler",
        "dask://HOST:PORT",
        "--force",
        "--workers",
        "--cores-per-worker",
        "--memory",
        "--walltime",
        "--queue",
        "study/ -o results/",
    ):
        assert words in text
    # the splitting rule, with the value the study uses
    assert f"more than {SAMPLES_PER_TASK // 1_000_000} M samples" in " ".join(text.split())


def test_a_big_file_on_the_command_line_is_split_and_gives_its_file_results(tmp_path, monkeypatch):
    # A study of one 20-trial file (10 000 samples; "big" here) is estimated in two tasks,
    # and its partition holds what `dsest estimate FILE` gives for the file alone (keys
    # in front).
    monkeypatch.setattr("dsest.jobs.study_split.SAMPLES_PER_TASK", 6_000)
    root = tmp_path / "study"
    trials = write_long_session(root / "session=1" / "trials.parquet", 20)
    result = _invoke(root, "-o", tmp_path / "results", "--jobs", "2")
    assert result.exit_code == 0, result.output
    assert "1 files (1 estimated, 0 up to date), 20 trials" in result.output
    assert len(trial_groups(trials)) == 2
    single = _invoke(trials, "-o", tmp_path / "single.parquet", "-q")
    assert single.exit_code == 0, single.output
    part = pq.read_table(tmp_path / "results" / "session=1" / "trials.parquet")
    assert ipc_bytes(part.drop_columns(["session"])) == ipc_bytes(
        pq.read_table(tmp_path / "single.parquet")
    )


@pytest.mark.slow
def test_sigkill_mid_batch_then_rerun_gives_the_uninterrupted_results(tmp_path):
    root = tmp_path / "study"
    write_study(root, subjects=20, sessions=10)
    reference = tmp_path / "reference"
    estimate_study(root, reference, EstimateConfig(), JobContext("reference"), EngineSpec(jobs=2))
    out = tmp_path / "results"
    proc = subprocess.Popen(
        [DSEST, "estimate", str(root), "-o", str(out), "--jobs", "2", "-q"], stderr=subprocess.PIPE
    )
    deadline = time.monotonic() + 120
    done = 0
    while time.monotonic() < deadline and done < 40 and proc.poll() is None:
        time.sleep(0.01)
        done = len(list(out.rglob("*.parquet"))) if out.exists() else 0
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    at_kill = len(list(out.rglob("*.parquet")))
    assert proc.returncode == -signal.SIGKILL and 40 <= at_kill < 200, at_kill
    # The workers end with their parent: at most the file each was renaming lands after it.
    time.sleep(1.0)
    complete = len(list(out.rglob("*.parquet")))
    assert at_kill <= complete <= at_kill + 2
    time.sleep(1.0)
    assert len(list(out.rglob("*.parquet"))) == complete
    rerun = subprocess.run(
        [DSEST, "estimate", str(root), "-o", str(out), "--jobs", "2"],
        capture_output=True,
        text=True,
    )
    assert rerun.returncode == 0, rerun.stderr
    skipped = int(rerun.stderr.split(" estimated, ")[1].split(" up to date")[0])
    assert skipped == complete  # every partition published before the kill is kept
    assert partitions(out) == partitions(reference)
    leftovers = [p for p in out.rglob(".*") if p.is_file()]
    assert leftovers == []  # the killed run's temporaries are gone
