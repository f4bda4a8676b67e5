"""``--scheduler dask://HOST:PORT`` that is not a dask scheduler (another protocol, an HTTP
server, silence, a port nothing listens on), in ``dsest sweep``, ``dsest plan`` and ``dsest
estimate STUDY/``: exit 2 within the probe's bound, one line naming the address, nothing
left behind; and the examples of ``--help`` and docs/ use documentation host names.
The fake servers listen on 127.0.0.1 only (tests/fakeservers.py)."""

import contextlib
import re
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from dsest import engine
from dsest.cli.main import cli
from tests.builders import plan_options, sweep_grid
from tests.fakeservers import closed_port, fake_server
from tests.jobs.studies import write_study

ROOT = Path(__file__).resolve().parents[2]

GRID = sweep_grid('"noise.force_sd" = [0.05, 0.3]')


def _address(kind: str) -> contextlib.AbstractContextManager[str]:
    return contextlib.nullcontext(closed_port()) if kind == "closed" else fake_server(kind)


def _command(name: str, tmp_path: Path) -> list[str]:
    if name == "sweep":
        grid = tmp_path / "g.toml"
        grid.write_text(GRID)
        return ["sweep", str(grid), "-o", str(tmp_path / "out")]
    if name == "plan":
        return ["plan", *plan_options(4), "-o", str(tmp_path / "out")]
    write_study(tmp_path / "study", 1, 1, n=200)
    return ["estimate", str(tmp_path / "study"), "-o", str(tmp_path / "out")]


@pytest.mark.parametrize(
    "name, kind",
    [
        ("sweep", "garbage"),
        ("sweep", "http"),
        ("sweep", "silent"),
        ("sweep", "closes"),
        ("sweep", "closed"),
        ("plan", "garbage"),
        ("plan", "http"),
        ("estimate", "garbage"),
        ("estimate", "http"),
        ("estimate", "closed"),
    ],
)
def test_a_scheduler_that_is_not_dask_exits_2_in_one_line_and_leaves_nothing(
    tmp_path, monkeypatch, name, kind
):
    monkeypatch.setattr(engine, "PROBE_TIMEOUT_S", 1.0, raising=False)
    args = _command(name, tmp_path)
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    with _address(kind) as address:
        start = time.monotonic()
        result = CliRunner().invoke(cli, [*args, "--scheduler", address])
        elapsed = time.monotonic() - start
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: --scheduler: "), result.output
    assert address in lines[0] and "Traceback" not in result.output
    assert ("is not a dask scheduler" if kind != "closed" else "nothing listens") in lines[0]
    assert elapsed < 3.0  # the probe's bound (1 s here, 5 s by default) and the start
    # no output folder, no parts/, no lock, no staging folder: nothing was created
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before


#: A scheduler address in an example: dask://HOST:PORT (a placeholder) or a host name of
#: the documentation domains (RFC 2606), never an address a reader might copy.
_EXAMPLE = re.compile(r"(?:dask|tcp)://([\w.\-\[\]:]+?):\d+")


def _hosts(text: str) -> set[str]:
    return {m.group(1) for m in _EXAMPLE.finditer(text)}


def _documentation_host(host: str) -> bool:
    return (
        host in ("HOST", "127.0.0.1")
        or re.fullmatch(r"([\w\-]+\.)*example\.(org|com|net)", host) is not None
    )


@pytest.mark.parametrize("command", ["estimate", "track", "sweep", "plan"])
def test_help_examples_use_documentation_host_names(command):
    result = CliRunner().invoke(cli, [command, "--help"])
    assert result.exit_code == 0
    assert all(_documentation_host(h) for h in _hosts(result.output)), _hosts(result.output)


def test_docs_examples_use_documentation_host_names():
    found = {
        path.name: _hosts(path.read_text(encoding="utf-8"))
        for path in sorted((ROOT / "docs").glob("*.md"))
    }
    assert found["studies.md"]  # the page of the engines has examples
    assert {
        name: sorted(h for h in hosts if not _documentation_host(h))
        for name, hosts in found.items()
    } == {name: [] for name in found}
