"""The ``dsest`` command group."""

from __future__ import annotations

import gc
import os
import signal
import sys
from typing import Any

import click

from dsest.cli.common import (
    Settings,
    echo_err,
    float_warning_options,
    interrupted,
    on_interrupt,
    one_line_errors,
    verbosity_options,
)
from dsest.cli.lazy import LazyGroup

__all__ = ["COMMANDS", "DsestGroup", "cli", "install_signal_handlers", "main", "quiet_workers"]


COMMANDS = {
    "ingest": (
        "dsest.cli.ingest",
        "ingest",
        "Make a trials file: simulate (synth) or read robot logs (csv, mcap, mat, rosbag).",
    ),
    "estimate": (
        "dsest.cli.estimate",
        "estimate",
        "Estimate stiffness per trial (naive, OLS, NWLS) -> results file.",
    ),
    "report": (
        "dsest.cli.report",
        "report",
        "Figures, Wilcoxon statistics and an HTML page from a results file.",
    ),
    "run": (
        "dsest.cli.run",
        "run",
        "Simulate, estimate and report in one go (the paper's protocol by default).",
    ),
    "track": (
        "dsest.cli.track",
        "track",
        "Track a time-varying stiffness with recursive estimators -> tracks file.",
    ),
    "info": ("dsest.cli.info", "info", "What a table file holds and how it was made."),
    "sweep": ("dsest.cli.sweep", "sweep", "Simulation study over a grid of simulator keys."),
    "plan": ("dsest.cli.plan", "plan", "Repeats needed to detect a stiffness change (power)."),
}


class DsestGroup(LazyGroup):
    """The ``dsest`` group: every usage error of every command (a bad option value, a
    missing argument, an unknown command or option) is one ``error:`` line, exit 2, in
    one place (:func:`dsest.cli.common.one_line_errors`), whether the group runs as the
    ``dsest`` program or under click's test runner."""

    def make_context(
        self,
        info_name: str | None,
        args: list[str],
        parent: click.Context | None = None,
        **extra: Any,
    ) -> click.Context:
        with one_line_errors():
            return super().make_context(info_name, args, parent, **extra)

    def invoke(self, ctx: click.Context) -> Any:
        with one_line_errors():  # the subcommands' options are parsed in here
            return super().invoke(ctx)


@click.group(
    cls=DsestGroup, lazy=COMMANDS, context_settings={"help_option_names": ["-h", "--help"]}
)
@click.version_option(package_name="dsest", prog_name="dsest")
@verbosity_options
def cli() -> None:
    """Delay-compensated stiffness estimation for robot-mediated dyadic interaction.

    A typical run: make trials (dsest ingest synth, or from robot logs), estimate
    the novice's stiffness per trial, then report:

    \b
      dsest ingest synth -o trials.parquet
      dsest estimate trials.parquet -o results.parquet
      dsest report results.parquet --samples trials.parquet -o report/

    or all three at once: dsest run -o report/

    Files are Parquet; '-' reads or writes an Arrow IPC stream through a pipe.
    Exit codes: 0 ok, 1 unexpected error, 2 usage error, 3 bad input data.
    """


def install_signal_handlers() -> None:
    """SIGINT and SIGTERM unwind as KeyboardInterrupt (so temporary outputs are removed)
    and are recorded, so an error they caused is reported as the interruption it is.

    SIGPIPE stays ignored (Python's own setting): a write to a pipe whose reader is gone
    fails instead of killing the process. On stderr (``dsest … 2>&1 | head -1``) the work
    goes on without messages (:func:`dsest.cli.common.echo_err`); on stdout (``-o -``)
    the command ends quietly, its output unwritten."""
    signal.signal(signal.SIGINT, on_interrupt)
    signal.signal(signal.SIGTERM, on_interrupt)
    try:
        signal.signal(signal.SIGPIPE, signal.SIG_IGN)
    except (AttributeError, ValueError):  # pragma: no cover - not on every platform
        pass


def quiet_workers() -> None:
    """Worker processes (local pools, spawned ingest workers) inherit the filter of numpy's
    floating-point warnings through ``PYTHONWARNINGS``: nothing of theirs reaches stderr
    either."""
    if "--debug" in sys.argv[1:]:
        return
    entries = [e for e in os.environ.get("PYTHONWARNINGS", "").split(",") if e]
    os.environ["PYTHONWARNINGS"] = ",".join([*entries, float_warning_options()])


def main() -> None:
    """Console-script entry point."""
    install_signal_handlers()
    quiet_workers()
    code = 0
    try:
        cli.main(prog_name="dsest", obj=Settings(process_exits=True), standalone_mode=False)
    except click.exceptions.Exit as exc:
        code = exc.exit_code
    except click.ClickException as exc:
        exc.show()
        code = exc.exit_code
    except (click.exceptions.Abort, KeyboardInterrupt):
        # Interrupted outside a command's body (while parsing or importing): nothing begun.
        echo_err("dsest: interrupted")
        code = 130
    except Exception:
        if not interrupted():
            raise
        # The signal surfaced as another error while a command module was imported.
        echo_err("dsest: interrupted")
        code = 130
    finally:
        # Everything is written by now: move all objects out of the collector's reach, so
        # the interpreter's final collection does not traverse them (10-25 ms after estimate).
        gc.freeze()
    sys.exit(code)
