"""A run killed (SIGTERM) while writing leaves no partial file and keeps a good one; a run
or a study interrupted (Ctrl-C, SIGKILL) in the middle leaves the user's files in its output
folder as they were, and no lock file once the next run is done."""

import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from tests.builders import protocol_options, trial
from tests.jobs.studies import write_study

CHILD = """
import sys, time
from dsest.cli.main import install_signal_handlers
from dsest import tableio
from tests.builders import trial
install_signal_handlers()
table = trial(n=100)
with tableio.TableSink(sys.argv[1], table.schema) as sink:
    sink.write(table)
    print("ready", flush=True)
    time.sleep(30)
"""


def test_sigterm_during_write_removes_temporary_and_keeps_good_file(tmp_path):
    dest = tmp_path / "trials.parquet"
    pq.write_table(trial(n=7), dest)
    good = dest.read_bytes()
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(dest)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=str(tmp_path.parent),
        env={"PYTHONPATH": str(__import__("pathlib").Path(__file__).resolve().parents[1])},
    )
    assert proc.stdout.readline().strip() == "ready"
    assert len(list(tmp_path.iterdir())) == 2  # the good file and the temporary one
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=20)
    time.sleep(0.05)
    assert proc.returncode != 0
    assert [p.name for p in tmp_path.iterdir()] == ["trials.parquet"]
    assert dest.read_bytes() == good


# -- a user's files in an output folder survive Ctrl-C and SIGKILL in the middle -------------

DSEST = shutil.which("dsest") or str(Path(sys.executable).parent / "dsest")
RUN = ["run", *protocol_options(), "--dpi", "50", "-q"]
MINE = {
    "notes.txt": b"mine",
    "data/subject=S01/session=1/trials.parquet": b"my data",
    "results.csv": b"my table",
}


def _tree(root: Path) -> dict[str, bytes | None]:
    return {
        p.relative_to(root).as_posix(): p.read_bytes() if p.is_file() else None
        for p in sorted(root.rglob("*"))
    }


def _signal_when(proc: subprocess.Popen, appeared: Callable[[], bool], sig: signal.Signals) -> None:
    """Send ``sig`` as soon as ``appeared()`` (the run is in the middle of its work)."""
    deadline = time.monotonic() + 60
    while not appeared() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)
    assert proc.poll() is None, "the run ended before it could be interrupted"
    proc.send_signal(sig)
    proc.wait(timeout=60)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL])
def test_a_run_interrupted_in_the_middle_keeps_the_users_files_and_the_old_folder(tmp_path, sig):
    out = tmp_path / "rep"
    subprocess.run([DSEST, *RUN, "--seed", "1", "-o", str(out)], check=True)
    for name, data in MINE.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_bytes(data)
    before = _tree(out)
    proc = subprocess.Popen([DSEST, *RUN, "--seed", "2", "-o", str(out)], stderr=subprocess.PIPE)
    _signal_when(proc, lambda: any(p.name.endswith(".staging") for p in tmp_path.iterdir()), sig)
    assert _tree(out) == before  # the old folder whole, the user's files in it
    if sig == signal.SIGINT:
        assert proc.returncode == 130
        assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]  # no lock, no staging
    # The next run (SIGKILL: it takes the dead run's lock and removes it, and the staging).
    subprocess.run([DSEST, *RUN, "--seed", "3", "-o", str(out)], check=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]
    assert {name: (out / name).read_bytes() for name in MINE} == MINE


def test_a_study_killed_in_the_middle_keeps_the_users_files_and_the_next_run_cleans_up(tmp_path):

    study, out = tmp_path / "study", tmp_path / "results"
    write_study(study, subjects=6, sessions=2)
    mine = {
        "notes.txt": b"mine",
        "subject=S01/session=1/trials.csv": b"my table",
        "subject=S09/session=1/trials.parquet": b"my data",
    }
    for name, data in mine.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_bytes(data)
    proc = subprocess.Popen(
        [DSEST, "estimate", str(study), "-o", str(out), "-q"], stderr=subprocess.PIPE
    )
    _signal_when(
        proc,
        lambda: (out / "subject=S01" / "session=2" / "trials.parquet").exists(),
        signal.SIGKILL,
    )
    assert {name: (out / name).read_bytes() for name in mine} == mine
    rerun = subprocess.run(
        [DSEST, "estimate", str(study), "-o", str(out)], capture_output=True, text=True
    )
    assert rerun.returncode == 0, rerun.stderr
    assert {name: (out / name).read_bytes() for name in mine} == mine
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results", "study"]  # no lock
    assert [p for p in out.rglob(".*")] == []  # no temporaries
