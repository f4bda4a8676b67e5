"""Atomic publication: files and folders are the complete old or the complete new one; a
user's files are never removed (only what a folder's manifest lists, unchanged); the lock
exists only while held."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time
import types
from pathlib import Path

import pytest

from dsest import folderlock, publish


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


def _manifest() -> types.ModuleType:
    """dsest.manifest (imported here: the tests of the old rules run without it)."""
    from dsest import manifest

    return manifest


def _dead_pid() -> int:
    proc = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        capture_output=True,
        text=True,
        check=True,
    )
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
    writes = {"index.html", "regression.png"}
    with publish.staged_folder(dest, writes) as stage:
        (stage / "index.html").write_text("old")
        (stage / "regression.png").write_text("old figure")
    (dest / "my_notes.txt").write_text("mine")
    with publish.staged_folder(dest, writes) as stage:
        assert stage.parent == tmp_path and stage.name.endswith(".staging")
        (stage / "index.html").write_text("new")
        assert (dest / "index.html").read_text() == "old"  # nothing visible yet
    assert (dest / "index.html").read_text() == "new"
    assert not (dest / "regression.png").exists()  # an old output this run did not make
    assert (dest / "my_notes.txt").read_text() == "mine"
    assert set(_manifest().Manifest.read(dest).files) == {"index.html"}  # not the user's notes
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]  # no lock file left


def _sub_reports() -> publish.Layout:
    return publish.Layout(
        files=frozenset({"summary.md"}), folders=("*=*",), sub_files=frozenset({"summary.md"})
    )


def test_staged_folder_sorts_subfolders_file_by_file_and_keeps_the_users_files_in_them(tmp_path):
    """dsest's sub-folders (per group) are sorted file by file: their old outputs go, the
    user's files in them stay, whether or not the new run writes that folder; one left
    empty is not carried over."""
    dest = tmp_path / "report"
    with publish.staged_folder(dest, _sub_reports()) as staging:
        for group in ("g=1", "g=2", "g=3"):
            (staging / group / "h=1").mkdir(parents=True)
            (staging / group / "summary.md").write_text("old")
            (staging / group / "h=1" / "summary.md").write_text("old")
    (dest / "g=1" / "notes.txt").write_text("mine")  # rewritten group, a user file
    (dest / "g=2" / "h=1" / "notes.txt").write_text("mine")  # stale group, nested user file
    (dest / "empty").mkdir()  # the user's empty folder
    with publish.staged_folder(dest, _sub_reports()) as staging:
        (staging / "g=1").mkdir()
        (staging / "g=1" / "summary.md").write_text("new")
    assert (dest / "g=1" / "summary.md").read_text() == "new"
    assert (dest / "g=1" / "notes.txt").read_text() == "mine"
    assert not (dest / "g=1" / "h=1").exists()  # only old outputs in it
    assert (dest / "g=2" / "h=1" / "notes.txt").read_text() == "mine"
    assert not (dest / "g=2" / "summary.md").exists()
    assert not (dest / "g=2" / "h=1" / "summary.md").exists()
    assert not (dest / "g=3").exists()
    assert (dest / "empty").is_dir()
    assert set(_manifest().Manifest.read(dest).files) == {"g=1/summary.md"}


def test_staged_folder_failure_leaves_the_old_folder(tmp_path):
    dest = tmp_path / "report"
    dest.mkdir()
    (dest / "index.html").write_text("old")
    with pytest.raises(KeyboardInterrupt), publish.staged_folder(dest) as stage:
        (stage / "index.html").write_text("half")
        raise KeyboardInterrupt
    assert (dest / "index.html").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]


def test_new_folder_is_created_by_one_rename(tmp_path):
    dest = tmp_path / "fresh"
    with publish.staged_folder(dest) as stage:
        (stage / "a").write_text("1")
        assert not dest.exists()
    assert (dest / "a").read_text() == "1"


def test_a_second_run_into_a_locked_folder_is_refused_naming_the_holder(tmp_path):
    dest = tmp_path / "report"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            textwrap.dedent(f"""
            import sys, time
            from dsest import publish
            with publish.staged_folder({str(dest)!r}):
                print('ready', flush=True)
                time.sleep(30)
        """),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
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
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]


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


# -- whose a file is: the manifest decides, never the name -----------------------------------


def _report() -> publish.Layout:
    """A report's places: two file names, at the top and in its sub-reports."""
    return publish.Layout(
        files=frozenset({"index.html", "summary.md"}),
        folders=("observer_*", "*=*"),
        sub_files=frozenset({"index.html", "summary.md"}),
    )


def _made(dest: Path, files: dict[str, str], layout: publish.Layout | None = None) -> None:
    """A folder dsest made (with its manifest): ``files``, relative path -> text."""
    with publish.staged_folder(dest, layout or _report()) as staging:
        for name, text in files.items():
            path = staging / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


