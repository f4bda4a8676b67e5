"""A user's files in an output folder are never lost (issue #22, "Know what dsest wrote").

Every folder output (report, run, sweep, plan, study results, tracks) knows what dsest
wrote in it (its manifest, or for a study the partition record of each results file): a
file of the user's where the command writes is refused before any work (exit 2, one line
naming the file, nothing written, no lock file left); a file of the user's anywhere else,
whatever its name, survives the command, a rerun and ``--force``. (Ctrl-C and SIGKILL:
tests/test_atomic_kill.py.)
"""

from __future__ import annotations

import shutil
from pathlib import Path, PurePosixPath
from typing import Any

import pytest
from click.testing import CliRunner

from dsest import manifest, publish
from dsest.cli.main import cli
from dsest.jobs.plan import OUTPUTS
from dsest.jobs.report_config import REPORT_WRITES
from dsest.jobs.run import RUN_WRITES
from dsest.jobs.sweep import sweep_writes
from tests.builders import plan_options, protocol_options, sweep_grid
from tests.jobs.studies import write_study

GRID = sweep_grid('"noise.force_sd" = [0.05, 0.3]')
RUN = [*protocol_options(), "--dpi", "50"]
PLAN = plan_options(8, delay="160ms")


def invoke(*args: object) -> Any:
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, Path]:
    """A run's trials and results, a two-subject study and its results, a grid file."""
    tmp = tmp_path_factory.mktemp("inputs")
    assert invoke("run", *RUN, "-o", tmp / "run", "-q").exit_code == 0
    write_study(tmp / "study", subjects=2, sessions=1)
    assert invoke("estimate", tmp / "study", "-o", tmp / "results", "-q").exit_code == 0
    (tmp / "grid.toml").write_text(GRID)
    return {
        "trials": tmp / "run" / "trials.parquet",
        "results": tmp / "run" / "results.parquet",
        "study": tmp / "study",
        "study_results": tmp / "results",
        "grid": tmp / "grid.toml",
    }


def command(kind: str, inputs: dict[str, Path], out: Path) -> list[object]:
    """The command line of a ``kind`` of folder output into ``out``."""
    return {
        "report": ["report", inputs["results"], "--dpi", "50"],
        "report --by": ["report", inputs["study_results"], "--by", "subject", "--dpi", "50"],
        "run": ["run", *RUN],
        "sweep": ["sweep", inputs["grid"]],
        "plan": ["plan", *PLAN],
        "estimate": ["estimate", inputs["study"]],
        "track": ["track", inputs["study"]],
    }[kind] + ["-o", out, "-q"]


def tree(root: Path) -> dict[str, bytes | None]:
    """Every path below ``root``, hidden ones included, with each file's bytes."""
    return {
        p.relative_to(root).as_posix(): p.read_bytes() if p.is_file() else None
        for p in sorted(root.rglob("*"))
    }


def put(out: Path, files: dict[str, str | Path]) -> None:
    """The user's files in ``out``: relative path -> text, or a file to copy."""
    for name, what in files.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        if isinstance(what, Path):
            shutil.copy(what, out / name)
        else:
            (out / name).write_text(what)


REFUSED = [
    ("report", "index.html"),
    ("report", "subject=S01/session=1/trials.parquet"),
    ("report", "observer_x/notes.txt"),
    ("report", "observer_x"),
    ("report", "regression.pdf"),
    ("report --by", "subject=S01/index.html"),
    ("report --by", "groups.csv"),
    ("run", "trials.parquet"),
    ("run", "results.parquet"),
    ("run", "summary.md"),
    ("run", "subject=S01/session=1/trials.parquet"),
    ("run", "observer_echo/index.html"),
    ("sweep", "summary.md"),
    ("sweep", "results.parquet"),
    ("sweep", "ape_noise.force_sd.png"),
    ("plan", "power.csv"),
    ("plan", "estimates.parquet"),
    ("estimate", "subject=S01/session=1/trials.parquet"),
    ("track", "subject=S02/session=1/trials.parquet"),
]


@pytest.mark.parametrize(("kind", "name"), REFUSED, ids=[f"{k}:{n}" for k, n in REFUSED])
def test_a_users_file_where_a_command_writes_is_refused_before_any_work(
    inputs, tmp_path, kind, name
):
    out = tmp_path / "out"
    put(
        out,
        {
            name: inputs["trials"] if name.endswith(".parquet") else "the user's",
            "notes.txt": "mine",
        },
    )
    before = tree(tmp_path)
    result = invoke(*command(kind, inputs, out))
    assert result.exit_code == 2, result.output
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and str(out / name) in lines[0]
    assert "Traceback" not in result.output
    assert tree(tmp_path) == before  # nothing written: no lock, no staging, no empty folder


KEPT = {
    "report": ["notes.txt", "data/subject=S01/index.html", "index.htm", "_observer_x/a.png"],
    "run": ["notes.txt", "data/observer_x/index.html", "results.csv"],
    "sweep": [
        "notes.txt",
        "index.html",
        "observer_x",
        "subject=S01/session=1/trials.parquet",
        "parts/notes.txt",
        "parts/subject=S01/part-x.parquet",
    ],
    "plan": ["notes.txt", "index.html", "observer_x", "subject=S01/session=1/trials.parquet"],
    "estimate": [
        "notes.txt",
        "index.html",
        "observer_x",
        "subject=S09/session=1/trials.parquet",
        "subject=S01/notes.txt",
        "subject=S01/session=1/trials.csv",
    ],
    "track": ["notes.txt", "index.html", "observer_x", "subject=S01/session=1/notes.txt"],
}


