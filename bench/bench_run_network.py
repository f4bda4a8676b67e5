"""``dsest run --protocol network`` side by side: an earlier commit against the working tree.

    .venv/bin/python bench/bench_run_network.py --old dfd5697           # one round
    .venv/bin/python bench/bench_run_network.py --old HEAD --rounds 2 --stages

The earlier commit is checked out with ``git worktree add --detach`` into a
temporary folder and run from a shadow tree of symlinks in the installed layout
(``pyproject.toml``'s ``package-dir``: ``cli/`` is ``dsest.cli`` ...), put first
on ``PYTHONPATH``; the working tree runs as installed. Each command is a fresh
process, timed for wall and CPU time (user + system), its peak RSS taken with
``wait4`` from a small helper process (a parent's peak would otherwise carry
over into the child's). With ``--stages`` the three steps of the run
(``ingest synth``, ``estimate``, ``report``) are also timed one by one, so the
total can be attributed. Rounds alternate old and new.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: Runs argv[1:] in a child forked from this small interpreter; prints status, KiB, CPU s.
PEAK = """
import os, sys
pid = os.fork()
if pid == 0:
    os.execvpe(sys.argv[1], sys.argv[1:], os.environ)
_, status, usage = os.wait4(pid, 0)
print(os.waitstatus_to_exitcode(status), usage.ru_maxrss, usage.ru_utime + usage.ru_stime)
"""
MAIN = "from dsest.cli.main import main; main()"


def shadow_tree(source: Path, dest: Path) -> None:
    """The installed layout of the checkout ``source`` as symlinks under ``dest``."""
    config = tomllib.loads((source / "pyproject.toml").read_text())
    package_dir: dict[str, str] = config["tool"]["setuptools"]["package-dir"]
    for package, folder in package_dir.items():
        target = dest.joinpath(*package.split("."))
        target.mkdir(parents=True, exist_ok=True)
        for src in sorted((source / folder).glob("*.py")):
            (target / src.name).symlink_to(src)
        for sub in sorted((source / folder).iterdir()):  # subpackages found by setuptools
            if (sub / "__init__.py").is_file() and f"{package}.{sub.name}" not in package_dir:
                (target / sub.name).symlink_to(sub, target_is_directory=True)


def measure(args: list[str], pythonpath: str | None) -> tuple[float, float, int]:
    """Wall s, CPU s and peak RSS (bytes) of ``dsest args`` in a fresh process."""
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = pythonpath
    cmd = [sys.executable, "-c", PEAK, sys.executable, "-c", MAIN, *args]
    start = time.perf_counter()
    # Not from the repository's root: there ``-c`` puts the work tree first on sys.path
    # (its dsest/ folder), ahead of the old checkout's shadow tree on PYTHONPATH.
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=tempfile.gettempdir())
    wall = time.perf_counter() - start
    status, kib, cpu = proc.stdout.split()
    if int(status) != 0:
        raise SystemExit(f"dsest {' '.join(args)} failed ({status}): {proc.stderr[-2000:]}")
    return wall, float(cpu), int(kib) * 1024


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--old", default="HEAD", help="the earlier commit (default HEAD)")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--stages", action="store_true", help="also time synth, estimate, report")
    ap.add_argument("--protocol", default="network")
    args = ap.parse_args()
    rev = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short", args.old],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    rows: dict[str, dict[str, list[tuple[float, float, int]]]] = {"old": {}, "new": {}}
    sizes: dict[str, int] = {}
    with tempfile.TemporaryDirectory(prefix="dsest-bench-") as tmp_name:
        tmp = Path(tmp_name)
        checkout = tmp / "checkout"
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(checkout), rev],
            check=True,
            capture_output=True,
        )
        try:
            shadow_tree(checkout, tmp / "shadow")
            paths = {"old": str(tmp / "shadow"), "new": None}
            for _ in range(args.rounds):
                for who in ("old", "new"):
                    out = tmp / f"{who}-run"
                    shutil.rmtree(out, ignore_errors=True)
                    steps = [("run", ["-q", "run", "--protocol", args.protocol, "-o", str(out)])]
                    if args.stages:
                        trials, results = tmp / f"{who}-t.parquet", tmp / f"{who}-r.parquet"
                        steps += [
                            (
                                "ingest synth",
                                [
                                    "-q",
                                    "ingest",
                                    "synth",
                                    "--protocol",
                                    args.protocol,
                                    "-o",
                                    str(trials),
                                ],
                            ),
                            ("estimate", ["-q", "estimate", str(trials), "-o", str(results)]),
                            (
                                "report",
                                [
                                    "-q",
                                    "report",
                                    str(results),
                                    "--samples",
                                    str(trials),
                                    "-o",
                                    str(tmp / f"{who}-report"),
                                ],
                            ),
                        ]
                    for name, cmd in steps:
                        for p in (tmp / f"{who}-t.parquet", tmp / f"{who}-r.parquet"):
                            if name == "ingest synth":
                                p.unlink(missing_ok=True)
                        shutil.rmtree(tmp / f"{who}-report", ignore_errors=True)
                        result = measure(cmd, paths[who])
                        rows[who].setdefault(name, []).append(result)
                        print(
                            f"{who} {name}: {result[0]:.1f} s wall, {result[1]:.1f} s CPU, "
                            f"{result[2] / 1e6:.0f} MB",
                            file=sys.stderr,
                        )
                    sizes[who] = (out / "trials.parquet").stat().st_size
        finally:
            subprocess.run(
                ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(checkout)],
                capture_output=True,
            )
    print(
        f"\ndsest run --protocol {args.protocol}: {rev} (old) against the working tree "
        f"(new), {args.rounds} round(s), medians\n"
    )
    print(
        "| step | old wall s | new wall s | ratio | old CPU s | new CPU s | old peak MB | "
        "new peak MB |"
    )
    print("|---|---|---|---|---|---|---|---|")
    med = statistics.median
    for name in rows["new"]:
        o, n = rows["old"][name], rows["new"][name]
        ow, nw = med(r[0] for r in o), med(r[0] for r in n)
        print(
            f"| {name} | {ow:.1f} | {nw:.1f} | {nw / ow:.2f} | {med(r[1] for r in o):.1f} | "
            f"{med(r[1] for r in n):.1f} | {max(r[2] for r in o) / 1e6:.0f} | "
            f"{max(r[2] for r in n) / 1e6:.0f} |"
        )
    print(f"\ntrials.parquet: old {sizes['old'] / 1e9:.2f} GB, new {sizes['new'] / 1e9:.2f} GB")


if __name__ == "__main__":
    main()
