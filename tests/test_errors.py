"""Error types: one-line messages and their survival across process boundaries."""

import pickle

from dsest.errors import ConfigError, InputError


def test_input_error_one_line_names_what_is_known():
    err = InputError("bad\nthing", file="a.csv", trial="t1", column="x1")
    assert err.one_line() == "a.csv: trial 't1': column 'x1': bad thing"
    assert InputError("empty").one_line() == "empty"
    assert not hasattr(err, "exit_code")  # exit codes belong to the CLI


def test_excerpt_is_short_printable_and_escaped():
    from dsest.errors import excerpt

    assert excerpt(b"ab\x00\x1b[31mc") == repr("ab\\x00\\x1b[31mc")
    long = excerpt("x" * 500)
    assert len(long) < 70 and long.endswith("…")
    assert excerpt(b"\xff\xfe") == repr("\\xff\\xfe")


def test_input_error_pickles_with_its_fields():
    err = pickle.loads(pickle.dumps(InputError("gap", file="f", trial="t", column="c")))
    assert (err.problem, err.file, err.trial, err.column) == ("gap", "f", "t", "c")


def test_located_fills_only_unknown_parts():
    err = InputError("gap", column="t").located(file="f.csv", trial="t9")
    assert err.one_line() == "f.csv: trial 't9': column 't': gap"


def test_a_stray_library_warning_is_one_clean_line_and_silent_with_q():
    """A library's warning is one line; numpy's floating-point warnings are not shown at
    all (#22: "overflow encountered in reduce" printed before an error line)."""
    import warnings

    import click
    import numpy as np
    from click.testing import CliRunner

    from dsest.cli.common import handle_errors, verbosity_options

    @click.command()
    @verbosity_options
    @handle_errors
    def command() -> None:
        with np.errstate(over="warn", invalid="warn", divide="warn"):
            np.float64(1e308) * 10
            np.add.reduce(np.array([1e308, 1e308]))
            np.array([np.inf]) - np.inf
            np.log(np.zeros(1))
        warnings.warn("careful\nsecond line", UserWarning, stacklevel=1)

    loud = CliRunner().invoke(command, [])
    assert loud.output == "warning: careful\n"
    assert CliRunner().invoke(command, ["-q"]).output == ""
    debug = CliRunner().invoke(command, ["--debug"]).output  # shown to whoever debugs
    assert "overflow encountered in scalar multiply" in debug


def test_config_error_pickles_with_its_key():
    err = pickle.loads(pickle.dumps(ConfigError("must be > 0", key="rate_hz")))
    assert (err.problem, err.key, str(err)) == ("must be > 0", "rate_hz", "rate_hz: must be > 0")


def test_printable_escapes_every_control_character_and_undecodable_byte():
    from dsest.errors import one_line, printable

    assert printable("plain δ text") == "plain δ text"
    assert printable("bell\a back\b esc\x1b[31m del\x7f") == (
        "bell\\x07 back\\x08 esc\\x1b[31m del\\x7f"
    )
    assert printable("tab\tnew\nline\u2028zw\u200b") == "tab\\tnew\\nline\\u2028zw\\u200b"
    assert printable("bad" + b"\xff".decode("utf-8", "surrogateescape")) == "bad\\xff"
    assert one_line("two\nlines\r\nthree\a") == "two lines three\\x07"


def test_user_path_shows_a_hidden_temporary_as_its_destination():
    from dsest.errors import user_path

    assert user_path("Failed to open local file 'ro/.out.parquet.123.0a1b2c3d.tmp'") == (
        "Failed to open local file 'ro/out.parquet'"
    )
    assert user_path("/data/.rep.99.deadbeef.staging/subject=S01/a.png") == (
        "/data/rep/subject=S01/a.png"
    )
    assert user_path(".run.1.00000000.staging/trials.parquet: full") == "run/trials.parquet: full"
    assert user_path("keep/.hidden.parquet and v1.2.3.tmp") == "keep/.hidden.parquet and v1.2.3.tmp"


def test_os_problem_is_one_line_naming_the_path_and_what_to_do():
    import errno

    from dsest.errors import os_problem

    arrow = OSError(
        errno.EACCES,
        "Failed to open local file 'ro/.out.parquet.42.0a1b2c3d.tmp'. "
        "Detail: [errno 13] Permission denied",
    )
    assert os_problem(arrow) == (
        "ro/out.parquet: permission denied; check its permissions, or choose another folder"
    )
    full = OSError(errno.ENOSPC, "Error writing bytes to file. Detail: [errno 28] No space left")
    assert os_problem(full, "res.parquet") == (
        "res.parquet: no space left on the device; free some space, or choose a folder on "
        "another file system"
    )
    assert os_problem(full).startswith("no space left on the device; ")
    assert "read-only" in os_problem(OSError(errno.EROFS, "Read-only file system", "a/b"))
    assert "quota" in os_problem(OSError(errno.EDQUOT, "Disk quota exceeded", "a/b"))
    assert "not a folder" in os_problem(NotADirectoryError(errno.ENOTDIR, "x", "f/x"))
    assert "is a folder" in os_problem(IsADirectoryError(errno.EISDIR, "x", "d"))
    long = "/data/.rep.7.0a1b2c3d.staging/subject=" + "%C3%A9" * 120
    line = os_problem(OSError(errno.ENAMETOOLONG, "File name too long", long))
    assert line.startswith("/data/rep/subject=%C3%A9") and "(728 bytes)" in line
    assert "at most 255 bytes" in line and len(line) < 200
    assert os_problem(OSError(errno.ECONNREFUSED, "refused")) is None  # not the user's disk
    assert os_problem(ValueError("x")) is None
    assert "\a" not in os_problem(OSError(errno.EROFS, "x", "bell\a/out.parquet"))


def test_an_os_error_that_says_its_number_only_in_words_is_mapped_too():
    import errno

    from dsest.errors import name_os_error, os_problem

    polars = OSError("No space left on device (os error 28)")  # polars' write_csv
    name_os_error(polars, "logs/.a.csv.5.0a1b2c3d.tmp")
    assert polars.errno == errno.ENOSPC and "os error 28" in str(polars)
    assert os_problem(polars).startswith("logs/a.csv: no space left on the device; ")
    named = OSError(errno.EROFS, "Read-only file system", "given/path")
    name_os_error(named, "other")
    assert named.filename == "given/path"  # a path it has is kept
