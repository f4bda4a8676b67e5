"""Type-check dsest as it installs: ``python tests/typecheck.py`` (exit code of mypy).

The repository's top-level folders install as subpackages of ``dsest`` (``cli/`` is
``dsest.cli``), a layout mypy cannot follow from the work tree. This script builds a
shadow tree of symlinks with the installed layout (from ``pyproject.toml``'s
``package-dir``) in a temporary folder and runs mypy on it with the project's
``[tool.mypy]`` configuration. Error paths are mapped back to the work tree.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _folder(package: str, package_dir: dict[str, str]) -> str:
    """The work-tree folder of ``package``: its own ``package-dir`` entry, else its parent's."""
    head, _, tail = package.rpartition(".")
    if package in package_dir or not head:
        return package_dir.get(package, package)
    return f"{_folder(head, package_dir)}/{tail}"


def shadow_tree(dest: Path) -> dict[str, str]:
    """Symlink every package folder into ``dest`` as it installs; {shadow path: source}."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    setuptools = config["tool"]["setuptools"]
    package_dir: dict[str, str] = setuptools["package-dir"]
    back: dict[str, str] = {}
    for package in setuptools["packages"]:
        folder = _folder(package, package_dir)
        target = dest.joinpath(*package.split("."))
        target.mkdir(parents=True, exist_ok=True)
        for src in sorted((ROOT / folder).glob("*.py")):
            (target / src.name).symlink_to(src)
            back[str(target / src.name)] = str(src.relative_to(ROOT))
    return back


def main(argv: list[str]) -> int:
    with tempfile.TemporaryDirectory(prefix="dsest-mypy-") as tmp:
        back = shadow_tree(Path(tmp))
        # DSEST_MYPY_CACHE: a cache of its own for each of several checks run at once.
        cache = Path(os.environ.get("DSEST_MYPY_CACHE", ROOT / ".mypy_cache"))
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "mypy",
                "--config-file",
                str(ROOT / "pyproject.toml"),
                "--cache-dir",
                str(cache),
                *(["--no-incremental"] if "--fresh" in argv else []),
                "-p",
                "dsest",
                *[a for a in argv if a != "--fresh"],
            ],
            cwd=tmp,
            capture_output=True,
            text=True,
            check=False,
        )
        out = proc.stdout
        for shadow, src in sorted(back.items(), key=lambda kv: -len(kv[0])):
            out = out.replace(str(Path(shadow).relative_to(tmp)), src)
        sys.stdout.write(out)
        sys.stderr.write(proc.stderr)
        return proc.returncode


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
