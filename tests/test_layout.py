"""Package layout: the wheel holds only dsest/, code imports dsest.x, the CLI starts light."""

import ast
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = ("cli", "ingest", "estimators", "stats", "reports")
SOURCE_DIRS = ("dsest", *FOLDERS, "tests", "bench")


def _python_files():
    for folder in SOURCE_DIRS:
        yield from (ROOT / folder).rglob("*.py")


def test_no_bare_top_level_imports():
    offenders = []
    for path in _python_files():
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            offenders += [
                f"{path.relative_to(ROOT)}: {n}" for n in names if n.split(".")[0] in FOLDERS
            ]
    assert offenders == []


@pytest.mark.slow
def test_wheel_installs_only_dsest(tmp_path):
    # Build from a copy so that setuptools' build/ folder does not land in the work tree.
    src = tmp_path / "src"
    shutil.copytree(
        ROOT,
        src,
        ignore=shutil.ignore_patterns(
            ".git", ".venv", "build", "*.egg-info", "__pycache__", ".*_cache", ".hypothesis"
        ),
    )
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-v",
            "-w",
            str(tmp_path),
            str(src),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    # The project's own metadata is current: no deprecation warning from setuptools.
    assert "Deprecat" not in proc.stdout + proc.stderr, proc.stdout + proc.stderr
    (wheel,) = tmp_path.glob("dsest-*.whl")
    meta = zipfile.ZipFile(wheel).read(wheel.name.split("-py3")[0] + ".dist-info/METADATA")
    assert b"License-Expression: MIT" in meta and b"License-File: LICENSE" in meta
    tops = {name.split("/")[0] for name in zipfile.ZipFile(wheel).namelist()}
    assert tops == {"dsest", wheel.name.split("-py3")[0] + ".dist-info"}
    names = set(zipfile.ZipFile(wheel).namelist())
    for folder in FOLDERS:
        assert f"dsest/{folder}/__init__.py" in names
    # The installed wheel works on its own: every module imports from it, and the CLI runs.
    target = tmp_path / "site"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--no-deps",
            "-q",
            "--target",
            str(target),
            str(wheel),
        ],
        check=True,
    )
    code = (
        "import importlib, pkgutil, dsest\n"
        "mods = [m.name for m in pkgutil.walk_packages(dsest.__path__, 'dsest.')]\n"
        "for m in mods: importlib.import_module(m)\n"
        "from click.testing import CliRunner\n"
        "from dsest.cli.main import cli\n"
        "assert CliRunner().invoke(cli, ['estimate', '--help']).exit_code == 0\n"
        "from importlib.metadata import version\n"
        "assert dsest.__version__ == version('dsest'), dsest.__version__\n"
        "print(dsest.__file__, len(mods))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(target)},
    )
    assert proc.returncode == 0, proc.stderr
    where, count = proc.stdout.split()
    assert where.startswith(str(target)) and int(count) >= 15


def test_help_does_not_import_heavy_packages():
    code = (
        "import sys\n"
        "import click\n"
        "from click.testing import CliRunner\n"
        "from dsest.cli.main import cli\n"
        "def walk(group, path):\n"
        "    yield path\n"
        "    ctx = click.Context(group)\n"
        "    for name in group.list_commands(ctx):\n"
        "        sub = group.get_command(ctx, name)\n"
        "        if isinstance(sub, click.Group):\n"
        "            yield from walk(sub, path + [name])\n"
        "        else:\n"
        "            yield path + [name]\n"
        "paths = list(walk(cli, []))\n"
        "for args in paths:\n"
        "    r = CliRunner().invoke(cli, args + ['--help'])\n"
        "    assert r.exit_code == 0, (args, r.output)\n"
        "heavy = [m for m in ('numpy', 'pyarrow', 'polars', 'scipy', 'matplotlib')\n"
        "         if m in sys.modules]\n"
        "print(len(paths), ','.join(heavy))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    count, heavy = proc.stdout.split(" ")
    assert int(count) >= 3 and heavy.strip() == ""