@pytest.mark.parametrize(
    "name",
    [
        "index.html",
        "subject=S01/session=1/trials.parquet",
        "observer_x/index.html",
        "observer_x",
        "g=1",
    ],
)
def test_a_users_file_where_a_run_writes_is_refused_before_the_run(tmp_path, name):
    """In a folder with no manifest (made by the user, or an older dsest), a file at a
    name the run writes, or in a sub-folder of a name it gives its sub-reports, is the
    user's: refused on entry (the block never runs), naming it, leaving nothing behind."""
    dest = tmp_path / "rep"
    (dest / name).parent.mkdir(parents=True, exist_ok=True)
    (dest / name).write_text("the user's")
    (dest / "notes.txt").write_text("mine")
    before = _snapshot(dest)
    ran = []
    with pytest.raises(publish.ConfigError, match="move") as caught:
        with publish.staged_folder(dest, _report()):
            ran.append(1)
    assert str(dest / name) in str(caught.value) and "no .dsest-manifest.json" in str(caught.value)
    assert ran == [] and _snapshot(dest) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]  # no lock, no staging


def test_a_users_file_elsewhere_is_kept_whatever_its_name(tmp_path):
    dest = tmp_path / "rep"
    (dest / "data" / "subject=S01").mkdir(parents=True)  # not a place a report writes
    (dest / "data" / "subject=S01" / "index.html").write_text("the user's")
    (dest / "index.htm").write_text("the user's")
    with publish.staged_folder(dest, _report()) as staging:
        (staging / "index.html").write_text("new")
    assert (dest / "data" / "subject=S01" / "index.html").read_text() == "the user's"
    assert (dest / "index.htm").read_text() == "the user's"


def test_a_file_dsest_wrote_and_that_changed_since_is_the_users(tmp_path):
    dest = tmp_path / "rep"
    _made(dest, {"index.html": "old", "summary.md": "old", "observer_x/summary.md": "old"})
    (dest / "index.html").write_text("edited by hand")
    with pytest.raises(publish.ConfigError, match="changed since dsest wrote it") as caught:
        with publish.staged_folder(dest, _report()):
            pass
    assert str(dest / "index.html") in str(caught.value)
    assert (dest / "index.html").read_text() == "edited by hand"
    (dest / "index.html").write_text("old")  # its bytes back: dsest's again
    # Same size, modification time set back: the status-change time still tells.
    st = (dest / "observer_x" / "summary.md").stat()
    time.sleep(0.05)  # (file times tick with the kernel's clock, every few ms)
    (dest / "observer_x" / "summary.md").write_text("OLD")
    os.utime(dest / "observer_x" / "summary.md", ns=(st.st_atime_ns, st.st_mtime_ns))
    with pytest.raises(publish.ConfigError, match="observer_x/summary.md: this file changed"):
        with publish.staged_folder(dest, _report()):
            pass
    (dest / "observer_x" / "summary.md").write_text("old")
    with publish.staged_folder(dest, _report()) as staging:
        (staging / "index.html").write_text("new")
    assert sorted(p.name for p in dest.iterdir()) == [_manifest().NAME, "index.html"]


@pytest.mark.parametrize("name", ["summary.md", "observer_y/index.html", "g=2/index.html"])
def test_a_file_that_appears_during_the_run_where_it_writes_is_refused_at_publication(
    tmp_path, name
):
    """Checked again at publication (a name the data decides, a file saved meanwhile): the
    refusal leaves the destination as it was, the user's file in it."""
    dest = tmp_path / "rep"
    _made(dest, {"index.html": "old"})
    before = _snapshot(dest)
    with pytest.raises(publish.ConfigError, match="move") as caught:
        with publish.staged_folder(dest, _report()) as staging:
            (staging / name).parent.mkdir(parents=True, exist_ok=True)
            (staging / name).write_text("new")
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            (dest / name).write_text("the user's")
    assert str(dest / name) in str(caught.value)
    assert _snapshot(dest) == {**before, name: b"the user's"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]


def test_a_users_file_where_the_new_run_writes_a_name_it_does_not_declare_is_refused(tmp_path):
    dest = tmp_path / "rep"
    _made(dest, {"index.html": "old"})
    (dest / "extra.csv").write_text("the user's")
    with pytest.raises(publish.ConfigError, match="extra.csv"):
        with publish.staged_folder(dest, _report()) as staging:
            (staging / "extra.csv").write_text("new")
    assert (dest / "extra.csv").read_text() == "the user's"


