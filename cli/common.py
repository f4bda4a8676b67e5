"""What every dsest command shares: verbosity options, progress and warnings on stderr,
the command line for provenance, and the mapping of errors to exit codes."""

from __future__ import annotations

import contextlib
import functools
import os
import re
import shlex
import signal
import sys
import time
import traceback
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, ParamSpec, TypeVar

import click

from dsest.errors import (
    ConfigError,
    DegenerateFitError,
    DsestError,
    InputError,
    one_line,
    os_problem,
    user_path,
)
from dsest.jobs.context import JobContext, no_stage_progress
from dsest.jobs.defaults import DEFAULT_JOBS
from dsest.progress import no_progress

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_ERROR",
    "EXIT_OK",
    "EXIT_USAGE",
    "FC",
    "FLOAT_WARNINGS",
    "OneLineError",
    "P",
    "Settings",
    "StderrProgress",
    "add_options",
    "choice_option",
    "click_error_line",
    "command_line",
    "default_text",
    "dpi_option",
    "echo_err",
    "flag_for",
    "float_warning_options",
    "handle_errors",
    "ignore_float_warnings",
    "info",
    "interrupted",
    "job_context",
    "jobs_option",
    "line",
    "on_interrupt",
    "one_line_errors",
    "output_dir_option",
    "output_option",
    "settings",
    "silence_stderr",
    "verbosity_options",
    "warn",
]


EXIT_OK, EXIT_ERROR, EXIT_USAGE, EXIT_BAD_INPUT = 0, 1, 2, 3

#: A command's function (or a click command) that a decorator of options gives back,
#: with the options added to it.
FC = TypeVar("FC", bound=Callable[..., Any])
#: The parameters of a command's function (kept by :func:`handle_errors`).
P = ParamSpec("P")


@dataclass
class Settings:
    """Verbosity settings shared by a group and its subcommands."""

    quiet: bool = False
    verbose: int = 0
    debug: bool = False
    #: True in the ``dsest`` process itself (not under CliRunner): the process ends when
    #: the command does, so signals may be blocked once its outcome is decided.
    process_exits: bool = False


_INTERRUPTS: list[int] = []


def on_interrupt(signum: int, frame: Any) -> None:
    """Signal handler for SIGINT and SIGTERM: record the signal, unwind as Ctrl-C does.

    Recorded because the KeyboardInterrupt does not always reach us as itself: a signal
    that lands inside an extension module's import (numpy's ``_multiarray_umath``) comes
    out as an ImportError, which must still end as "interrupted" (130), not as an error.
    """
    _INTERRUPTS.append(signum)
    raise KeyboardInterrupt


def interrupted() -> bool:
    """Whether SIGINT or SIGTERM has reached this process (with :func:`on_interrupt`)."""
    return bool(_INTERRUPTS)


def settings() -> Settings:
    """The settings of the current invocation (root context's obj)."""
    ctx = click.get_current_context()
    root = ctx.find_root()
    if not isinstance(root.obj, Settings):
        root.obj = Settings()
    return root.obj


def _set_quiet(ctx: click.Context, param: click.Parameter, value: bool) -> bool:
    if value:
        settings().quiet = True
    return value


def _set_verbose(ctx: click.Context, param: click.Parameter, value: int) -> int:
    if value:
        settings().verbose += value
    return value


def _set_debug(ctx: click.Context, param: click.Parameter, value: bool) -> bool:
    if value:
        settings().debug = True
    return value


#: The verbosity options, as they are listed: flags, whether the option counts its
#: repeats (else it is a flag), the callback that records it in :class:`Settings`, help.
_VERBOSITY: tuple[tuple[tuple[str, ...], bool, Callable[..., Any], str], ...] = (
    (("-q", "--quiet"), False, _set_quiet, "No progress or warnings on stderr; errors only."),
    (("-v", "--verbose"), True, _set_verbose, "More messages on stderr (repeatable)."),
    (("--debug",), False, _set_debug, "Show a traceback on errors."),
)


