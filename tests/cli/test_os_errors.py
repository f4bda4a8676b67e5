"""Errors of the OS are the user's, not a traceback's (#22 What 2): a read-only folder, a
full disk, a name too long, a permission denied, in every command that writes: exit 2,
one line naming the path the user gave (never a hidden temporary) and what to do, never
a Python class name, nothing left behind.

Real file systems where the test can make them: a read-only tmpfs and a tiny tmpfs
(``mount -t tmpfs``; these tests need root and are skipped, saying so, where mounting is
impossible). Root's chmod 0555 does not stop root, so "permission denied" is injected
(monkeypatch of ``os.open``), and so is a full disk once more (an ``OSError(ENOSPC)``
from the writers), so that the mapping is covered everywhere.
"""

import errno
import os
import subprocess
import uuid
from pathlib import Path

import matplotlib.figure
import polars as pl
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from dsest.cli.main import cli
from tests.builders import protocol_options, sweep_grid

TINY = [*protocol_options(), "--rate", "200"]
GRID = sweep_grid('seed = [1, 2]\n[estimate]\nmethods = ["nwls"]', delay_s=0.0)
#: Words that must never reach the user for an error of the OS.
PYTHON = (
    "OSError",
    "PermissionError",
    "Errno",
    "errno",
    "Traceback",
    "IsADirectoryError",
    "rerun with --debug",
    ".tmp",
    ".staging",
)


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """A trials file, its results, CSV logs with their mapping, a sweep grid, a study."""
    tmp = tmp_path_factory.mktemp("os-errors")
    trials = tmp / "trials.parquet"
    r = invoke("-q", "ingest", "synth", *TINY, "-o", trials, "--emit-logs", tmp / "logs")
    assert r.exit_code == 0, r.output
    results = tmp / "results.parquet"
    assert invoke("-q", "estimate", trials, "-o", results).exit_code == 0
    (tmp / "grid.toml").write_text(GRID)
    study = tmp / "study" / "subject=S01" / "session=1"
    study.mkdir(parents=True)
    (study / "trials.parquet").write_bytes(trials.read_bytes())
    return tmp


def commands(inputs: Path, out: Path) -> dict[str, tuple[list, Path]]:
    """Every command that writes, as (arguments, the output path given) into ``out``."""
    logs = inputs / "logs"
    return {
        "estimate": (
            ["estimate", inputs / "trials.parquet", "-o", out / "r.parquet"],
            out / "r.parquet",
        ),
        "estimate study": (["estimate", inputs / "study", "-o", out / "res"], out / "res"),
        "track": (["track", inputs / "trials.parquet", "-o", out / "t.parquet"], out / "t.parquet"),
        "ingest synth": (["ingest", "synth", *TINY, "-o", out / "s.parquet"], out / "s.parquet"),
        "ingest csv": (
            [
                "ingest",
                "csv",
                "--manifest",
                logs / "manifest.csv",
                "--mapping",
                logs / "mapping.toml",
                "-o",
                out / "i.parquet",
            ],
            out / "i.parquet",
        ),
        "report": (
            ["report", inputs / "results.parquet", "--dpi", 50, "-o", out / "rep"],
            out / "rep",
        ),
        "run": (["run", *TINY, "--dpi", 50, "-o", out / "run"], out / "run"),
        "sweep": (["sweep", inputs / "grid.toml", "-o", out / "sweep"], out / "sweep"),
        "plan": (
            [
                "plan",
                "--from",
                60,
                "--to",
                72,
                "--repeats",
                2,
                "--duration",
                2,
                "--rate",
                100,
                "--experiments",
                2,
                "-o",
                out / "plan",
            ],
            out / "plan",
        ),
    }


def _one_line(result, *words: str) -> str:
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr  # before work
    for word in PYTHON:
        assert word not in lines[0], lines[0]
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


def _left(folder: Path, before: set[str] = frozenset()) -> list[str]:
    # Lock files are What 8's (removed by their holder); everything else must be gone.
    return sorted(
        str(p.relative_to(folder))
        for p in folder.rglob("*")
        if p.name not in before and not p.name.endswith(".lock")
    )