def test_another_kind_of_runs_outputs_are_kept_and_stay_dsests(tmp_path):
    """A report into a ``dsest run`` folder keeps the run's trials (dsest's, unchanged, not
    a report's name) and lists them still; a run there again replaces them."""
    dest = tmp_path / "run"
    report = _report()
    run = publish.Layout(
        files=report.files | {"trials.parquet"}, folders=report.folders, sub_files=report.sub_files
    )
    _made(dest, {"index.html": "old", "trials.parquet": "trials"}, run)
    with publish.staged_folder(dest, _report()) as staging:
        (staging / "index.html").write_text("new")
    assert (dest / "trials.parquet").read_text() == "trials"
    assert set(_manifest().Manifest.read(dest).files) == {"index.html", "trials.parquet"}
    with publish.staged_folder(dest, run) as staging:
        (staging / "index.html").write_text("newer")
    assert not (dest / "trials.parquet").exists()


def test_an_unreadable_manifest_makes_nothing_dsests(tmp_path):
    dest = tmp_path / "rep"
    _made(dest, {"index.html": "old"})
    (dest / _manifest().NAME).write_text("{not json")
    with pytest.raises(publish.ConfigError, match="index.html"):
        with publish.staged_folder(dest, _report()):
            pass


def test_a_file_saved_into_the_folder_at_the_swap_is_not_lost(tmp_path, monkeypatch):
    dest = tmp_path / "rep"
    _made(dest, {"index.html": "old"})
    exchange = publish._exchange

    def late_save(a: Path, b: Path) -> None:
        (b / "index.html").unlink()  # (not dsest's any more: sorted already)
        (b / "late.txt").write_text("saved at the swap")
        (b / "sub").mkdir()
        (b / "sub" / "late.txt").write_text("saved at the swap")
        exchange(a, b)

    monkeypatch.setattr(publish, "_exchange", late_save)
    with publish.staged_folder(dest, _report()) as staging:
        (staging / "index.html").write_text("new")
        (staging / "sub").mkdir()
        (staging / "sub" / "late.txt").write_text("dsest's")
    assert (dest / "late.txt").read_text() == "saved at the swap"
    assert (dest / "sub" / "late.txt").read_text() == "dsest's"
    (kept,) = [p for p in (dest / "sub").iterdir() if p.name.startswith("late.txt.kept-")]
    assert kept.read_text() == "saved at the swap"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]


# -- the lock: only while held ---------------------------------------------------------------


def test_the_lock_file_exists_only_while_held(tmp_path):
    dest = tmp_path / "rep"
    lock = publish.FolderLock(dest)
    with lock:
        assert lock.path.read_text().strip() == str(os.getpid())
    assert not lock.path.exists()
    lock.path.write_text("12345\n")  # left by a SIGKILL'd holder: free, taken and removed
    with publish.FolderLock(dest):
        pass
    assert list(tmp_path.iterdir()) == []


def test_a_lock_removed_between_open_and_flock_is_taken_again(tmp_path, monkeypatch):
    """The holder removed the file after we opened it and before our flock (and someone
    made a new one): we must not hold the removed file but the one at the path."""
    dest = tmp_path / "rep"
    lock = publish.FolderLock(dest)
    calls = []
    flock = folderlock.fcntl.flock

    def racing(fd: int, op: int) -> None:
        if not calls:
            os.unlink(lock.path)
            lock.path.write_text("")
        calls.append(fd)
        flock(fd, op)

    monkeypatch.setattr(folderlock.fcntl, "flock", racing)
    with lock:
        assert len(calls) == 2
        assert os.stat(lock.path).st_ino == os.fstat(lock._fd).st_ino
    assert not lock.path.exists()


@pytest.mark.parametrize("kind", ["folder", "symlink"])
def test_a_lock_path_that_cannot_be_a_lock_file_is_a_usage_error(tmp_path, kind):
    dest = tmp_path / "rep"
    path = tmp_path / ".rep.lock"
    if kind == "folder":
        path.mkdir()
    else:
        path.symlink_to(tmp_path / "elsewhere")
    with pytest.raises(publish.ConfigError, match=r"\.rep\.lock is a") as caught:
        with publish.staged_folder(dest):
            pass
    assert "\n" not in str(caught.value) and "remove" in str(caught.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == [".rep.lock"]


def test_a_busy_folder_leaves_the_holders_lock_alone(tmp_path):
    dest = tmp_path / "rep"
    with publish.FolderLock(dest) as held:
        with pytest.raises(publish.FolderBusy):
            with publish.staged_folder(dest):
                pass
        assert held.path.exists()
    assert list(tmp_path.iterdir()) == []


def test_dead_runs_temporaries_anywhere_below_a_folder_go(tmp_path):
    (tmp_path / "a=1" / "b=2").mkdir(parents=True)
    dead = tmp_path / "a=1" / "b=2" / f".part.parquet.{_dead_pid()}.0123abcd.tmp"
    live = tmp_path / "a=1" / f".part.parquet.{os.getppid()}.0123abcd.tmp"
    mine = tmp_path / "a=1" / ".part.parquet.notapid.tmp"
    for p in (dead, live, mine):
        p.write_bytes(b"x")
    assert publish.remove_dead_temporaries(tmp_path) == [dead]
    assert live.exists() and mine.exists()