@pytest.mark.parametrize("kind", list(KEPT))
def test_a_users_files_elsewhere_survive_runs_reruns_and_force(inputs, tmp_path, kind):
    out = tmp_path / "out"
    mine: dict[str, str | Path] = {
        n: inputs["trials"] if n.endswith(".parquet") else f"the user's {n}" for n in KEPT[kind]
    }
    put(out, mine)
    mine_bytes = {n: (out / n).read_bytes() for n in mine}
    again = ["--force"] if kind in ("sweep", "estimate", "track") else []
    for extra in ([], again):  # a run, a rerun (with --force where there is one)
        result = invoke(*command(kind, inputs, out), *extra)
        assert result.exit_code == 0, result.output
        assert {n: (out / n).read_bytes() for n in mine} == mine_bytes
        assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no lock file left
    if kind in ("report", "run", "sweep", "plan"):
        # What it wrote is in its manifest, and all of it at the places it declares (which
        # the check before any work looks at), the user's files not.
        written = manifest.Manifest.read(out)
        assert written is not None and written.files
        assert not set(written.files) & set(mine)
        assert all(layout(kind).writes(PurePosixPath(f)) for f in written.files)


def layout(kind: str) -> Any:
    """The :class:`dsest.publish.Layout` of a kind of folder output."""
    return {
        "report": REPORT_WRITES,
        "report --by": REPORT_WRITES,
        "run": RUN_WRITES,
        "sweep": sweep_writes(),
        "plan": publish.Layout.of(OUTPUTS),
    }[kind]


@pytest.mark.slow
def test_the_users_files_in_dsests_own_sub_folders_survive_and_its_edits_are_refused(
    inputs, tmp_path
):
    """In a report's per-group folder (KEY=VALUE, made by dsest), a user's note is kept;
    one of dsest's files there edited since is the user's: refused, not replaced."""
    out = tmp_path / "rep"
    assert invoke(*command("report --by", inputs, out)).exit_code == 0
    listed = manifest.Manifest.read(out)
    assert listed is not None and "subject=S01/index.html" in listed.files
    assert all(layout("report --by").writes(PurePosixPath(f)) for f in listed.files)
    (out / "subject=S01" / "notes.txt").write_text("mine")
    # A plain report there next: the old group folders go, the note and its folder stay.
    assert invoke(*command("report", inputs, out)).exit_code == 0
    assert sorted(p.name for p in (out / "subject=S01").iterdir()) == ["notes.txt"]
    assert not (out / "subject=S02").exists()
    # ... and that folder is still dsest's: a report by subject writes into it again.
    assert invoke(*command("report --by", inputs, out)).exit_code == 0
    assert (out / "subject=S01" / "notes.txt").read_text() == "mine"
    assert (out / "subject=S01" / "index.html").exists()
    with (out / "subject=S02" / "summary.md").open("a") as fh:
        fh.write("my remark\n")
    edited = (out / "subject=S02" / "summary.md").read_bytes()
    result = invoke(*command("report", inputs, out))
    assert result.exit_code == 2 and "changed since dsest wrote it" in result.stderr
    assert (out / "subject=S02" / "summary.md").read_bytes() == edited


def test_run_into_a_symlink_to_a_study_deletes_nothing(inputs, tmp_path):
    """The issue's case: ``-o`` a symlink to a study folder, whose sessions are
    ``subject=*/session=*``: refused, and every file of the study is still there."""
    study = tmp_path / "study"
    shutil.copytree(inputs["study"], study)
    link = tmp_path / "link"
    link.symlink_to(study)
    before = tree(tmp_path)
    result = invoke(*command("run", inputs, link))
    assert result.exit_code == 2
    assert "subject=S01/session=1/trials.parquet: dsest did not write" in result.stderr
    assert tree(tmp_path) == before


def test_a_folder_an_older_dsest_made_is_refused_saying_what_to_do(inputs, tmp_path):
    out = tmp_path / "rep"
    assert invoke(*command("report", inputs, out)).exit_code == 0
    (out / ".dsest-manifest.json").unlink()  # as an older dsest left it
    result = invoke(*command("report", inputs, out))
    assert result.exit_code == 2
    assert "no .dsest-manifest.json" in result.stderr and "move it out" in result.stderr
    assert "choose another output folder" in result.stderr


@pytest.mark.parametrize("kind", ["report", "estimate"])
def test_a_lock_path_that_is_a_folder_is_a_usage_error(inputs, tmp_path, kind):
    out = tmp_path / "out"
    (tmp_path / ".out.lock").mkdir()
    result = invoke(*command(kind, inputs, out))
    assert result.exit_code == 2, result.output
    (line,) = result.stderr.splitlines()
    assert str(tmp_path / ".out.lock") in line and "is a folder" in line and "remove" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == [".out.lock"]
