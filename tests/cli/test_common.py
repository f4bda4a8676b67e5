"""cli.common: a signal that surfaces as another error still ends as an interruption; a
closed stderr never stops the work; click's errors are one line."""

import errno
import io
import sys

import click
from click.testing import CliRunner

from dsest.cli import common


@click.command()
@click.option("--surface", type=click.Choice(["import", "value"]))
@common.handle_errors
def _body(surface: str) -> None:
    try:
        common.on_interrupt(2, None)
    except KeyboardInterrupt:
        # What numpy does when SIGINT lands inside its C extension's import.
        if surface == "import":
            raise ImportError("numpy._core.umath failed to import") from None
        raise ValueError("some library wrapped it") from None


def test_an_error_caused_by_a_signal_ends_as_interrupted(monkeypatch):
    monkeypatch.setattr(common, "_INTERRUPTS", [])
    result = CliRunner().invoke(_body, ["--surface", "import"])
    assert result.exit_code == 130
    assert "interrupted" in result.output
    assert "ImportError" not in result.output


@click.command()
@common.handle_errors
def _failing() -> None:
    raise ImportError("a real missing module")


def test_the_same_error_without_a_signal_is_an_error(monkeypatch):
    monkeypatch.setattr(common, "_INTERRUPTS", [])
    result = CliRunner().invoke(_failing, [])
    assert result.exit_code == 1
    assert "error: ImportError: a real missing module" in result.output


class _ClosedPipe(io.TextIOBase):
    """A stderr whose reader is gone (``2>&1 | head -1``)."""

    writes = 0

    def writable(self) -> bool:
        return True

    def write(self, text: str) -> int:
        if text:  # (click probes a stream with empty writes)
            type(self).writes += 1
        raise BrokenPipeError(errno.EPIPE, "Broken pipe")


@click.command()
@click.argument("out")
@common.handle_errors
def _talkative(out: str) -> None:
    sys.stderr = _ClosedPipe()
    common.warn("first")
    common.info("second")
    progress = common.StderrProgress("work")
    for i in range(1, 11):
        progress(i, 10)
    with open(out, "w") as fh:  # the work goes on
        fh.write("done")


def test_a_closed_stderr_stops_the_messages_not_the_work(tmp_path):
    _ClosedPipe.writes = 0
    out = tmp_path / "out.txt"
    result = CliRunner().invoke(_talkative, [str(out)])
    assert result.exit_code == 0, result.output
    assert out.read_text() == "done"
    assert _ClosedPipe.writes == 1  # tried once, then left alone


def test_click_errors_become_one_line():
    @click.command()
    @click.option("--jobs", type=click.IntRange(min=1))
    @click.argument("name", required=False)
    def command(jobs: int, name: str) -> None:
        pass

    ctx = click.Context(command, info_name="dsest estimate")
    param = command.params[0]
    bad = click.BadParameter("0 is not in the range x>=1.", ctx=ctx, param=param)
    assert common.click_error_line(bad) == "error: --jobs: 0 is not in the range x>=1"
    missing = click.MissingParameter(ctx=ctx, param=command.params[1])
    assert common.click_error_line(missing) == (
        "error: Missing argument '[NAME]'; see 'dsest estimate --help'"
    )
    assert common.click_error_line(click.ClickException("plain.")) == "error: plain"