def add_options(f: FC, options: Sequence[Callable[[FC], FC]]) -> FC:
    """``f`` with the click ``options`` (decorators: options, arguments) applied as if
    stacked above it in this order, so that its help lists them in this order."""
    for option in reversed(options):
        f = option(f)
    return f


def verbosity_options(f: FC) -> FC:
    """Add ``-q``, ``-v`` and ``--debug`` to a command (also accepted before the command)."""
    options = [
        click.option(
            *flags,
            count=count,
            is_flag=not count,
            expose_value=False,
            is_eager=True,
            callback=callback,
            help=text,
        )
        for flags, count, callback, text in _VERBOSITY
    ]
    return add_options(f, options)


def jobs_option(f: FC) -> FC:
    """Add ``--jobs N`` (parallel workers; the output does not depend on N)."""
    return click.option(
        "--jobs",
        "-j",
        type=click.IntRange(min=1),
        default=DEFAULT_JOBS,
        show_default=True,
        help="Parallel workers. The output does not depend on it.",
    )(f)


def choice_option(
    *decls: str, choices: Sequence[str], default: str, text: str
) -> Callable[[FC], FC]:
    """An option (``decls``: its flags and parameter name) that takes one of ``choices``,
    ``default`` unless given, with the help ``text`` (which shows the default)."""
    return click.option(
        *decls, type=click.Choice(choices), default=default, show_default=True, help=text
    )


def output_option(f: FC, required: bool = True) -> FC:
    """Add ``-o/--output`` (a file path, or ``-`` for an Arrow IPC stream on stdout)."""
    return click.option(
        "-o",
        "--output",
        required=required,
        metavar="PATH",
        help="Output Parquet file, or - for an Arrow IPC stream on stdout (never to a terminal).",
    )(f)


def output_dir_option(text: str) -> Callable[[FC], FC]:
    """``-o/--output DIR`` (required) with the help ``text``: a command's output folder."""
    return click.option("-o", "--output", "output", required=True, metavar="DIR", help=text)


def dpi_option(default: int, text: str) -> Callable[[FC], FC]:
    """``--dpi`` (50 to 1200, by default ``default``) with the help ``text``."""
    return click.option(
        "--dpi", type=click.IntRange(50, 1200), default=default, show_default=True, help=text
    )


def default_text(value: float) -> str:
    """A library default as an option's help states it (``[default: 1e-4]``): the shorter
    of ``0.0001`` and ``1e-4``, the plain form when they are as long (``0.05``, ``5``)."""
    plain = f"{value:g}"
    mantissa, _, exponent = f"{value:e}".partition("e")
    short = f"{mantissa.rstrip('0').rstrip('.')}e{int(exponent)}"
    return short if len(short) < len(plain) and float(short) == value else plain


def command_line() -> str:
    """The command line as typed (``dsest …``), for provenance; also under CliRunner."""
    ctx = click.get_current_context(silent=True)
    args = getattr(ctx.find_root().command, "invoked_args", None) if ctx else None
    return shlex.join(["dsest", *(sys.argv[1:] if args is None else args)])


def job_context(
    label: str | None = None, *, warnings: bool = True, stages: bool = False
) -> JobContext:
    """The context a command runs its job in: its command line (:func:`command_line`) for
    provenance, the progress on stderr (:class:`StderrProgress`) labelled ``label`` (None:
    no progress), with ``stages`` each stage's own, labelled with its name; the warnings
    on stderr (:func:`warn`), or dropped when not ``warnings``."""
    return JobContext(
        command_line(),
        progress=no_progress if label is None else StderrProgress(label),
        warn=warn if warnings else None,
        stage_progress=StderrProgress if stages else no_stage_progress,
    )


# ------------------------------------------------------------------------ stderr

#: The stderr stream that could not be written (a closed pipe, a full disk): nothing more
#: is written to it, and the work goes on.
_CLOSED: list[Any] = []


