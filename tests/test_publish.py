"""Atomic publication: files and folders are the complete old or the complete new one."""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from dsest import publish


def test_atomic_file_replaces_only_on_success(tmp_path):
    dest = tmp_path / "out.bin"
    dest.write_bytes(b"old")
    with pytest.raises(RuntimeError), publish.atomic_file(dest) as tmp:
        tmp.write_bytes(b"half")
        raise RuntimeError("boom")
    assert dest.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.bin"]
    with publish.atomic_file(dest) as tmp:
        tmp.write_bytes(b"new")
    assert dest.read_bytes() == b"new" and publish.was_published(dest)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.bin"]


def test_atomic_file_gives_the_usual_mode(tmp_path):
    old = os.umask(0o022)
    try:
        with publish.atomic_file(tmp_path / "f") as tmp:
            fd = os.open(tmp, os.O_CREAT | os.O_WRONLY, 0o600)
            os.close(fd)
    finally:
        os.umask(old)
    assert (tmp_path / "f").stat().st_mode & 0o777 == 0o644


def _dead_pid() -> int:
    proc = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    return int(proc.stdout)


def test_stale_temporaries_of_dead_runs_go_live_ones_stay(tmp_path):
    dest = tmp_path / "trials.parquet"
    dead = tmp_path / f".trials.parquet.{_dead_pid()}.0123abcd.tmp"
    live = tmp_path / f".trials.parquet.{os.getppid()}.0123abcd.tmp"
    other = tmp_path / f".other.parquet.{_dead_pid()}.0123abcd.tmp"
    for p in (dead, live, other):
        p.write_bytes(b"x")
    removed = publish.remove_stale(dest)
    assert removed == [dead]
    assert live.exists() and other.exists() and not dead.exists()


def test_staged_folder_swaps_whole_and_keeps_foreign_files(tmp_path):
    dest = tmp_path / "report"
    dest.mkdir()
    (dest / "index.html").write_text("old")
    (dest / "regression.png").write_text("old figure")
    (dest / "my_notes.txt").write_text("mine")
    with publish.staged_folder(dest, owned={"index.html", "regression.png"}) as stage:
        assert stage.parent == tmp_path and stage.name.endswith(".staging")
        (stage / "index.html").write_text("new")
        assert (dest / "index.html").read_text() == "old"  # nothing visible yet
    assert (dest / "index.html").read_text() == "new"
    assert not (dest / "regression.png").exists()  # an owned output this run did not make
    assert (dest / "my_notes.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == [".report.lock", "report"]


def test_staged_folder_sorts_owned_subfolders_and_keeps_the_users_files_in_them(tmp_path):
    """An owned name that is a folder (a sub-report) is sorted by the same rule inside:
    its old outputs go, the user's files in it stay, whether or not the new run writes
    that folder; one left empty is not carried over."""
    dest = tmp_path / "report"
    for group in ("g=1", "g=2", "g=3"):
        (dest / group / "h=1").mkdir(parents=True)
        (dest / group / "summary.md").write_text("old")
        (dest / group / "h=1" / "summary.md").write_text("old")
    (dest / "g=1" / "notes.txt").write_text("mine")        # rewritten group, a user file
    (dest / "g=2" / "h=1" / "notes.txt").write_text("mine")  # stale group, nested user file
    owned = {"summary.md", "g=1", "g=2", "g=3", "h=1"}
    with publish.staged_folder(dest, owned=owned) as staging:
        (staging / "g=1").mkdir()
        (staging / "g=1" / "summary.md").write_text("new")
    assert (dest / "g=1" / "summary.md").read_text() == "new"
    assert (dest / "g=1" / "notes.txt").read_text() == "mine"
    assert not (dest / "g=1" / "h=1").exists()              # only old outputs in it
    assert (dest / "g=2" / "h=1" / "notes.txt").read_text() == "mine"
    assert not (dest / "g=2" / "summary.md").exists()
    assert not (dest / "g=2" / "h=1" / "summary.md").exists()
    assert not (dest / "g=3").exists()


def test_staged_folder_failure_leaves_the_old_folder(tmp_path):
    dest = tmp_path / "report"
    dest.mkdir()
    (dest / "index.html").write_text("old")
    with pytest.raises(KeyboardInterrupt), publish.staged_folder(dest) as stage:
        (stage / "index.html").write_text("half")
        raise KeyboardInterrupt
    assert (dest / "index.html").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == [".report.lock", "report"]


def test_new_folder_is_created_by_one_rename(tmp_path):
    dest = tmp_path / "fresh"
    with publish.staged_folder(dest) as stage:
        (stage / "a").write_text("1")
        assert not dest.exists()
    assert (dest / "a").read_text() == "1"


def test_a_second_run_into_a_locked_folder_is_refused_naming_the_holder(tmp_path):
    dest = tmp_path / "report"
    holder = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(f"""
            import sys, time
            from dsest import publish
            with publish.staged_folder({str(dest)!r}):
                print('ready', flush=True)
                time.sleep(30)
        """)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "ready"
        with pytest.raises(publish.FolderBusy, match=f"PID {holder.pid}"):
            with publish.staged_folder(dest):
                pass
    finally:
        holder.kill()
        holder.wait()
    # The killed holder left its staging folder; the next run removes it.
    assert any(p.name.endswith(".staging") for p in tmp_path.iterdir())
    with publish.staged_folder(dest) as stage:
        (stage / "x").write_text("1")
    assert sorted(p.name for p in tmp_path.iterdir()) == [".report.lock", "report"]


def test_folder_destination_checks(tmp_path):
    (tmp_path / "file").write_text("x")
    for bad in ("-", str(tmp_path / "file"), str(tmp_path / "missing" / "report")):
        with pytest.raises(publish.ConfigError):
            publish.check_folder_destination(bad)
    assert publish.check_folder_destination(tmp_path / "r") == Path(tmp_path / "r")


def test_dot_dotdot_and_symlinked_destinations_are_resolved(tmp_path, monkeypatch):
    report = tmp_path / "report"
    (report / "inner").mkdir(parents=True)
    (report / "mine.txt").write_text("mine")
    monkeypatch.chdir(report / "inner")
    with publish.staged_folder("..") as stage:  # the report folder, named from inside it
        assert stage.parent == tmp_path  # beside the destination, not inside it
        (stage / "index.html").write_text("new")
    assert (report / "index.html").read_text() == "new"
    assert (report / "mine.txt").read_text() == "mine" and (report / "inner").is_dir()
    assert publish.was_published(report)
    link = tmp_path / "link"
    link.symlink_to(report)
    with publish.staged_folder(link) as stage:
        (stage / "index.html").write_text("newer")
    assert link.is_symlink() and (report / "index.html").read_text() == "newer"
    with pytest.raises(publish.ConfigError, match="root"):
        publish.check_folder_destination("/")
