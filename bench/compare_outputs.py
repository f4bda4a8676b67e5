"""Are ``dsest run``'s outputs byte-identical between an earlier commit and the working tree?

    .venv/bin/python bench/compare_outputs.py --old HEAD --protocol paper
    .venv/bin/python bench/compare_outputs.py --old 5acd47f --protocol network --keep /tmp/ref
    .venv/bin/python bench/compare_outputs.py --reference /tmp/ref/old-network --protocol network

Runs ``dsest run --protocol P`` with the earlier commit (checked out with ``git worktree``
and run from a shadow tree in the installed layout, as ``bench_run_network.py`` does) and
with the working tree, then compares every file of the two folders: the same names, and
the same bytes (both runs write into one path, then move) except for what records the
moment of the run — the provenance's
``created_utc`` (in Parquet metadata, HTML, Markdown and CSV files) and the SHA-256s of
input files that hold it (masked before comparing)
and, in the folder's manifest, the hashes of the files that hold it. Parquet files are
compared on their data and their metadata with the timestamps masked. ``--reference DIR``
compares against a folder kept from an earlier run (``--keep``) instead of running the old
commit again. Exit 0 when everything matches; the differing files are listed otherwise.
"""

from __future__ import annotations

import argparse
import fcntl
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pyarrow.parquet as pq
from bench_run_network import ROOT, measure, shadow_tree

STAMP = re.compile(rb"\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2}(?:\.\d+)?(?:\+00:00|Z)")
#: A SHA-256 in a report names an input file, whose bytes hold its own timestamp.
SHA256 = re.compile(rb"\b[0-9a-f]{64}\b")
MANIFEST = ".dsest-manifest.json"


def masked(data: bytes) -> bytes:
    """``data`` with every ISO timestamp and SHA-256 replaced by a fixed text."""
    return SHA256.sub(b"<sha256>", STAMP.sub(b"<created>", data))


def parquet_same(a: Path, b: Path) -> bool:
    """The same table and the same metadata but the timestamps."""
    fa, fb = pq.ParquetFile(a), pq.ParquetFile(b)
    # ARROW:schema is the schema with this metadata inside, base64-encoded: derived.
    meta_a = {k: masked(v) for k, v in (fa.metadata.metadata or {}).items() if k != b"ARROW:schema"}
    meta_b = {k: masked(v) for k, v in (fb.metadata.metadata or {}).items() if k != b"ARROW:schema"}
    if meta_a != meta_b or fa.metadata.num_row_groups != fb.metadata.num_row_groups:
        return False
    # Row group by row group: a network protocol's trials file is 1.1 GB on disk and
    # tens of GB in memory.
    return all(
        fa.read_row_group(i).equals(fb.read_row_group(i)) for i in range(fa.metadata.num_row_groups)
    )


def files_of(folder: Path) -> dict[str, Path]:
    return {p.relative_to(folder).as_posix(): p for p in sorted(folder.rglob("*")) if p.is_file()}


def compare(old: Path, new: Path) -> list[str]:
    """The differences between two run folders, one line each (empty: identical)."""
    a, b = files_of(old), files_of(new)
    out = [f"only in old: {n}" for n in sorted(set(a) - set(b))]
    out += [f"only in new: {n}" for n in sorted(set(b) - set(a))]
    stamped: set[str] = set()
    for name in sorted(set(a) & set(b)):
        if name.endswith(MANIFEST):
            continue
        da, db = a[name].read_bytes(), b[name].read_bytes()
        if da == db:
            continue
        stamped.add(name)
        if name.endswith(".parquet"):
            same = parquet_same(a[name], b[name])
        else:
            same = masked(da) == masked(db)
        if not same:
            out.append(f"differs: {name}")
    for name in sorted(n for n in set(a) & set(b) if n.endswith(MANIFEST)):
        folder = name[: -len(MANIFEST)]
        ja, jb = (json.loads(p[name].read_text()) for p in (a, b))
        for record in (ja, jb):
            for rel, entry in record.get("files", {}).items():
                entry.pop("stamp", None)
                if folder + rel in stamped:
                    entry.pop("sha256", None)
                    entry.pop("size", None)
        if ja != jb:
            out.append(f"differs: {name} (beyond the stamped files' hashes)")
    return out


#: Both runs write here, then move to their own folder: the outputs name their own path.
RUN_AT = Path(tempfile.gettempdir()) / "dsest-compare-run"


def run(protocol: str, out: Path, pythonpath: str | None) -> None:
    shutil.rmtree(out, ignore_errors=True)
    # One comparison at a time on this machine may use the shared path.
    with open(f"{RUN_AT}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        shutil.rmtree(RUN_AT, ignore_errors=True)
        wall, _, peak = measure(
            ["-q", "run", "--protocol", protocol, "-o", str(RUN_AT)], pythonpath
        )
        RUN_AT.rename(out)
    print(f"{'old' if pythonpath else 'new'}: {wall:.1f} s, {peak / 1e6:.0f} MB", file=sys.stderr)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--old", default="HEAD", help="the earlier commit (default HEAD)")
    ap.add_argument("--reference", type=Path, help="a kept old run folder instead of --old")
    ap.add_argument("--protocol", default="paper")
    ap.add_argument("--keep", type=Path, help="keep both run folders under this folder")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="dsest-compare-") as tmp_name:
        tmp = args.keep or Path(tmp_name)
        tmp.mkdir(parents=True, exist_ok=True)
        old = args.reference or tmp / f"old-{args.protocol}"
        if args.reference is None:
            checkout = Path(tmp_name) / "checkout"
            subprocess.run(
                ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(checkout), args.old],
                check=True,
                capture_output=True,
            )
            try:
                shadow_tree(checkout, Path(tmp_name) / "shadow")
                run(args.protocol, old, str(Path(tmp_name) / "shadow"))
            finally:
                subprocess.run(
                    ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(checkout)],
                    capture_output=True,
                )
        new = tmp / f"new-{args.protocol}"
        run(args.protocol, new, None)
        differences = compare(old, new)
        count = len(files_of(new))
    for line in differences:
        print(line)
    print(f"{args.protocol}: {count} files, {'identical' if not differences else 'DIFFERENT'}")
    sys.exit(1 if differences else 0)


if __name__ == "__main__":
    main()