def echo_err(text: str, nl: bool = True) -> None:
    """Write ``text`` to stderr. A stderr that cannot be written (``2>&1 | head -1``: the
    pipe's reader is gone) never stops the work: writing to it stops, the command goes
    on (in the ``dsest`` process, stderr then goes to /dev/null, so that nothing else,
    the interpreter's last flush included, trips over it)."""
    stream = sys.stderr
    if stream is None or any(stream is closed for closed in _CLOSED):
        return
    try:
        click.echo(text, err=True, nl=nl)
    except (OSError, ValueError):  # EPIPE, ENOSPC, EIO; ValueError: a closed file
        _CLOSED[:] = [stream]
        ctx = click.get_current_context(silent=True)
        root = ctx.find_root().obj if ctx is not None else None
        if isinstance(root, Settings) and root.process_exits:
            silence_stderr()


def silence_stderr() -> None:
    """Point file descriptor 2 at /dev/null (the ``dsest`` process, once stderr is gone)."""
    with contextlib.suppress(OSError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 2)
        os.close(devnull)


def line(text: str) -> str:
    """``text`` as the one line dsest writes on stderr: the paths as the user gave them
    (a hidden temporary shown as its destination, the resolved ``-o`` folder as typed),
    line breaks as spaces, control characters escaped (``\\x07``)."""
    return one_line(_as_given(user_path(text)))


def _as_given(text: str) -> str:
    """``text`` with the absolute, resolved form of this command's ``-o`` path (as the
    library reports a folder output) replaced by the path as typed."""
    ctx = click.get_current_context(silent=True)
    given = ctx.params.get("output") if ctx is not None else None
    if not isinstance(given, str) or given in ("", "-"):
        return text
    shown = given.rstrip("/") or given
    for full in dict.fromkeys((os.path.realpath(given), os.path.abspath(given))):
        if full != shown and full in text:
            text = re.sub(re.escape(full) + r"(?=/|$|[\s'\":;,)])", lambda m: shown, text)
    return text


def info(message: str, level: int = 0) -> None:
    """A message on stderr, unless ``-q``; ``level`` 1+ needs ``-v``."""
    s = settings()
    if not s.quiet and s.verbose >= level:
        echo_err(line(message))


def warn(message: str) -> None:
    """A warning on stderr, unless ``-q``."""
    if not settings().quiet:
        echo_err(line(f"warning: {message}"))