@pytest.fixture
def mount(tmp_path):
    """``mount(size, ro=False)``: a fresh tmpfs under tmp_path, unmounted afterwards."""
    mounted: list[Path] = []

    def make(size: str, ro: bool = False) -> Path:
        where = tmp_path / f"fs-{uuid.uuid4().hex[:6]}"
        where.mkdir()
        opts = f"size={size}" + (",ro" if ro else "")
        proc = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(where)],
            capture_output=True,
            text=True,
        )
        if proc.returncode != 0:
            pytest.skip(
                f"cannot mount a tmpfs here ({proc.stderr.strip() or 'not root'}); "
                "the injected errors below still cover the mapping"
            )
        mounted.append(where)
        return where

    yield make
    for where in mounted:
        subprocess.run(["umount", "-l", str(where)], check=False)


# --------------------------------------------------------------- real file systems


def test_a_read_only_output_folder_exits_2_before_any_work(inputs, mount):
    ro = mount("1m", ro=True)
    for name, (args, given) in commands(inputs, ro).items():
        line = _one_line(invoke(*args), str(given), "read-only")
        assert line.endswith("choose a folder on a file system that can be written"), name
    assert _left(ro) == []


def test_a_full_disk_exits_2_before_any_work(inputs, mount):
    full = mount("64k")
    fd = os.open(full / "filler", os.O_WRONLY | os.O_CREAT)
    try:  # fill it up
        while True:
            os.write(fd, b"\0" * 4096)
    except OSError as exc:
        assert exc.errno == errno.ENOSPC
    finally:
        os.close(fd)
    for args, given in commands(inputs, full).values():
        _one_line(invoke(*args), str(given), "file system is full")
    assert _left(full) == ["filler"]


def test_a_disk_that_fills_up_during_the_work_exits_2_naming_the_output(inputs, mount):
    # Room for the checks (16 KiB free at least), not for the outputs.
    small = mount("32k")
    for name, args, given in [
        (
            "track",
            ["track", inputs / "trials.parquet", "-o", small / "t.parquet"],
            small / "t.parquet",
        ),
        ("track csv", ["track", inputs / "trials.parquet", "-o", small / "t.csv"], small / "t.csv"),
        (
            "report",
            ["report", inputs / "results.parquet", "--dpi", 50, "-o", small / "rep"],
            small / "rep",
        ),
        (
            "emitted logs",
            ["ingest", "synth", *TINY, "-o", inputs / "e.parquet", "--emit-logs", small / "logs"],
            small / "logs",
        ),
    ]:
        result = invoke("-q", *args)
        line = _one_line(result, str(given), "no space left on the device")
        assert "free some space" in line, name
        if name == "emitted logs":  # one atomic file at a time: the logs written so far
            assert not (inputs / "e.parquet").exists()
            assert [n for n in _left(small) if ".tmp" in n] == []
            subprocess.run(["rm", "-rf", str(small / "logs")], check=True)
        assert _left(small) == [], name


def test_a_name_too_long_for_the_file_system_exits_2_before_any_work(inputs, tmp_path):
    for length in (250, 800):  # 250 fits NAME_MAX, not with its hidden temporary beside it
        name = "n" * length
        for args in (
            ["estimate", inputs / "trials.parquet", "-o", tmp_path / f"{name}.parquet"],
            ["ingest", "synth", *TINY, "-o", tmp_path / f"{name}.parquet"],
            ["report", inputs / "results.parquet", "-o", tmp_path / name],
        ):
            line = _one_line(invoke(*args), "name is too long for the file system", "…")
            assert len(line) < 300
    assert _left(tmp_path) == []