class StderrProgress:
    """Progress on stderr: a line rewritten in place on a terminal, a line per 10 % otherwise.

    Silent with ``-q``.
    """

    def __init__(self, label: str, min_interval_s: float = 0.5) -> None:
        self.label = label
        self.quiet = settings().quiet
        self.tty = sys.stderr.isatty()
        self.min_interval_s = min_interval_s
        self._last = 0.0
        self._last_decile = -1
        self._start = time.monotonic()

    def __call__(self, done: int, total: int | None, label: str = "") -> None:
        if self.quiet:
            return
        now = time.monotonic()
        finished = total is not None and done >= total
        what = label or self.label
        text = f"{self.label}: {done}/{total} {what}" if total else f"{self.label}: {done} {what}"
        if self.tty:
            if finished or now - self._last >= self.min_interval_s:
                self._last = now
                end = "\n" if finished else ""
                echo_err(f"\r{line(text)} ({now - self._start:.1f} s)", nl=False)
                if end:
                    echo_err("")
            return
        decile = (10 * done // total) if total else -1
        if total and (decile > self._last_decile or finished):
            self._last_decile = decile
            if decile % 2 == 0 or finished:
                echo_err(f"{line(text)} ({now - self._start:.1f} s)")


def handle_errors(f: Callable[P, object]) -> Callable[P, None]:
    """Map dsest errors to exit codes: 3 bad input, 2 bad parameters, 1 anything else.

    One line on stderr, no traceback unless ``--debug``.
    """

    @functools.wraps(f)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> None:
        try:
            code = _run(f, args, kwargs)
        except KeyboardInterrupt:  # it came between _run's decision and here
            code = EXIT_OK if _output_published() else 130
        finally:
            if settings().process_exits:
                # The outcome is decided: a SIGINT/SIGTERM from now on must neither turn it
                # into "interrupted" nor kill the process by the signal on the way out.
                # (Ignored, not blocked: a thread mask would leave pyarrow's threads to
                # receive it, and Python restores the default action at shutdown.)
                signal.signal(signal.SIGINT, signal.SIG_IGN)
                signal.signal(signal.SIGTERM, signal.SIG_IGN)
        if code != EXIT_OK:
            sys.exit(code)

    return wrapper


def _run(f: Callable[..., object], args: tuple[Any, ...], kwargs: dict[str, Any]) -> int:
    """Run a command body; the exit code it ends with (errors reported on stderr)."""
    from dsest.publish import forget  # dsest.publish: ~30 ms that dsest --help need not pay

    forget()
    try:
        with warnings.catch_warnings():
            # A library warning that escaped (numpy, pyarrow, scipy) becomes one
            # "warning:" line without source paths, silent with -q; numpy's floating-point
            # warnings are not shown at all (the result or the error says what matters).
            warnings.showwarning = _show_warning
            if not settings().debug:
                ignore_float_warnings()
            f(*args, **kwargs)
        return EXIT_OK
    except (click.exceptions.Exit, click.exceptions.Abort, click.ClickException):
        raise
    except KeyboardInterrupt:
        if _output_published():
            return EXIT_OK  # the signal came after the final rename: the output is whole
        return _interrupted_exit()
    except BrokenPipeError:  # stdout (-o -) is a pipe whose reader is gone: end quietly
        if settings().process_exits:
            _silence_stdout()
        return EXIT_ERROR
    except (InputError, DegenerateFitError) as exc:
        _report(exc, f"error: {exc.one_line() if isinstance(exc, InputError) else exc}")
        return EXIT_BAD_INPUT
    except ConfigError as exc:
        what = exc.problem if exc.key is None else f"{flag_for(exc.key)}: {exc.problem}"
        _report(exc, f"error: {what}")
        return EXIT_USAGE
    except DsestError as exc:
        _report(exc, f"error: {exc}")
        return EXIT_ERROR
    except Exception as exc:  # the last line of defence
        if interrupted():  # the signal surfaced as another error (see on_interrupt)
            return EXIT_OK if _output_published() else _interrupted_exit()
        # Permissions, a full disk, a name too long, a read-only file system: the user's
        # to fix (exit 2), said in words, with the path as the user knows it (an error
        # that names no path is about the output being written).
        problem = os_problem(exc, _output_param())
        if problem is not None:
            _report(exc, f"error: {problem}")
            return EXIT_USAGE
        _report(exc, f"error: {type(exc).__name__}: {exc} (rerun with --debug for details)")
        return EXIT_ERROR


def _output_param() -> str | None:
    """This command's ``-o`` path, as typed (None without one, or for stdout)."""
    ctx = click.get_current_context(silent=True)
    output = ctx.params.get("output") if ctx is not None else None
    return output if isinstance(output, str) and output != "-" else None


def _silence_stdout() -> None:
    """Point stdout at /dev/null once its reader is gone, so that the interpreter's last
    flush does not fail on it (exit code 120 and a message)."""
    with contextlib.suppress(OSError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.close(devnull)


def _interrupted_exit() -> int:
    echo_err("dsest: interrupted")
    return 130


#: numpy's floating-point warnings (``overflow encountered in reduce``, ...) and those of
#: its NaN-aware reductions: never shown (with --debug they are). The values they are about
#: end as a clear error (a non-finite sample) or a null estimate with its own warning.
FLOAT_WARNINGS = (
    "overflow encountered",
    "underflow encountered",
    "invalid value encountered",
    "divide by zero encountered",
    "Mean of empty slice",
    "All-NaN slice",
    "All-NaN axis",
    "Degrees of freedom <= 0",
)


def ignore_float_warnings() -> None:
    """Filter :data:`FLOAT_WARNINGS` out in this process (inside a ``catch_warnings``)."""
    pattern = "|".join(re.escape(m) for m in FLOAT_WARNINGS)
    warnings.filterwarnings("ignore", message=f"(?:{pattern})", category=RuntimeWarning)


def float_warning_options() -> str:
    """:data:`FLOAT_WARNINGS` as ``PYTHONWARNINGS`` entries, for worker processes."""
    return ",".join(f"ignore:{m}:RuntimeWarning" for m in FLOAT_WARNINGS)


def _show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: Any = None,
    line: str | None = None,
) -> None:
    if settings().debug:
        echo_err(_line(f"warning: {category.__name__}: {message} ({filename}:{lineno})"))
    else:
        warn(str(message).splitlines()[0] if str(message) else category.__name__)


def _output_published() -> bool:
    """Whether this command's ``-o`` output (file or folder) has been published in full."""
    from dsest.publish import was_published  # dsest.publish: ~30 ms that dsest --help need not pay

    ctx = click.get_current_context(silent=True)
    output = ctx.params.get("output") if ctx is not None else None
    return isinstance(output, str) and output != "-" and was_published(output)


def flag_for(key: str) -> str:
    """The command-line flag that sets the library parameter ``key`` in this command.

    A click option whose parameter name is ``key`` (``--eps`` declared with the name
    ``eps_m``) gives its longest flag; a configuration key (``protocol.repeats``) the
    option named after its last part with it (``protocol.repeats (--repeats)``); anything else
    is shown as it is.
    """
    ctx = click.get_current_context(silent=True)
    if ctx is not None:
        # A configuration key (protocol.repeats) is also set by the option of its last
        # part (--repeats), when the command has one: show both.
        for name in dict.fromkeys((key, key.rsplit(".", 1)[-1])):
            for param in ctx.command.params:
                if param.name == name and isinstance(param, click.Option):
                    flag = max(param.opts, key=len)
                    return flag if name == key else f"{key} ({flag})"
    return key


def _report(exc: BaseException, text: str) -> None:
    if settings().debug:
        with contextlib.suppress(OSError, ValueError):
            traceback.print_exception(exc, file=sys.stderr)
    echo_err(_line(text))


_line = line  # the module-level name, for the functions whose parameter is called "line"


# ------------------------------------------------------------------- usage errors


class OneLineError(click.ClickException):
    """A click error (a bad option value, a missing argument, an unknown command) shown
    the dsest way: one ``error:`` line on stderr, with the same exit code (2 for usage)."""

    def __init__(self, text: str, exit_code: int) -> None:
        super().__init__(text)
        setattr(self, "exit_code", exit_code)  # noqa: B010 - a class variable in click's stubs

    def show(self, file: Any = None) -> None:
        echo_err(line(self.message))


def click_error_line(exc: click.ClickException) -> str:
    """The one line of a click error, as dsest's own usage errors read: a bad value names
    the option's flag first (``error: --jobs: 0 is not in the range x>=1``), an unknown
    or missing option, argument or command points to the help (``error: No such option
    '--bogus'; see 'dsest estimate --help'``)."""
    value = isinstance(exc, click.BadParameter) and not isinstance(exc, click.MissingParameter)
    if (
        isinstance(exc, click.BadParameter)
        and value
        and exc.param is not None
        and exc.param_hint is None
    ):
        param = exc.param
        name = (
            max(param.opts, key=len)
            if isinstance(param, click.Option)
            else param.human_readable_name
        )
        what = f"{name}: {exc.message}"
    else:
        what = exc.format_message()
    what = what.strip().replace(". (", " (")
    if what.endswith(".") and not what.endswith(".."):
        what = what[:-1]
    ctx = getattr(exc, "ctx", None)
    if isinstance(exc, click.UsageError) and not value and ctx is not None:
        what += f"; see '{ctx.command_path} --help'"
    return f"error: {what}"


#: What click raises to show a group's help when it is given no command (click >= 8.2).
_HELP_ERRORS: tuple[type[Exception], ...] = tuple(
    e for e in (getattr(click.exceptions, "NoArgsIsHelpError", None),) if e is not None
)


@contextlib.contextmanager
def one_line_errors() -> Iterator[None]:
    """Turn click's errors raised inside the block into :class:`OneLineError` (its
    three-line usage output becomes one ``error:`` line). The help that click shows for a
    group given no command (``dsest``, ``dsest ingest``) is left as it is."""
    try:
        yield
    except click.ClickException as exc:
        if isinstance(exc, (OneLineError, *_HELP_ERRORS)):
            raise
        raise OneLineError(click_error_line(exc), exc.exit_code) from exc