def test_a_report_folder_name_too_long_from_the_data_exits_2(inputs, tmp_path):
    """``report --by subject``: the group folder ``subject=%C3%A9…`` (its value
    percent-encoded, 728 bytes) cannot exist: one line, the path as given (the staging
    folder shown as the report folder), cut short; nothing left."""
    value = "é" * 120  # 240 bytes: a valid input folder name
    study = tmp_path / "study"
    for subject in (value, "S02"):
        part = study / f"subject={subject}" / "session=1"
        part.mkdir(parents=True)
        (part / "trials.parquet").write_bytes((inputs / "trials.parquet").read_bytes())
    assert invoke("-q", "estimate", study, "-o", tmp_path / "res").exit_code == 0
    before = set(os.listdir(tmp_path))
    out = tmp_path / "rep"
    line = _one_line(
        invoke("-q", "report", tmp_path / "res", "--by", "subject", "--dpi", 50, "-o", out),
        f"{out}/subject=%C3%A9",
        "name is too long",
        "at most 255 bytes",
    )
    assert len(line) < 300
    assert [n for n in set(os.listdir(tmp_path)) - before if not n.endswith(".lock")] == []


# ------------------------------------------------------------------ injected errors


def _deny_creating_in(monkeypatch, folder: Path) -> None:
    """EACCES for any file created in ``folder`` (what chmod 0555 does to a non-root user)."""
    real = os.open

    def denied(path, flags, *args, **kwargs):
        if flags & os.O_CREAT and os.path.dirname(os.path.abspath(os.fspath(path))) == str(folder):
            raise PermissionError(errno.EACCES, "Permission denied", os.fspath(path))
        return real(path, flags, *args, **kwargs)

    monkeypatch.setattr(os, "open", denied)


def test_a_folder_without_write_permission_exits_2_before_any_work(inputs, tmp_path, monkeypatch):
    out = tmp_path / "locked"
    out.mkdir()
    _deny_creating_in(monkeypatch, out)
    for name, (args, given) in commands(inputs, out).items():
        line = _one_line(invoke(*args), str(given), "permission denied")
        assert "check its permissions" in line, name
    assert _left(out) == []


def test_an_injected_full_disk_mid_write_exits_2_and_leaves_nothing(inputs, tmp_path, monkeypatch):
    def full(*args, **kwargs):
        raise OSError(
            errno.ENOSPC, "Error writing bytes to file. Detail: [errno 28] No space left on device"
        )

    out = tmp_path / "out"
    out.mkdir()
    monkeypatch.setattr(pq.ParquetWriter, "write_table", full)
    for args, given in [
        (["estimate", inputs / "trials.parquet", "-o", out / "r.parquet"], out / "r.parquet"),
        (["ingest", "synth", *TINY, "-o", out / "s.parquet"], out / "s.parquet"),
        (["track", inputs / "trials.parquet", "-o", out / "t.parquet"], out / "t.parquet"),
    ]:
        _one_line(invoke("-q", *args), f"error: {given}: no space left on the device; ")
    monkeypatch.undo()
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", full)  # names no file
    _one_line(
        invoke("-q", "report", inputs / "results.parquet", "-o", out / "rep"),
        f"error: {out / 'rep'}: no space left on the device; ",
    )
    assert _left(out) == []


def test_an_injected_read_only_file_system_at_the_rename_exits_2(inputs, tmp_path, monkeypatch):
    real = os.replace

    def read_only(src, dst, *args, **kwargs):
        if ".tmp" in os.fspath(src):
            raise OSError(errno.EROFS, "Read-only file system", os.fspath(src))
        return real(src, dst, *args, **kwargs)

    monkeypatch.setattr(os, "replace", read_only)
    dest = tmp_path / "r.parquet"
    line = _one_line(
        invoke("-q", "estimate", inputs / "trials.parquet", "-o", dest),
        f"error: {dest}: the file system is read-only",
    )
    assert "r.parquet." not in line  # the temporary's name is never shown
    assert _left(tmp_path) == []


def test_the_output_folder_is_named_as_given_not_resolved(inputs, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "locked").mkdir()
    _deny_creating_in(monkeypatch, tmp_path / "locked")
    line = _one_line(invoke("report", inputs / "results.parquet", "-o", "locked/rep"))
    assert line.startswith("error: --output: locked/rep: permission denied"), line
    assert pl.read_parquet(inputs / "results.parquet").height  # inputs untouched
